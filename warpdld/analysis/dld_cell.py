"""Trajectory analysis of one red blood cell in the DLD unit cell (Chien et al., section III).

Geometry convention of the simulation (lengths in µm): the unit cell is a λ × λ box with one circular
post of radius R centred at (x_p, y_p); it is periodic in x and y, and crossing x by +λ shifts y by
+Δλ (the row shift), so the post lattice in unwrapped coordinates has its centres at
(x_p + k λ, y_p + k Δλ + m λ) for integers k (row, along the flow x) and m (within the row). Membrane
vertices are stored UNWRAPPED: each cell is contiguous and continuous in time, with no shift applied
at crossings. A displaced (DP) cell therefore rises by Δλ in y per row passed, a zigzagging (ZZ) one
keeps its mean y.

Functions, all numpy only:

* :func:`displacement_index`: I_d = l_ave / Δλ and the DP / IM / ZZ mode from the centroid path.
* :func:`cell_dynamics`: per frame centroid, inclination θ, tilt Φ, a/a0, W_eff = bc/(b0 c0) and the
  tank-treading angle θ_D of the membrane patch that starts at the dimple.
* :func:`post_distances`: d_close and d_far from the nearest post while the cell is near its top.
* :func:`summarise`: the three results as one flat, JSON-ready dict.
* :func:`row_crossings`, :func:`verdict`: rows crossed, the lane at each gap plane, and whether the
  run may end: after the rows asked for (default 2n), or earlier once a zigzag is confirmed by its
  lane switches (the rule is in :func:`verdict` and docs/cells.md).

Typical use, with ``x`` the unwrapped vertex positions [T, n, 3] of one cell::

    dyn = cell_dynamics(x, triangles)
    disp = displacement_index(dyn.centroid[:, 0], dyn.centroid[:, 1], 35.0, 2.0)
    near = post_distances(x, (17.5, 17.5), 12.5, 35.0, 2.0, centroids_um=dyn.centroid)
    row = summarise(disp, dyn, near)
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from .cell_shape import measure_cell_shape

#: Rest semi-axes (a0, b0, c0) of the biconcave RBC given in the paper [µm].
PAPER_REST_SEMI_AXES_UM = (4.277, 4.272, 1.442)

#: I_d thresholds of the paper: DP above the first, ZZ below the second, IM in between.
DP_THRESHOLD = 0.8
ZZ_THRESHOLD = 0.2


# --------------------------------------------------------------------------------------------------
# displacement index

@dataclasses.dataclass(frozen=True)
class DisplacementIndex:
    """Lateral displacement of one trajectory.

    Attributes:
        i_d: displacement index I_d = l_ave / Δλ [-].
        l_ave_um: mean lateral (y) shift per row of posts [µm].
        rows: rows passed, (x_end − x_start) / λ [-].
        mode: ``"DP"`` (I_d > 0.8), ``"ZZ"`` (I_d < 0.2) or ``"IM"`` (in between).
        enough_rows: rows ≥ 2n with n = λ / Δλ, the shortest traversal the paper computes I_d over.
    """

    i_d: float
    l_ave_um: float
    rows: float
    mode: str
    enough_rows: bool


def _window_mean(x: np.ndarray, y: np.ndarray, lo: float, hi: float) -> float:
    """Mean of y over x in [lo, hi] along the piecewise-linear path (x(t), y(t)), weighted by dx.

    The path must start at or below ``lo`` and end at or above ``hi``; parts outside the window, and
    back-and-forth parts inside it, cancel because the integral is taken along the path.
    """
    x0, x1, y0, y1 = x[:-1], x[1:], y[:-1], y[1:]
    xa, xb = np.clip(x0, lo, hi), np.clip(x1, lo, hi)
    dx = x1 - x0
    slope = np.divide(y1 - y0, dx, out=np.zeros_like(dx), where=dx != 0.0)
    ya, yb = y0 + slope * (xa - x0), y0 + slope * (xb - x0)
    return float(np.sum(0.5 * (xb - xa) * (ya + yb)) / (hi - lo))


def displacement_index(x_um, y_um, spacing_um: float, row_shift_um: float) -> DisplacementIndex:
    """Displacement index I_d and mode from the unwrapped centroid trajectory.

    l_ave = λ × the least-squares slope dy/dx. Over at least 2n rows (n = λ/Δλ) the slope is fitted
    to the lateral position averaged over a sliding window of one geometric period n λ, sampled
    every n λ/8; the x-averages are taken along the path (weighted by dx, not per frame, so a cell
    stalled near a stagnation point does not weigh more). The window removes exactly any
    oscillation with the period n λ, i.e. the ZZ lane switch (y rising by about Δλ per row and
    falling back by λ once every n rows), and damps the per-row wiggle around each post to
    ~1/(π n) of its amplitude. A plain least-squares slope does not remove it: fitted to a pure ZZ
    sawtooth over 2n rows it gives I_d up to 0.23, close to reading as IM, and its error falls only
    as 1/periods². Shorter paths, with no room for the window, get the plain least-squares slope
    through the frames (and ``enough_rows`` False).

    Args:
        x_um: centroid x per frame [µm], shape [T]; must advance downstream overall (x_end > x_start).
        y_um: centroid y per frame [µm], shape [T], unwrapped (no row shift applied at crossings).
        spacing_um: post distance λ [µm].
        row_shift_um: row shift Δλ [µm], > 0.
    """
    x = np.asarray(x_um, dtype=np.float64)
    y = np.asarray(y_um, dtype=np.float64)
    if x.ndim != 1 or x.shape != y.shape or len(x) < 2:
        raise ValueError(f"x_um and y_um must be 1-D of equal length >= 2, got {x.shape} and {y.shape}")
    if row_shift_um <= 0.0:
        raise ValueError(f"row_shift_um must be > 0 for I_d = l_ave/row_shift, got {row_shift_um}")
    travel = float(x[-1] - x[0])
    if travel <= 0.0:
        raise ValueError(f"the trajectory must move downstream (x_end > x_start), got {travel:g} µm")
    period = spacing_um * spacing_um / row_shift_um  # n λ
    rows = travel / spacing_um
    enough_rows = bool(travel >= 2.0 * period)
    if enough_rows:
        starts = np.linspace(x[0], x[-1] - period, int(np.ceil(8.0 * (travel - period) / period)) + 1)
        means = np.array([_window_mean(x, y, lo, lo + period) for lo in starts])
        slope = np.polyfit(starts, means, 1)[0]
    else:
        slope = np.polyfit(x, y, 1)[0]
    l_ave = float(slope) * spacing_um
    i_d = l_ave / row_shift_um
    mode = "DP" if i_d > DP_THRESHOLD else "ZZ" if i_d < ZZ_THRESHOLD else "IM"
    return DisplacementIndex(i_d=i_d, l_ave_um=l_ave, rows=rows, mode=mode, enough_rows=enough_rows)


# --------------------------------------------------------------------------------------------------
# shape and orientation per frame

@dataclasses.dataclass(frozen=True)
class CellDynamics:
    """Shape and orientation of one cell per frame (T frames). Angles in degrees, unwrapped in time.

    Attributes:
        centroid: centre of the enclosed volume [µm], shape [T, 3].
        n: orientation vector, the symmetry axis (shortest semi-axis c) with a sign continuous in
            time and n_y > 0 at frame 0 [-], shape [T, 3].
        theta_deg: inclination θ = atan2(n_y, n_x), the angle of n projected on the x-y plane from
            the x axis, counter-clockwise seen from +z; θ(0) ∈ [0°, 180°); shape [T].
        phi_deg: tilt Φ = asin(n_z), the signed angle between n and the x-y plane, in [−90°, 90°];
            shape [T].
        semi_axes: (a, b, c), a ≥ b ≥ c [µm], shape [T, 3].
        rest_semi_axes: (a0, b0, c0) the ratios refer to [µm], shape [3].
        a_ratio: a / a0 [-], shape [T].
        w_eff: relative lateral stretching W_eff = b c / (b0 c0) [-], shape [T].
        theta_d_deg: tank-treading angle θ_D of the dimple patch (see :func:`cell_dynamics`), θ_D(0) = 0;
            shape [T].
        dimple_vertices: indices of the vertices of the dimple patch, shape [k].
    """

    centroid: np.ndarray
    n: np.ndarray
    theta_deg: np.ndarray
    phi_deg: np.ndarray
    semi_axes: np.ndarray
    rest_semi_axes: np.ndarray
    a_ratio: np.ndarray
    w_eff: np.ndarray
    theta_d_deg: np.ndarray
    dimple_vertices: np.ndarray


def _first_sign(n: np.ndarray) -> float:
    """+1 or −1 so that θ(0) ∈ [0°, 180°): n_y > 0, else n_x > 0, else n_z > 0 (n along z)."""
    for component in (n[1], n[0], n[2]):
        if abs(component) > 1e-9:
            return math.copysign(1.0, component)
    return 1.0


def cell_dynamics(vertices, triangles, rest_semi_axes=None, dimple_vertex_count: int = 7) -> CellDynamics:
    """Per-frame centroid, θ, Φ, a/a0, W_eff and tank-treading angle θ_D of one cell.

    Orientation n: the symmetry axis of the cell, i.e. the inertia eigenvector of the LARGEST
    eigenvalue (the shortest semi-axis c, :attr:`CellShape.symmetry_axis`). The paper calls n both
    "the eigenvector of the smallest eigenvalue" and "the symmetry axis"; for a disc these differ
    (the smallest eigenvalue belongs to the long axis a), and its Fig. 4a shows the symmetry axis,
    so that is used. n is defined up to sign: its sign is chosen so that n_y > 0 at frame 0 (θ(0) in
    [0°, 180°), where the paper's tank-treading mean θ ≈ 112.5° lies) and then so that n(t)·n(t−1) > 0,
    so a tumbling cell turns θ through 360° per turn. This needs less than 90° of rotation between
    frames.

    Tank-treading angle θ_D: at frame 0 the dimple patch is the ``dimple_vertex_count`` vertices on
    the +n side of the centroid nearest the symmetry axis; the same vertex indices are followed in
    every frame. With r the patch's mean position relative to the centroid,
    θ_D = atan2(r·u, r·n) − its value at frame 0, in the body frame (n, u, w): w is the unit vector
    perpendicular to n closest to +z (the vorticity axis of flow in the x-y plane) and u = w × n. So θ_D
    is the angle of the patch about w, counter-clockwise like θ, measured from the axis n; it stays
    0 in rigid tumbling and a membrane turning once around the cell adds ±360°. The in-plane
    eigenvectors of a and b are not used as the frame's other axes because the rest shape has
    a0 ≈ b0 (4.277 and 4.272 µm), so they are degenerate and spin freely about n; w coincides with
    the b eigenvector whenever the cell tank-treads in the flow plane (Φ = 0). When n is along z
    (Φ = ±90°) w is undefined and the previous frame's w is carried over; near there θ and θ_D are
    both ill-conditioned (the paper's cells relax to Φ ≈ 0, its Fig. 5).

    Args:
        vertices: unwrapped membrane positions [µm], shape [T, n_vertices, 3].
        triangles: outward-oriented vertex indices, shape [n_triangles, 3].
        rest_semi_axes: (a0, b0, c0) [µm]; ``None`` takes frame 0's (use
            :data:`PAPER_REST_SEMI_AXES_UM` for the paper's values).
        dimple_vertex_count: vertices in the dimple patch.
    """
    x = np.asarray(vertices, dtype=np.float64)
    if x.ndim != 3 or x.shape[2] != 3:
        raise ValueError(f"vertices must have shape [T, n, 3], got {x.shape}")
    frames = len(x)
    shapes = [measure_cell_shape(x[t], triangles) for t in range(frames)]
    centroid = np.array([s.centroid for s in shapes])
    semi_axes = np.array([s.semi_axes for s in shapes])
    n = np.array([s.symmetry_axis for s in shapes])
    n[0] *= _first_sign(n[0])
    for t in range(1, frames):
        if n[t] @ n[t - 1] < 0.0:
            n[t] = -n[t]

    rest = semi_axes[0] if rest_semi_axes is None else np.asarray(rest_semi_axes, dtype=np.float64)
    a_ratio = semi_axes[:, 0] / rest[0]
    w_eff = semi_axes[:, 1] * semi_axes[:, 2] / (rest[1] * rest[2])

    theta = np.degrees(np.unwrap(np.arctan2(n[:, 1], n[:, 0])))
    phi = np.degrees(np.arcsin(np.clip(n[:, 2], -1.0, 1.0)))

    rel0 = x[0] - centroid[0]
    along = rel0 @ n[0]
    off_axis = np.linalg.norm(rel0 - along[:, None] * n[0], axis=1)
    # only the +n side: the two dimples are equally near the axis
    off_axis[along <= 0.0] = np.inf
    dimple = np.argsort(off_axis, kind="stable")[:dimple_vertex_count]
    r = x[:, dimple].mean(axis=1) - centroid

    z = np.array([0.0, 0.0, 1.0])
    w_prev = np.array([1.0, 0.0, 0.0])  # only used if n lies along z at frame 0
    raw = np.empty(frames)
    for t in range(frames):
        for ref in (z, w_prev):
            w = ref - (ref @ n[t]) * n[t]
            norm = np.linalg.norm(w)
            if norm > 1e-6:
                break
        w /= norm
        u = np.cross(w, n[t])
        raw[t] = math.atan2(r[t] @ u, r[t] @ n[t])
        w_prev = w
    theta_d = np.degrees(np.unwrap(raw) - raw[0])
    return CellDynamics(centroid=centroid, n=n, theta_deg=theta, phi_deg=phi, semi_axes=semi_axes,
                        rest_semi_axes=rest, a_ratio=a_ratio, w_eff=w_eff, theta_d_deg=theta_d,
                        dimple_vertices=dimple)


# --------------------------------------------------------------------------------------------------
# distances to the post near its top

@dataclasses.dataclass(frozen=True)
class PostDistances:
    """Distances between the membrane and the nearest post, per frame (T) and per passage (P).

    Attributes:
        post_index: (k, m) of the nearest post, centre (x_p + kλ, y_p + kΔλ + mλ), int, shape [T, 2].
        post_centre: that post's axis in the x-y plane [µm], shape [T, 2].
        angle_deg: angular position of the centroid around that post, from +x counter-clockwise,
            in (−180°, 180°]; the post top is at 90°; shape [T].
        near_top: centroid within ±window of the post top, bool, shape [T].
        d_close: min over vertices of (x-y distance to the post axis − R) [µm], NaN where not near
            the top, shape [T].
        d_far: max over vertices of the same [µm], NaN where not near the top, shape [T].
        passages: [first frame, one past the last frame) of each run of consecutive near-top frames
            at one post, int, shape [P, 2].
        passage_d_close, passage_d_far: means over each passage's frames [µm], shape [P].
    """

    post_index: np.ndarray
    post_centre: np.ndarray
    angle_deg: np.ndarray
    near_top: np.ndarray
    d_close: np.ndarray
    d_far: np.ndarray
    passages: np.ndarray
    passage_d_close: np.ndarray
    passage_d_far: np.ndarray

    # overall statistics: the mean weighs every passage alike (a slow passage has more frames but is
    # one encounter with a post); min and max are over all near-top frames; NaN without passages
    @property
    def d_close_mean(self) -> float:
        return float(np.mean(self.passage_d_close)) if len(self.passages) else math.nan

    @property
    def d_far_mean(self) -> float:
        return float(np.mean(self.passage_d_far)) if len(self.passages) else math.nan

    @property
    def d_close_min(self) -> float:
        return float(np.nanmin(self.d_close)) if len(self.passages) else math.nan

    @property
    def d_close_max(self) -> float:
        return float(np.nanmax(self.d_close)) if len(self.passages) else math.nan

    @property
    def d_far_min(self) -> float:
        return float(np.nanmin(self.d_far)) if len(self.passages) else math.nan

    @property
    def d_far_max(self) -> float:
        return float(np.nanmax(self.d_far)) if len(self.passages) else math.nan


def nearest_post(xy_um, post_centre_xy, spacing_um: float, row_shift_um: float):
    """Nearest lattice post to each point: ((k, m) int [T, 2], centre [µm] [T, 2]).

    Args:
        xy_um: unwrapped points [µm], shape [T, 2].
        post_centre_xy: (x_p, y_p) of the post in the unit cell [µm].
        spacing_um: λ [µm]; row_shift_um: Δλ [µm].
    """
    p = np.asarray(xy_um, dtype=np.float64)
    xp, yp = post_centre_xy
    k0 = np.rint((p[:, 0] - xp) / spacing_um)
    best_d2 = np.full(len(p), np.inf)
    best = np.zeros((len(p), 2))
    # within a row the nearest m is a rounding; the nearest post can lie in the neighbouring row
    # (|dx| ≥ λ/2 there versus ≤ λ/√2 in row k0), never two rows away (|dx| ≥ 3λ/2)
    for k in (k0 - 1.0, k0, k0 + 1.0):
        m = np.rint((p[:, 1] - yp - k * row_shift_um) / spacing_um)
        c = np.stack([xp + k * spacing_um, yp + k * row_shift_um + m * spacing_um], axis=1)
        d2 = np.sum((p - c) ** 2, axis=1)
        closer = d2 < best_d2
        best_d2 = np.where(closer, d2, best_d2)
        best[closer] = np.stack([k, m], axis=1)[closer]
    k, m = best[:, 0], best[:, 1]
    centre = np.stack([xp + k * spacing_um, yp + k * row_shift_um + m * spacing_um], axis=1)
    return best.astype(np.int64), centre


def post_distances(vertices, post_centre_xy, post_radius_um: float, spacing_um: float,
                   row_shift_um: float, window_deg: float = 30.0, centroids_um=None) -> PostDistances:
    """d_close and d_far between the membrane and the nearest post while the cell passes its top.

    Post top: the point of the post surface at +y from its axis. It faces the next post of the same
    row, one λ higher, across the gap G = λ − D that the simulation measures, and it is the side
    along which a displaced cell is bumped: for flow along +x and Δλ > 0 the first stream along it
    passes below the next row's post, so the membrane's reach beyond that stream decides DP or ZZ,
    which is why the paper compares d_far with 2β. A frame is near the top when the centroid's
    angular position around the nearest post is within ±``window_deg`` of +y. A centroid closer to
    the post above (upper half of a gap) is at that post's bottom and is not counted. The paper
    does not state its window (inset of Fig. 11); 30° spans about ±7 µm of the post surface around
    the top for a cell centred 2 µm off a post of radius 12.5 µm.

    Args:
        vertices: unwrapped membrane positions [µm], shape [T, n_vertices, 3].
        post_centre_xy: (x_p, y_p) of the post axis in the unit cell [µm].
        post_radius_um: post radius R = D/2 [µm].
        spacing_um: λ [µm]; row_shift_um: Δλ [µm].
        window_deg: half-width of the near-top window [°].
        centroids_um: cell centres [µm], shape [T, 3] or [T, 2] (e.g. :attr:`CellDynamics.centroid`);
            ``None`` takes the vertex mean.
    """
    x = np.asarray(vertices, dtype=np.float64)
    if x.ndim != 3 or x.shape[2] != 3:
        raise ValueError(f"vertices must have shape [T, n, 3], got {x.shape}")
    c = x.mean(axis=1) if centroids_um is None else np.asarray(centroids_um, dtype=np.float64)
    index, centre = nearest_post(c[:, :2], post_centre_xy, spacing_um, row_shift_um)
    rel = c[:, :2] - centre
    angle = np.degrees(np.arctan2(rel[:, 1], rel[:, 0]))
    near = np.abs((angle - 90.0 + 180.0) % 360.0 - 180.0) <= window_deg

    gap = np.linalg.norm(x[:, :, :2] - centre[:, None, :], axis=2) - post_radius_um  # [T, n]
    d_close = np.where(near, gap.min(axis=1), np.nan)
    d_far = np.where(near, gap.max(axis=1), np.nan)

    # a passage ends where the near-top run breaks or the nearest post changes
    new_post = np.r_[True, np.any(index[1:] != index[:-1], axis=1)]
    starts = np.flatnonzero(near & (new_post | ~np.r_[False, near[:-1]]))
    ends = np.flatnonzero(near & (np.r_[new_post[1:], True] | ~np.r_[near[1:], False])) + 1
    passages = np.stack([starts, ends], axis=1).reshape(-1, 2)
    return PostDistances(post_index=index, post_centre=centre, angle_deg=angle, near_top=near,
                         d_close=d_close, d_far=d_far, passages=passages,
                         passage_d_close=np.array([d_close[s:e].mean() for s, e in passages]),
                         passage_d_far=np.array([d_far[s:e].mean() for s, e in passages]))


# --------------------------------------------------------------------------------------------------
# rows crossed and the verdict

@dataclasses.dataclass(frozen=True)
class RowCrossings:
    """The gap planes x = x_p + kλ a centroid track crossed, and the device lane at each.

    Attributes:
        rows: gap planes crossed downstream since the start, int [-].
        x_um, y_um: centroid at each crossing (linear interpolation of the track at the plane; the
            first time the track reaches it) [µm], shape [rows].
        lanes: device lane at each crossing, int, shape [rows]: lane j lies between the lane boundaries
            through the post centres y = y_p + kΔλ + jλ and y_p + kΔλ + (j + 1)λ (the red dashed lines
            of the paper's Fig. 1c) at row k.
        start_lane: the lane at the track's first frame.
    """

    rows: int
    x_um: np.ndarray
    y_um: np.ndarray
    lanes: np.ndarray
    start_lane: int


def _lane(x, y, post_centre_xy, spacing_um, row_shift_um):
    xp, yp = post_centre_xy
    return np.floor((y - yp - (x - xp) * row_shift_um / spacing_um) / spacing_um).astype(np.int64)


def row_crossings(x_um, y_um, post_centre_xy, spacing_um: float, row_shift_um: float) -> RowCrossings:
    """Rows crossed by an unwrapped centroid track (:class:`RowCrossings`): a row is crossed when the
    running maximum of x passes the next gap plane x_p + kλ (the plane of the gap between two posts
    of row k), so a cell pushed back upstream near a stagnation point does not count a row twice.

    At a gap plane the centroid lies in the gap, at least the post radius from the lane boundaries
    through the post centres, so the lane read there is unambiguous.
    """
    x = np.asarray(x_um, dtype=np.float64)
    y = np.asarray(y_um, dtype=np.float64)
    xp, _ = post_centre_xy
    lane0 = int(_lane(x[:1], y[:1], post_centre_xy, spacing_um, row_shift_um)[0]) if len(x) else 0
    if len(x) < 2:
        return RowCrossings(0, np.zeros(0), np.zeros(0), np.zeros(0, np.int64), lane0)
    reach = np.maximum.accumulate(x)
    first = int(np.floor((x[0] - xp) / spacing_um)) + 1
    last = int(np.floor((reach[-1] - xp) / spacing_um))
    planes = xp + spacing_um * np.arange(first, last + 1)
    # first frame at or past each plane; interpolate between it and the frame before
    j = np.searchsorted(reach, planes, side="left")
    j = np.clip(j, 1, len(x) - 1)
    x0, x1, y0, y1 = x[j - 1], x[j], y[j - 1], y[j]
    w = np.divide(planes - x0, x1 - x0, out=np.ones_like(planes), where=x1 != x0)
    yc = y0 + np.clip(w, 0.0, 1.0) * (y1 - y0)
    lanes = _lane(planes, yc, post_centre_xy, spacing_um, row_shift_um)
    return RowCrossings(len(planes), planes, yc, lanes, lane0)


@dataclasses.dataclass(frozen=True)
class Verdict:
    """Whether a run may end, and what it found so far.

    Attributes:
        decided: the run may end (its mode is known or the rows asked for are done).
        reason: ``"rows"`` (the rows asked for crossed), ``"zigzag"`` (confirmed by lane switches),
            or ``""`` (not decided).
        mode: ``"DP"``, ``"IM"`` or ``"ZZ"`` (the zigzag rule, else I_d's thresholds), None before
            the first row or without a downstream path.
        rows: rows crossed (:func:`row_crossings`).
        rows_target: rows the run goes to at most (default 2n).
        lane_switches: lane changes between consecutive gap planes (and from the start lane).
        displacement: :func:`displacement_index` of the track so far (None without a downstream path).
    """

    decided: bool
    reason: str
    mode: str | None
    rows: int
    rows_target: int
    lane_switches: int
    displacement: DisplacementIndex | None


def default_rows(spacing_um: float, row_shift_um: float) -> int:
    """2n rounded up, n = λ/Δλ: the paper computes I_d "for RBC traversal over at least 2n rows"."""
    return int(math.ceil(2.0 * spacing_um / row_shift_um - 1e-9))


def scene_rows_target(scene) -> int:
    """The rows a scene's cell run goes to at most: ``run.rows``, else 2n (:func:`default_rows`); 0 without
    a row shift (no lanes to cross, no verdict)."""
    g = scene.geometry
    if g.row_shift_um <= 0.0:
        return 0
    return scene.run.rows or default_rows(g.spacing_um, g.row_shift_um)


def verdict(x_um, y_um, post_centre_xy, spacing_um: float, row_shift_um: float, rows_target: int = 0,
            zigzag_periods: int = 1) -> Verdict:
    """The run's verdict from the unwrapped centroid track (pure numpy; the sweep reuses it).

    Rule:

    1. Rows crossed: gap planes passed (:func:`row_crossings`). The run is decided, reason ``"rows"``,
       once ``rows_target`` rows are crossed (0: 2n, :func:`default_rows`); the mode is then I_d's
       (:func:`displacement_index`: DP above 0.8, ZZ below 0.2, IM between).
    2. Zigzag, earlier: the paper's ZZ cell "switches device lanes for every n or n+1 rows". The lane
       is read at every gap plane; once the last ``zigzag_periods`` intervals between consecutive
       lane switches are each at most ⌈n⌉ + 1 rows and all those switches go the same way, the mode
       is ZZ, reason ``"zigzag"``. An IM cell needs "a much longer distance (beyond n+1 rows) to
       cross a single device lane", and a DP cell stays in its lane, so neither meets this.
    3. DP has no early rule: staying in one lane for R rows bounds I_d only by 1 − n/R, so a DP verdict
       (I_d > 0.8) needs the full 2n rows like IM.
    """
    n = spacing_um / row_shift_um
    target = int(rows_target) if rows_target > 0 else default_rows(spacing_um, row_shift_um)
    x = np.asarray(x_um, dtype=np.float64)
    y = np.asarray(y_um, dtype=np.float64)
    rc = row_crossings(x, y, post_centre_xy, spacing_um, row_shift_um)
    lanes = np.concatenate([[rc.start_lane], rc.lanes])
    steps = np.diff(lanes)
    switch_rows = np.flatnonzero(steps != 0) + 1  # the crossing (1-based row) at which the lane changed
    switches = int(np.sum(np.abs(steps)))
    moved = len(x) >= 2 and x[-1] > x[0]
    disp = displacement_index(x, y, spacing_um, row_shift_um) if moved else None
    if rc.rows >= target and disp is not None:
        return Verdict(True, "rows", disp.mode, rc.rows, target, switches, disp)
    k = int(zigzag_periods)
    if k >= 1 and len(switch_rows) >= k + 1:
        last = switch_rows[-(k + 1):]
        same_way = len(set(np.sign(steps[last - 1]).tolist())) == 1 and np.all(np.abs(steps[last - 1]) == 1)
        if same_way and np.all(np.diff(last) <= math.ceil(n) + 1):
            return Verdict(True, "zigzag", "ZZ", rc.rows, target, switches, disp)
    return Verdict(False, "", disp.mode if disp is not None and rc.rows > 0 else None, rc.rows, target,
                   switches, disp)


# --------------------------------------------------------------------------------------------------
# summary

def mean_x_speed(track) -> float | None:
    """u_RBC [µm/s]: the mean speed along x of a centroid track [n, 3] (time [s], x, y [µm]) from its
    first to its last row; None before any time has passed."""
    t = np.asarray(track, np.float64).reshape(-1, 3)
    if len(t) < 2 or not t[-1, 0] > t[0, 0]:
        return None
    return float((t[-1, 1] - t[0, 1]) / (t[-1, 0] - t[0, 0]))


def _json_float(value) -> float | None:
    """A Python float, or None for NaN (JSON has no NaN)."""
    value = float(value)
    return None if math.isnan(value) else value


def summarise(displacement: DisplacementIndex | None, dynamics: CellDynamics,
              posts: PostDistances | None) -> dict:
    """One flat dict (floats, ints, bools, strings; None for undefined) for a JSON row per run.

    Lengths in µm, angles in degrees; spans are max − min of the unwrapped angles (≥ 360 for a full
    tumble in θ or a full membrane turn in θ_D). ``displacement`` or ``posts`` None (no DLD cell, or a
    cell that has not moved downstream) leave their entries None.
    """
    d, p = displacement, posts
    return {
        "I_d": _json_float(d.i_d) if d else None,
        "mode": d.mode if d else None,
        "rows": _json_float(d.rows) if d else None,
        "l_ave_um": _json_float(d.l_ave_um) if d else None,
        "enough_rows": d.enough_rows if d else None,
        "a_ratio_mean": _json_float(dynamics.a_ratio.mean()),
        "a_ratio_min": _json_float(dynamics.a_ratio.min()),
        "a_ratio_max": _json_float(dynamics.a_ratio.max()),
        "w_eff_mean": _json_float(dynamics.w_eff.mean()),
        "w_eff_min": _json_float(dynamics.w_eff.min()),
        "w_eff_max": _json_float(dynamics.w_eff.max()),
        "theta_mean_deg": _json_float(dynamics.theta_deg.mean()),
        "theta_span_deg": _json_float(np.ptp(dynamics.theta_deg)),
        "phi_mean_deg": _json_float(dynamics.phi_deg.mean()),
        "theta_d_span_deg": _json_float(np.ptp(dynamics.theta_d_deg)),
        "d_far_mean_um": _json_float(p.d_far_mean) if p else None,
        "d_far_min_um": _json_float(p.d_far_min) if p else None,
        "d_far_max_um": _json_float(p.d_far_max) if p else None,
        "d_close_mean_um": _json_float(p.d_close_mean) if p else None,
        "d_close_min_um": _json_float(p.d_close_min) if p else None,
        "d_close_max_um": _json_float(p.d_close_max) if p else None,
        "passages": int(len(p.passages)) if p else 0,
    }
