"""The 1000-vertex red-blood-cell mesh and the topology lists the membrane kernels need.

Data file ``warpdld/data/rbc_1000.npz`` (written by ``tools/make_rbc_mesh.py``), lengths in µm:

* ``vertices``    [1000, 3] float64: biconcave rest shape (Evans-Fung form scaled to A = 132.9 µm²,
  V = 90.21 µm³, reduced volume 0.626), centred at the origin, symmetry axis along z.
* ``stress_free`` [1000, 3] float64: oblate spheroid, reduced volume 0.96, same area and vertex order;
  its edge lengths and triangle areas are the spring rest lengths and the local rest areas.
* ``triangles``   [1996, 3] int32: counter-clockwise seen from outside (outward normals).
* ``edges``       [2994, 2] int32: unique vertex pairs i < j in lexicographic order.
* ``sphere``      [1000, 3] float64: the unit-sphere parameters the two shapes were mapped from.

Topology conventions used by the kernels (all indices local to one cell, 0-based):

* edge ``e = (i, j)`` with i < j; ``edge_wings[e] = (k, l)``: k is the third vertex of the triangle
  that runs i -> j (counter-clockwise), l that of the triangle running j -> i.
* ``tri_opposite_edges[t, m]``: the edge opposite to corner m of triangle t.
* CSR lists per vertex, each sorted by id so that gathers add in a fixed order:
  ``vertex_edge_offsets`` [n+1] / ``vertex_edges`` [2E] and ``vertex_tri_offsets`` [n+1] / ``vertex_tris`` [3F].
"""
from __future__ import annotations

import dataclasses
import os

import numpy as np

from .errors import InputError

RBC_VERTEX_COUNT = 1000
_DATA_FILE = os.path.join(os.path.dirname(__file__), "data", "rbc_1000.npz")


@dataclasses.dataclass(frozen=True)
class RBCMesh:
    """One cell's geometry: rest shape, stress-free shape and connectivity (see module docstring)."""

    vertices: np.ndarray
    stress_free: np.ndarray
    triangles: np.ndarray

    @property
    def vertex_count(self) -> int:
        return len(self.vertices)


@dataclasses.dataclass(frozen=True)
class MeshTopology:
    """Edges, edge wings and per-vertex CSR adjacency of a closed, consistently oriented mesh.

    Attributes:
        triangles: vertex indices, shape [n_tri, 3], int32.
        edges: vertex pairs i < j, shape [n_edge, 2], int32.
        edge_wings: third vertices (k, l) of the triangles running i -> j and j -> i, [n_edge, 2].
        tri_opposite_edges: edge opposite to each corner, shape [n_tri, 3], int32.
        vertex_edge_offsets, vertex_edges: CSR of the edges at each vertex, [n+1], [2 n_edge].
        vertex_tri_offsets, vertex_tris: CSR of the triangles at each vertex, [n+1], [3 n_tri].
    """

    triangles: np.ndarray
    edges: np.ndarray
    edge_wings: np.ndarray
    tri_opposite_edges: np.ndarray
    vertex_edge_offsets: np.ndarray
    vertex_edges: np.ndarray
    vertex_tri_offsets: np.ndarray
    vertex_tris: np.ndarray

    @property
    def vertex_count(self) -> int:
        return len(self.vertex_edge_offsets) - 1


def mean_bond_length0(mesh: RBCMesh) -> float:
    """Mean stress-free bond length l0 [µm] over the mesh's edges (it sets the WLC spring constant
    through the linear analysis, ``membrane.wlc_spring_constant``)."""
    tri, sf = mesh.triangles, mesh.stress_free
    edges = np.unique(np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1), axis=0)
    return float(np.linalg.norm(sf[edges[:, 0]] - sf[edges[:, 1]], axis=1).mean())


def load_rbc_mesh(path: str = _DATA_FILE) -> RBCMesh:
    """The shipped 1000-vertex cell (or a file with the same arrays), validated."""
    with np.load(path) as data:
        if not {"vertices", "stress_free", "triangles"} <= set(data.files):
            raise InputError("mesh.arrays", data.files, "an .npz holding the arrays vertices, stress_free and "
                             "triangles")
        mesh = RBCMesh(vertices=np.array(data["vertices"], dtype=np.float64),
                       stress_free=np.array(data["stress_free"], dtype=np.float64),
                       triangles=np.array(data["triangles"], dtype=np.int32))
    validate_mesh(mesh.vertices, mesh.triangles, expected_vertices=RBC_VERTEX_COUNT)
    validate_mesh(mesh.stress_free, mesh.triangles, expected_vertices=RBC_VERTEX_COUNT,
                  key="mesh.stress_free")
    return mesh


def load_cell_mesh(spec: str) -> RBCMesh:
    """``builtin:<name>`` (``warpdld/data/<name>.npz``) or a mesh file: .npz with the RBCMesh arrays, or
    any trimesh format (its vertices are then also the stress-free shape).

    Raises:
        InputError: ``cells.mesh`` naming the file, when it is unreadable or not a valid closed mesh.
    """
    if spec.startswith("builtin:"):
        return load_rbc_mesh(os.path.join(os.path.dirname(_DATA_FILE), spec[8:] + ".npz"))
    try:
        if spec.lower().endswith(".npz"):
            return load_rbc_mesh(spec)
        import trimesh

        m = trimesh.load(spec, force="mesh", process=False)
        v, t = np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int32)
        validate_mesh(v, t)
        return RBCMesh(vertices=v, stress_free=v.copy(), triangles=t)
    except InputError as e:
        raise InputError("cells.mesh", spec, f"{e.allowed} ({e.key}: {e.value})") from None
    except Exception as e:  # noqa: BLE001 (the parsers of numpy, zipfile and trimesh raise many types)
        raise InputError("cells.mesh", spec, f"a mesh file numpy or trimesh can read ({type(e).__name__}: "
                         f"{e})") from None


def validate_mesh(vertices: np.ndarray, triangles: np.ndarray, expected_vertices: int | None = None,
                  key: str = "mesh") -> None:
    """Raise InputError unless the mesh is a closed, oriented, outward, genus-0 triangulation.

    Args:
        vertices: positions, shape [n, 3].
        triangles: indices, shape [n_tri, 3].
        expected_vertices: required vertex count (1000 for the paper's cell), or None.
        key: name used in the error message.
    """
    vertices = np.asarray(vertices)
    triangles = np.asarray(triangles)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or not np.all(np.isfinite(vertices)):
        raise InputError(f"{key}.vertices", vertices.shape, "finite array of shape [n, 3]")
    n = len(vertices)
    if n == 0 or len(triangles) == 0:
        raise InputError(f"{key}.triangles", "none", "a non-empty triangulation")
    if expected_vertices is not None and n != expected_vertices:
        raise InputError(f"{key}.vertices", n, f"{expected_vertices} vertices")
    if triangles.ndim != 2 or triangles.shape[1] != 3 or not np.issubdtype(triangles.dtype, np.integer):
        raise InputError(f"{key}.triangles", triangles.shape, "integer array of shape [n_tri, 3]")
    if triangles.min(initial=0) < 0 or triangles.max(initial=0) >= n:
        raise InputError(f"{key}.triangles", int(triangles.max()), f"indices in [0, {n})")
    t = triangles.astype(np.int64)
    if np.any((t[:, 0] == t[:, 1]) | (t[:, 1] == t[:, 2]) | (t[:, 2] == t[:, 0])):
        raise InputError(f"{key}.triangles", "repeated vertex in a triangle", "three distinct vertices")
    directed = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    directed_key = directed[:, 0] * n + directed[:, 1]
    if len(np.unique(directed_key)) != len(directed_key):
        raise InputError(f"{key}.triangles", "a directed edge used twice",
                         "consistent orientation, each edge in exactly two triangles")
    reverse_key = directed[:, 1] * n + directed[:, 0]
    if not np.all(np.isin(reverse_key, directed_key)):
        raise InputError(f"{key}.triangles", "an edge with one triangle or opposite triangles "
                         "of equal orientation", "a closed, consistently oriented manifold")
    used = np.zeros(n, dtype=bool)
    used[t.ravel()] = True
    if not used.all():
        raise InputError(f"{key}.vertices", int(n - used.sum()), "no unreferenced vertices")
    n_edges = len(directed) // 2
    euler = n - n_edges + len(t)
    if euler != 2:
        raise InputError(f"{key}.triangles", f"Euler characteristic {euler}", "2 (a closed genus-0 surface)")
    a, b, c = vertices[t[:, 0]], vertices[t[:, 1]], vertices[t[:, 2]]
    if np.einsum("ij,ij->i", a, np.cross(b, c)).sum() <= 0.0:
        raise InputError(f"{key}.triangles", "inward orientation", "outward normals (positive volume)")
    # a closed surface can still be non-manifold at a vertex (two fans touching at a point)
    for_vertex = np.bincount(t.ravel(), minlength=n)
    degree = np.bincount(np.unique(np.sort(directed, axis=1), axis=0).ravel(), minlength=n)
    if np.any(for_vertex != degree):
        raise InputError(f"{key}.triangles", "a vertex whose triangles form more than one fan",
                         "a manifold surface")


def build_topology(triangles: np.ndarray, vertex_count: int) -> MeshTopology:
    """Edge list, edge wings and CSR adjacency of a validated closed mesh."""
    t = np.asarray(triangles, dtype=np.int64)
    n_tri = len(t)
    # the directed edge of corner m runs t[m] -> t[m+1]; its third vertex is t[m+2]
    src, dst, third = t.ravel(), np.roll(t, -1, axis=1).ravel(), np.roll(t, -2, axis=1).ravel()
    lo, hi = np.minimum(src, dst), np.maximum(src, dst)
    pair_key = lo * vertex_count + hi
    unique_keys, edge_of_directed = np.unique(pair_key, return_inverse=True)
    edges = np.stack([unique_keys // vertex_count, unique_keys % vertex_count], axis=1)
    wings = np.zeros((len(edges), 2), dtype=np.int64)
    forward = src < dst  # directed i -> j with i < j: wing k, else wing l
    wings[edge_of_directed[forward], 0] = third[forward]
    wings[edge_of_directed[~forward], 1] = third[~forward]
    # the directed edge of corner m (t[m] -> t[m+1]) is opposite to corner m+2
    directed_edge = edge_of_directed.reshape(n_tri, 3)
    tri_opposite = np.roll(directed_edge, 2, axis=1)

    def csr(owner: np.ndarray, item: np.ndarray):
        order = np.lexsort((item, owner))
        offsets = np.zeros(vertex_count + 1, dtype=np.int64)
        np.cumsum(np.bincount(owner, minlength=vertex_count), out=offsets[1:])
        return offsets.astype(np.int32), item[order].astype(np.int32)

    edge_ids = np.arange(len(edges))
    v_edge_off, v_edges = csr(edges.ravel(), np.repeat(edge_ids, 2))
    v_tri_off, v_tris = csr(t.ravel(), np.repeat(np.arange(n_tri), 3))
    return MeshTopology(triangles=t.astype(np.int32), edges=edges.astype(np.int32),
                        edge_wings=wings.astype(np.int32), tri_opposite_edges=tri_opposite.astype(np.int32),
                        vertex_edge_offsets=v_edge_off, vertex_edges=v_edges,
                        vertex_tri_offsets=v_tri_off, vertex_tris=v_tris)
