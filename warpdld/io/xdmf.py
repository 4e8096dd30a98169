"""XDMF sidecar of a run's output file, so that ParaView (or VisIt) opens it: File → Open ``out.xdmf``,
reader "Xdmf3 Reader S" (or "Xdmf Reader").

The sidecar holds no data, only XML that points into ``out.h5`` (the HDF5 layout: docs/output.md):

- ``walls``: a spatial collection of static triangle meshes, one per ``/static/walls/<name>`` (the post
  and the plates of the unit cell);
- ``flow_field``: a temporal collection, one structured grid per report of ``/fields/flow_field``
  with the node values ``velocity_um_s`` (vector, µm/s) and ``density_per_um3`` (µm⁻³), the bin
  averages of the report window, placed at the bin centres;
- ``cell``: a temporal collection of the membrane triangle mesh, step 0
  (``/static/cell/initial_vertices_um``) then every report of ``/fields/cell/vertices_um``
  (unwrapped: the cell leaves the unit cell downstream, the walls stay in it);
- ``particles`` (``output.fields`` with ``particles``): a temporal collection of point clouds
  (Polyvertex) of ``/fields/particles/position_um``.

Times are physical, in seconds (step × dt_s). The flow grid is a 3DSMesh with explicit node
coordinates because its arrays are stored [nx, ny, nz] with z fastest, the reverse of the order XDMF's
regular grids assume; the coordinates are written once, inline (the Domain's DataItem ``flow_nodes``),
and every grid refers to them.
"""
from __future__ import annotations

import contextlib
import json
import os
from xml.sax.saxutils import quoteattr

import h5py
import numpy as np

from ..errors import RunError
from .h5 import check_output_file, reading
from .paths import check_output_path

_FLOAT = 'NumberType="Float" Precision="4"'
_INT = 'NumberType="Int" Precision="4"'
_NODES = '<DataItem Reference="XML">/Xdmf/Domain/DataItem[@Name="flow_nodes"]</DataItem>'


def default_xdmf_path(h5_path: str) -> str:
    """``runs/x/out.h5`` → ``runs/x/out.xdmf``."""
    return os.path.splitext(h5_path)[0] + ".xdmf"


def write_xdmf(h5_path: str, xdmf_path: str | None = None) -> str:
    """Write the XDMF sidecar of ``h5_path`` (default :func:`default_xdmf_path`); returns its path.

    Raises:
        InputError: ``h5_path`` is not a complete warpdld output file, or ``xdmf_path`` cannot be written.
        RunError: exit code 2, writing failed after the checks (nothing is left behind).
    """
    check_output_file(h5_path)
    if xdmf_path is None:  # an empty --out is refused, not taken for the default
        xdmf_path = default_xdmf_path(h5_path)
    check_output_path("--out", xdmf_path)
    with reading(h5_path), h5py.File(h5_path, "r") as f:
        text = xdmf_text(f, os.path.relpath(os.path.abspath(h5_path), os.path.dirname(os.path.abspath(xdmf_path))))
    tmp = xdmf_path + ".tmp"
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, xdmf_path)  # a reader never sees half a file
    except OSError as e:  # disk full, say: no temporary file left behind
        with contextlib.suppress(OSError):
            os.remove(tmp)
        raise RunError(f"--out: could not write {xdmf_path} ({e.strerror or e})", exit_code=2) from None
    return xdmf_path


def xdmf_text(f: h5py.File, h5_ref: str) -> str:
    """The XDMF document of the open output file ``f``, referring to it as ``h5_ref``."""
    dt_s = json.loads(f.attrs["derived_json"])["dt_s"]
    lines = ['<?xml version="1.0" encoding="utf-8"?>',
             '<Xdmf Version="3.0">', "  <Domain>"]
    if "static/walls" in f:
        lines.append('    <Grid Name="walls" GridType="Collection" CollectionType="Spatial">')
        for name, g in f["static/walls"].items():
            lines += _triangle_grid(name, h5_ref, g["triangles"], _hdf(h5_ref, g["vertices_um"]), indent=6)
        lines.append("    </Grid>")
    if "fields/flow_field" in f:
        lines += _flow_field(f, h5_ref, dt_s)
    if "fields/cell" in f and "static/cell" in f:
        lines += _cell(f, h5_ref, dt_s)
    if "fields/particles" in f:
        lines += _particles(f, h5_ref, dt_s)
    lines += ["  </Domain>", "</Xdmf>", ""]
    return "\n".join(lines)


def _hdf(h5_ref: str, ds: h5py.Dataset) -> str:
    kind = _INT if ds.dtype.kind in "iu" else _FLOAT
    dims = " ".join(str(n) for n in ds.shape)
    return f'<DataItem Dimensions="{dims}" {kind} Format="HDF">{h5_ref}:{ds.name}</DataItem>'


def _row(h5_ref: str, ds: h5py.Dataset, k: int) -> str:
    """Row ``k`` of a dataset [n, ...] as a hyperslab DataItem of shape [...] (without the leading 1,
    which ParaView's XDMF2 reader refuses)."""
    rest = ds.shape[1:]
    dims = " ".join(str(n) for n in rest)
    zeros, ones = " ".join(["0"] * len(rest)), " ".join(["1"] * len(rest))
    return (f'<DataItem ItemType="HyperSlab" Dimensions="{dims}">'
            f'<DataItem Dimensions="3 {len(rest) + 1}" Format="XML">{k} {zeros} 1 {ones} 1 {dims}</DataItem>'
            f'{_hdf(h5_ref, ds)}</DataItem>')


def _triangle_grid(name, h5_ref, triangles, geometry_item, indent, time_s=None) -> list[str]:
    pad = " " * indent
    out = [f'{pad}<Grid Name={quoteattr(name)} GridType="Uniform">']
    if time_s is not None:
        out.append(f'{pad}  <Time Value="{time_s:.9g}"/>')
    out += [f'{pad}  <Topology TopologyType="Triangle" NumberOfElements="{triangles.shape[0]}">'
            f'{_hdf(h5_ref, triangles)}</Topology>',
            f'{pad}  <Geometry GeometryType="XYZ">{geometry_item}</Geometry>', f"{pad}</Grid>"]
    return out


def _flow_field(f, h5_ref, dt_s) -> list[str]:
    g = f["fields/flow_field"]
    velocity, density, steps = g["velocity_um_s"], g["density_per_um3"], g["step"][()]
    dims = velocity.shape[1:4]
    box = json.loads(f.attrs["config_json"])["geometry"]["box_um"]
    # the driver's sampler: bins of box/dims from the origin (warpdld.driver._flow_sampler)
    axes = [(np.arange(n) + 0.5) * (length / n) for n, length in zip(dims, box)]
    nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    coords = "\n".join(" ".join(f"{v:.6g}" for v in p) for p in nodes)
    topology = f'<Topology TopologyType="3DSMesh" Dimensions="{" ".join(map(str, dims))}"/>'
    out = [f'    <DataItem Name="flow_nodes" Dimensions="{len(nodes)} 3" {_FLOAT} Format="XML">',
           coords, "    </DataItem>",
           '    <Grid Name="flow_field" GridType="Collection" CollectionType="Temporal">']
    for k, step in enumerate(steps):
        out += [f'      <Grid Name="flow_field {k}" GridType="Uniform">',
                f'        <Time Value="{step * dt_s:.9g}"/>', f"        {topology}",
                f'        <Geometry GeometryType="XYZ">{_NODES}</Geometry>',
                f'        <Attribute Name="velocity_um_s" AttributeType="Vector" Center="Node">'
                f'{_row(h5_ref, velocity, k)}</Attribute>',
                f'        <Attribute Name="density_per_um3" AttributeType="Scalar" Center="Node">'
                f'{_row(h5_ref, density, k)}</Attribute>', "      </Grid>"]
    out.append("    </Grid>")
    return out


def _cell(f, h5_ref, dt_s) -> list[str]:
    static, frames = f["static/cell"], f["fields/cell"]
    triangles = static["triangles"]
    out = ['    <Grid Name="cell" GridType="Collection" CollectionType="Temporal">']
    if "initial_vertices_um" in static:
        out += _triangle_grid("cell step 0", h5_ref, triangles, _hdf(h5_ref, static["initial_vertices_um"]),
                              indent=6, time_s=0.0)
    for k, step in enumerate(frames["step"][()]):
        out += _triangle_grid(f"cell step {step}", h5_ref, triangles, _row(h5_ref, frames["vertices_um"], k),
                              indent=6, time_s=step * dt_s)
    out.append("    </Grid>")
    return out


def _particles(f, h5_ref, dt_s) -> list[str]:
    g = f["fields/particles"]
    positions = g["position_um"]
    out = ['    <Grid Name="particles" GridType="Collection" CollectionType="Temporal">']
    for k, step in enumerate(g["step"][()]):
        out += [f'      <Grid Name="particles step {step}" GridType="Uniform">',
                f'        <Time Value="{step * dt_s:.9g}"/>',
                f'        <Topology TopologyType="Polyvertex" NumberOfElements="{positions.shape[1]}"/>',
                f'        <Geometry GeometryType="XYZ">{_row(h5_ref, positions, k)}</Geometry>', "      </Grid>"]
    out.append("    </Grid>")
    return out
