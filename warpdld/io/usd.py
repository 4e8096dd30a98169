"""USD export of a run's output file, for viewing in Omniverse, usdview or Blender.

The stage (``metersPerUnit`` = 1e-6: one unit is one µm; z up; default prim ``/World``):

- ``/World/walls/<name>``: one static ``UsdGeom.Mesh`` per solid of ``/static/walls`` (the post, the
  plates), in the unit cell;
- ``/World/cell``: a ``UsdGeom.Mesh`` from ``/static/cell/triangles`` whose points are time-sampled
  from step 0 (``/static/cell/initial_vertices_um``) and every kept report of
  ``/fields/cell/vertices_um`` (``what="cell"``), or
- ``/World/particles``: a ``UsdGeom.Points`` prim time-sampled from ``/fields/particles/position_um``
  (``what="particles"``).

Time codes are physical time: time code = t / (frame interval) with ``timeCodesPerSecond`` =
1 / (frame interval in s), the frame interval being ``every_steps`` (or ``output.interval``) steps of
dt, so one time code per frame and t = timeCode / timeCodesPerSecond. ``startTimeCode`` and
``endTimeCode`` span the samples; each animated prim's ``warpdld:step`` attribute holds the step of each
time code, and the root layer's customLayerData the time step ``warpdld:dt_s`` and the source file.
``pxr`` (usd-core) is imported only inside :func:`export_usd`.
"""
from __future__ import annotations

import h5py
import numpy as np

from ..errors import InputError, RunError
from .h5 import check_output_file, reading
from .paths import check_output_path

WHAT = ("particles", "cell")
SUFFIXES = (".usda", ".usd", ".usdc")  # what Sdf.Layer.Export infers a format from
_PARTICLE_WIDTH_UM = 0.5  # drawn diameter, close to the fluid resolution ρ^(-1/3) = 0.48 µm


def default_what(h5_path: str) -> str:
    """What a run's file holds to export: ``"cell"`` if it has cell frames, else ``"particles"``.

    Raises:
        InputError: the file holds neither.
    """
    check_output_file(h5_path)
    with reading(h5_path), h5py.File(h5_path, "r") as f:
        return _held(f, h5_path)


def _held(f: h5py.File, h5_path: str) -> str:
    for what in ("cell", "particles"):
        if f"fields/{what}" in f:
            return what
    raise InputError("OUT.h5", h5_path, "a file with /fields/cell or /fields/particles (output.fields "
                     "with `cell` or `particles`)")


def export_usd(h5_path: str, usd_path: str, what: str | None = None, every_steps: int = 0) -> int:
    """Write the walls and the trajectory of ``what`` from ``h5_path`` to ``usd_path`` (.usda, .usd[c]).

    Args:
        h5_path: output file of a run.
        usd_path: stage to create (replaced if it exists).
        what: ``"particles"``, ``"cell"`` or ``None`` (:func:`default_what`).
        every_steps: keep only reports whose step is a multiple of this; 0 keeps all.

    Returns:
        The number of time samples written.

    Raises:
        InputError: not a complete warpdld output file, ``what`` unknown or not in the file, or
            ``usd_path`` without a USD suffix (:data:`SUFFIXES`) or not writable (checked first).
        RunError: exit code 2, the stage could not be written.
    """
    if what is not None and what not in WHAT:
        raise InputError("what", what, "one of " + ", ".join(repr(w) for w in WHAT))
    meta = check_output_file(h5_path)
    if not usd_path.endswith(SUFFIXES):
        raise InputError("--out", usd_path, "a USD file: " + ", ".join(SUFFIXES))
    check_output_path("--out", usd_path)
    try:
        from pxr import Sdf, Tf, Usd, UsdGeom, Vt
    except ImportError:
        raise InputError("usd", "usd-core", "the usd-core package installed (pip install usd-core)") from None
    with reading(h5_path), h5py.File(h5_path, "r") as f:
        what = what or _held(f, h5_path)
        if f"fields/{what}" not in f:
            raise InputError("what", what, f"a group the file holds (it has no /fields/{what})")
        rows = f[f"fields/{what}"]
        points = rows["position_um" if what == "particles" else "vertices_um"][()]
        steps = rows["step"][()]
        walls = {name: (g["vertices_um"][()], g["triangles"][()])
                 for name, g in f["static/walls"].items()} if "static/walls" in f else {}
        cell = f["static/cell"] if what == "cell" else None
        triangles = cell["triangles"][()] if cell is not None else None
        if cell is not None and "initial_vertices_um" in cell:  # the step-0 frame
            points = np.concatenate([cell["initial_vertices_um"][()][None], points])
            steps = np.concatenate([[0], steps])
        dt_s, interval = meta["derived"]["dt_s"], meta["config"]["output"]["interval"]
    keep = np.flatnonzero(steps % every_steps == 0) if every_steps else np.arange(len(steps))
    frame_steps = every_steps or interval
    codes = steps[keep] / frame_steps

    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1e-6)
    stage.SetTimeCodesPerSecond(1.0 / (frame_steps * dt_s))
    stage.SetStartTimeCode(float(codes[0]) if len(codes) else 0.0)
    stage.SetEndTimeCode(float(codes[-1]) if len(codes) else 0.0)
    stage.GetRootLayer().customLayerData = {"warpdld:dt_s": float(dt_s), "warpdld:source": h5_path,
                                            "warpdld:steps_per_time_code": int(frame_steps)}
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    if walls:
        UsdGeom.Scope.Define(stage, "/World/walls")
    for name, (vertices, tris) in walls.items():
        _mesh(stage, f"/World/walls/{name}", tris, UsdGeom, Vt).CreatePointsAttr(_vec3(vertices, Vt))
    if what == "particles":
        prim = UsdGeom.Points.Define(stage, "/World/particles")
        prim.CreateWidthsAttr(Vt.FloatArray([_PARTICLE_WIDTH_UM]))
        prim.SetWidthsInterpolation(UsdGeom.Tokens.constant)
    else:
        prim = _mesh(stage, "/World/cell", triangles, UsdGeom, Vt)
    step_attr = prim.GetPrim().CreateAttribute("warpdld:step", Sdf.ValueTypeNames.Int64)
    points_attr = prim.CreatePointsAttr()
    for code, k in zip(codes, keep):
        points_attr.Set(_vec3(points[k], Vt), float(code))
        step_attr.Set(int(steps[k]), float(code))
    try:
        if not stage.GetRootLayer().Export(usd_path):
            raise RunError(f"--out: could not write {usd_path}", exit_code=2)
    except Tf.ErrorException as e:  # its text is several lines
        raise RunError(f"--out: could not write {usd_path} ({' '.join(str(e).split())})", exit_code=2) from None
    return len(keep)


def _mesh(stage, path, triangles, UsdGeom, Vt):
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(triangles)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray(np.asarray(triangles, np.int32).ravel().tolist()))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)  # flat triangles, not a subdivision surface
    return mesh


def _vec3(points, Vt):
    return Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(points, np.float32))
