"""Case ``neighbours``: the cell-list Verlet list against a brute-force reference.

Configurations: random and lattice particles, clusters at every face, edge and corner of the box,
periodic and bounded axes, row shift Δλ = 0 and Δλ ≠ 0, box sizes that do not tile the grid cells.
For each, the pairs within the cutoff from ``build_verlet_list`` (skin 0) are compared with the
reference; a second check lists with a skin and requires every pair within the cutoff to be present.
Pairs within 1e-5 µm of the cutoff are ambiguous in float32 and are left out of both sides (counted).

Reference: ``--quick`` uses an independent float64 numpy search over explicit lattice images; the
full case (N ≈ 2e5 per configuration, meant for a GPU) uses the O(N²) brute-force kernel and checks
every particle's neighbour count and id checksum, resolving any mismatch pair by pair on the host.
"""
from __future__ import annotations

import numpy as np
import warp as wp

from warpdld.kernels import neighbours as nb
from warpdld.kernels.particle_types import FLUID_OUTER

from . import Row, register

BORDER = 1e-5  # µm


def _configs(quick: bool, rng: np.random.Generator):
    """(name, positions, lengths, periodic, shift, cutoff) tuples."""
    density = 9.0
    out = []
    scale = 0.8 if quick else (2e5 / 1330.0) ** (1.0 / 3.0)  # quick: ~1300 particles a box
    L1 = np.array([7.3, 5.9, 6.7]) * scale
    n1 = int(density * np.prod(L1))
    for shift in (0.0, 2.4):
        out.append((f"random_periodic_shift{shift}", rng.uniform(0, 1, (n1, 3)) * L1, L1,
                    (True, True, True), shift, 1.5))
    L2 = np.array([7.3, 7.3, 4.1]) * scale
    n2 = int(density * np.prod(L2))
    out.append(("random_dld_shift1.7", rng.uniform(0, 1, (n2, 3)) * L2, L2, (True, True, False), 1.7, 1.5))
    # lattice of spacing 0.48 um (density 9.04): pair distances 0.48 sqrt(k) stay clear of the cutoff
    a = 0.48
    m = np.round(np.array([6.0, 5.5, 5.0]) * scale / a).astype(int)
    g = np.stack(np.meshgrid(*[np.arange(k) for k in m], indexing="ij"), -1).reshape(-1, 3) * a
    out.append(("lattice_shift2.0", g + 1e-3, m * a, (True, True, True), 2.0, 1.0))
    out.append(("lattice_shift0", g + 1e-3, m * a, (True, True, True), 0.0, 1.0))
    # clusters within half a cutoff of each of the 26 faces, edges and corners, and the centre
    for periodic, shift in (((True, True, True), 3.1), ((True, True, False), 0.0), ((True, True, False), 2.2)):
        L3 = np.array([6.1, 6.9, 5.3]) * (scale if not quick else 1.0)
        rc = 1.2
        pts = []
        per = max(30, int(density * (0.5 * rc) ** 3 * 8)) * (1 if quick else 20)
        for fx in (0, 1, 2):
            for fy in (0, 1, 2):
                for fz in (0, 1, 2):
                    c = np.array([fx, fy, fz]) * 0.5 * L3
                    p = c + rng.uniform(-0.5 * rc, 0.5 * rc, (per, 3))
                    pts.append(p)
        p = np.concatenate(pts)
        for ax in range(3):
            if not periodic[ax]:
                p[:, ax] = np.clip(p[:, ax], 0.0, L3[ax] * (1 - 1e-7))
        out.append((f"faces_edges_corners_z{'p' if periodic[2] else 'b'}_shift{shift}", p, L3, periodic, shift, rc))
    return out


def _wrap_host(p, L, periodic, shift):
    p = p.astype(np.float64).copy()
    if periodic[0]:
        n = np.floor(p[:, 0] / L[0])
        p[:, 0] -= n * L[0]
        p[:, 1] -= n * shift
    for ax in (1, 2):
        if periodic[ax]:
            p[:, ax] -= np.floor(p[:, ax] / L[ax]) * L[ax]
    return p


def _reference_pairs(x, L, periodic, shift, r):
    """Float64 pair keys i*N + j (sorted int64) with explicit lattice images, independent of the
    kernels; returns (pairs within r, pairs within BORDER of r)."""
    x = x.astype(np.float64)
    n = len(x)
    ra = range(-1, 2) if periodic[0] else (0,)
    rcz = range(-1, 2) if periodic[2] else (0,)
    shifts = []
    for a in ra:  # the y images nearest to a*shift, enough since |shift| < Ly
        b0 = int(np.round(-a * shift / L[1])) if periodic[1] else 0
        rb = range(b0 - 1, b0 + 2) if periodic[1] else (0,)
        shifts += [[a * L[0], a * shift + b * L[1], c * L[2]] for b in rb for c in rcz]
    shifts = np.array(shifts)
    inside, border = [], []
    chunk = max(1, 2_000_000 // max(1, n * len(shifts)))
    for s in range(0, n, chunk):
        d = x[s:s + chunk, None, None, :] - x[None, None, :, :] - shifts[None, :, None, :]
        dmin = np.sqrt((d * d).sum(-1)).min(axis=1)  # [chunk, n]
        dmin[np.arange(len(dmin)), np.arange(s, s + len(dmin))] = np.inf  # no self pairs
        keys = (np.arange(s, s + len(dmin))[:, None] * n + np.arange(n)[None, :])
        inside.append(keys[dmin < r - BORDER])
        border.append(keys[np.abs(dmin - r) <= BORDER])
    return np.sort(np.concatenate(inside)), np.sort(np.concatenate(border))


def _list_pairs(vl):
    """Every listed pair i * n + j, from both parts of each row (fluid and walls at the front,
    membrane vertices at the back: ``build_verlet_list``)."""
    idx = vl.index.numpy()
    q = np.arange(vl.capacity)[:, None]
    k = (q < vl.count.numpy()[None, :]) | (q >= vl.capacity - vl.membrane_entries.numpy()[None, :])
    i = np.broadcast_to(np.arange(vl.n)[None, :], idx.shape)
    return np.unique(i[k].astype(np.int64) * vl.n + idx[k])


def _gpu_counts(x_wp, types, box, r, device):
    n = x_wp.shape[0]
    cnt = wp.zeros(n, dtype=wp.int32, device=device)
    chk = wp.zeros(n, dtype=wp.int64, device=device)
    wp.launch(nb.brute_force_counts, n, inputs=[x_wp, types, box, r], outputs=[cnt, chk], device=device)
    return cnt.numpy(), chk.numpy()


def _list_counts(x_wp, vl, r, device):
    n = x_wp.shape[0]
    cnt = wp.zeros(n, dtype=wp.int32, device=device)
    chk = wp.zeros(n, dtype=wp.int64, device=device)
    wp.launch(nb.list_checksums, n, inputs=[x_wp, vl.box, r, vl.index, vl.count], outputs=[cnt, chk],
              device=device)
    return cnt.numpy(), chk.numpy()


def _compare_full(name, x, x_wp, types, box, rc, vl, device):
    """Count/checksum comparison for every particle; mismatches resolved pair by pair."""
    ref_c, ref_s = _gpu_counts(x_wp, types, box, rc, device)
    got_c, got_s = _list_counts(x_wp, vl, rc, device)
    bad = np.nonzero((ref_c != got_c) | (ref_s != got_s))[0]
    missed = spurious = 0
    if len(bad):
        L = [box.lengths[0], box.lengths[1], box.lengths[2]]
        per = [bool(box.periodic[a]) for a in range(3)]
        idx, cnt = vl.index.numpy(), vl.count.numpy()
        for i in bad:
            d = x[i][None, :].astype(np.float64) - x.astype(np.float64)
            if per[0]:
                k = np.round(d[:, 0] / L[0])
                d[:, 0] -= k * L[0]
                d[:, 1] -= k * box.shift
            for a in (1, 2):
                if per[a]:
                    d[:, a] -= np.round(d[:, a] / L[a]) * L[a]
            dist = np.linalg.norm(d, axis=1)
            ref = set(np.nonzero(dist < rc - BORDER)[0].tolist()) - {int(i)}
            unsure = set(np.nonzero(np.abs(dist - rc) < BORDER)[0].tolist())
            got = {int(idx[k, i]) for k in range(cnt[i])}
            missed += len(ref - got)
            spurious += len(got - ref - unsure)
    return missed, spurious, len(bad)


@register("neighbours")
def case_neighbours(device: str, quick: bool, seed: int = 7) -> list[Row]:
    """The cell-list Verlet list against a brute-force reference: random and lattice particles in periodic
    boxes with and without a row shift, and a DLD-like box open in z."""
    rng = np.random.default_rng(seed)
    rows: list[Row] = []
    for name, pos, L, periodic, shift, rc in _configs(quick, rng):
        pos = _wrap_host(pos, L, periodic, shift).astype(np.float32)
        box = nb.make_box(L, periodic, shift)
        x_wp = wp.array(pos, dtype=wp.vec3, device=device)
        wp.launch(nb.wrap_positions, len(pos), inputs=[box, wp.zeros(len(pos), dtype=wp.int32, device=device), x_wp], device=device)
        x = x_wp.numpy()
        types = wp.full(len(pos), FLUID_OUTER, dtype=wp.int32, device=device)
        exact = nb.VerletList(len(pos), box, rc, 0.0, device)
        exact.fit_capacity(x_wp, types)
        skinned = nb.VerletList(len(pos), box, rc, 0.3, device)
        skinned.fit_capacity(x_wp, types)
        extra = {"config": name, "particles": len(pos), "box_um": [float(v) for v in L],
                 "periodic": list(periodic), "row_shift_um": shift, "cutoff_um": rc, "device": device}
        if quick:
            ref, border = _reference_pairs(x, L, periodic, shift, rc)
            got = np.setdiff1d(_list_pairs(exact), border)
            missed = len(np.setdiff1d(ref, got))
            spurious = len(np.setdiff1d(got, ref))
            skin_missed = len(np.setdiff1d(ref, _list_pairs(skinned)))
            extra.update(pairs=len(ref), borderline_pairs=len(border), reference="numpy float64 images")
        else:
            missed, spurious, nbad = _compare_full(name, x, x_wp, types, box, rc, exact, device)
            skin_missed, _, _ = _compare_full(name, x, x_wp, types, box, rc, skinned, device)
            extra.update(pairs=int(exact.count.numpy().sum()), mismatched_particles=int(nbad),
                         reference="brute-force kernel")
        for q, v in (("missed_pairs", missed), ("spurious_pairs", spurious),
                     ("missed_pairs_skin_list", skin_missed)):
            rows.append(Row("neighbours", q, float(v), 0.0, "pairs", 0.0, v == 0, dict(extra)))
    return rows
