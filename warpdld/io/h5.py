"""The HDF5 output file of a run (schema ``warpdld/1``).

Layout (every appended group has one row per report; n = number of reports written):

Root attributes
    ``schema``           str, ``"warpdld/1"``
    ``warpdld_version``  str, version that created the file
    ``config_json``      str, the resolved scene (:func:`warpdld.scene.scene_to_dict`) as JSON
    ``units_json``       str, the unit system (:meth:`warpdld.units.UnitSystem.as_dict`, SI per sim unit)
    ``derived_json``     str, derived numbers printed at the start (Re, Ma, Ca, Ca_κ, Γ, dt_s, ...)
    ``resumed_at_steps`` int64 [k], the checkpoint step of each resume (empty if never resumed)

``/stats`` (``output.fields`` has ``stats``), resizable 1-D datasets
    ``step``  int64 [n], time step of the report
    further scalars chosen by the driver, float64 [n] (e.g. ``time_s`` [s], ``temperature_kT``)

``/fields/<name>`` for ``flow_field``, ``cell``, ``particles``, datasets resizable along axis 0
    ``step``  int64 [n]
    arrays [n, ...] chosen by the driver; by convention ``/fields/particles/position_um`` float32
    [n, N, 3] µm and ``/fields/cell/vertices_um`` float32 [n, V, 3] µm (read by :mod:`warpdld.io.usd`)

``/analysis`` attributes set at the end of a run (:meth:`H5Writer.write_attrs`), e.g. the flow summary
    ``u_max``, ``U_ave``, ``Re``, ``Ma``, ``flow_angle_deg``, ``beta_um``, ``two_beta_um`` (see
    :func:`warpdld.analysis.flow.flow_summary`; simulation units unless the name says otherwise)

``/static/<name>`` datasets written once, e.g. ``/static/cell/triangles`` int32 [T, 3]

Every dataset carries a ``unit`` attribute (UDUNITS-style text, ``"1"`` for counts, indices and ratios):
the one the caller gives, else the one its name's suffix states (:func:`unit_of`). The whole layout as
the driver writes it is in docs/output.md. The set of datasets of a group, their dtypes and trailing
shapes are fixed by the group's first row; a later row that differs is refused (HOOMD ``HDF5Log`` style).

Crash safety: the new file is flushed right after it is created and after every static write, and
:meth:`H5Writer.flush` (called after each report) flushes HDF5 and fsyncs the file, so the file on
disk is valid from its creation and a process killed between flushes leaves it as of the last one. On
resume, :meth:`H5Writer.resume` reopens the file and cuts every group back to rows with step ≤ the
checkpoint's step, so rows written after the last checkpoint are not duplicated.
"""
from __future__ import annotations

import contextlib
import json
import os

import h5py
import numpy as np

from .. import __version__
from ..errors import InputError

SCHEMA = "warpdld/1"
_JSON_ATTRS = ("config_json", "units_json", "derived_json")  # set by H5Writer: a file without one is damaged
_CHUNK_BYTES = 1 << 20  # ~1 MiB chunks: whole rows of large fields, many rows of scalars

# name suffix → unit, longest suffix first (``mean_vx_um_s`` is a speed, not a time)
_SUFFIX_UNITS = (("_per_um3", "µm⁻³"), ("_per_s", "1/s"), ("_um_s", "µm/s"), ("_um2", "µm²"),
                 ("_um3", "µm³"), ("_um", "µm"), ("_Pas", "Pa·s"), ("_kT", "kT"), ("_pN", "pN"),
                 ("_deg", "°"), ("_s", "s"))


def unit_of(name: str) -> str:
    """Unit of a dataset named by the project's suffix convention (``time_s`` → ``"s"``,
    ``vertices_um`` → ``"µm"``, ``velocity_um_s`` → ``"µm/s"``); a name without a unit suffix is a
    count, an index or a ratio: ``"1"``."""
    for suffix, unit in _SUFFIX_UNITS:
        if name.endswith(suffix):
            return unit
    return "1"


def check_output_file(path: str, key: str = "OUT.h5") -> dict:
    """Raise InputError unless ``path`` is an existing, readable HDF5 file with this schema and its
    ``*_json`` attributes (one line, exit 2); returns them decoded: ``{"config": ..., "units": ...,
    "derived": ...}``."""
    if not os.path.isfile(path):
        raise InputError(key, path, "an existing warpdld output file")
    if not h5py.is_hdf5(path):
        raise InputError(key, path, "a warpdld HDF5 output file (this file is not HDF5)")
    with reading(path, key), h5py.File(path, "r") as f:
        if f.attrs.get("schema") != SCHEMA:
            raise InputError(key, path, f"an HDF5 file with schema {SCHEMA!r}")
        meta = {}
        for name in _JSON_ATTRS:
            try:
                value = json.loads(f.attrs[name]) if name in f.attrs else None
            except (TypeError, ValueError):  # ValueError: a JSONDecodeError, or text that is not UTF-8
                value = None
            if not isinstance(value, dict):
                raise InputError(key, path, f"a complete warpdld output file (its attribute {name} is "
                                 f"{'not a JSON object' if name in f.attrs else 'missing'})")
            meta[name[:-5]] = value
    return meta


@contextlib.contextmanager
def reading(path: str, key: str = "OUT.h5"):
    """Report what reading a damaged output file raises as one InputError line: OSError (truncated or
    corrupt) and KeyError (a dataset, an attribute or a config entry missing). Wrap only the reading,
    so that a bug elsewhere still shows as an internal error."""
    try:
        yield
    except OSError as e:
        raise InputError(key, path, f"a complete warpdld output file (it cannot be read: {_one_line(e)})") from None
    except KeyError as e:
        raise InputError(key, path, f"a complete warpdld output file (an entry is missing: {_one_line(e)})") from None


def _one_line(e: Exception) -> str:
    return " ".join(str(e.args[0] if len(e.args) == 1 else e).split())


class H5Writer:
    """Appends report rows to an output file; see the module docstring for the layout.

    Args:
        path: file to create; it must not exist (use :meth:`resume` to continue one).
        config: resolved scene, :func:`warpdld.scene.scene_to_dict`.
        units: unit system, :meth:`warpdld.units.UnitSystem.as_dict`.
        derived: derived dimensionless numbers and scales (JSON-serialisable).
    """

    def __init__(self, path: str, config: dict, units: dict, derived: dict, *, _file: h5py.File | None = None):
        if _file is None:
            _file = h5py.File(path, "x")
            _file.attrs.update({"schema": SCHEMA, "warpdld_version": __version__,
                                "config_json": json.dumps(config), "units_json": json.dumps(units),
                                "derived_json": json.dumps(derived),
                                "resumed_at_steps": np.zeros(0, np.int64)})
        self.path, self._f = path, _file
        self.flush()  # valid on disk from now on: a kill before the first report leaves a readable file

    @classmethod
    def resume(cls, path: str, step: int) -> "H5Writer":
        """Reopen ``path`` for appending and drop every row with step > ``step`` (the checkpoint's)."""
        try:
            f = h5py.File(path, "a")
        except OSError as e:
            raise InputError("output file", path, f"a readable warpdld HDF5 file to resume ({e})") from None
        if f.attrs.get("schema") != SCHEMA:
            f.close()
            raise InputError("output file", path, f"an HDF5 file with schema {SCHEMA!r}")
        for group in _row_groups(f):
            keep = int(np.searchsorted(group["step"][()], step, side="right"))
            keep = min(keep, *(ds.shape[0] for ds in group.values()))  # a row cut short by a kill goes too
            for ds in group.values():
                ds.resize(keep, axis=0)
        f.attrs["resumed_at_steps"] = np.append(f.attrs["resumed_at_steps"], np.int64(step))
        return cls(path, {}, {}, {}, _file=f)

    def append(self, group: str, step: int, units: dict[str, str] | None = None, **arrays) -> None:
        """Append one row to ``group`` (``"stats"`` or ``"fields/<name>"``).

        Args:
            group: group path below the root.
            step: time step of the row, stored in the group's ``step`` dataset.
            units: unit attribute per dataset name, stored when the group is created; a dataset not
                named here gets :func:`unit_of` its name.
            **arrays: one value per dataset: a scalar or an array of the group's fixed row shape.
        """
        rows = {"step": np.asarray(step, np.int64), **{k: np.asarray(v) for k, v in arrays.items()}}
        if group not in self._f:
            g = self._f.create_group(group)
            for name, a in rows.items():
                chunk_rows = max(1, min(1024, _CHUNK_BYTES // max(1, a.nbytes)))
                ds = g.create_dataset(name, shape=(0, *a.shape), maxshape=(None, *a.shape), dtype=a.dtype,
                                      chunks=(chunk_rows, *(max(1, n) for n in a.shape)))
                ds.attrs["unit"] = (units or {}).get(name) or unit_of(name)
        g = self._f[group]
        if set(g) != set(rows):
            raise ValueError(f"{group}: datasets {sorted(rows)} differ from the file's {sorted(g)}")
        for name, a in rows.items():
            ds = g[name]
            if ds.shape[1:] != a.shape or ds.dtype != a.dtype:
                raise ValueError(f"{group}/{name}: row {a.dtype}{list(a.shape)} differs from the file's "
                                 f"{ds.dtype}{list(ds.shape[1:])}")
        for name, a in rows.items():
            ds = g[name]
            ds.resize(ds.shape[0] + 1, axis=0)
            ds[-1] = a

    def write_static(self, group: str, **arrays) -> None:
        """Write datasets that do not change during the run to ``/static/<group>`` (once; on a resumed
        file an identical array is accepted, a different one refused); unit attributes by
        :func:`unit_of`. Flushed at once, so a resumed run finds them."""
        g = self._f.require_group(f"static/{group}")
        for name, a in arrays.items():
            a = np.asarray(a)
            if name in g:
                if g[name].dtype != a.dtype or not np.array_equal(g[name][()], a):
                    raise ValueError(f"static/{group}/{name} differs from the one in the file")
            else:
                g.create_dataset(name, data=a).attrs["unit"] = unit_of(name)
        self.flush()

    def read(self, group: str) -> dict[str, np.ndarray]:
        """All datasets of ``group`` as written so far (resumed runs included), as numpy arrays."""
        return {k: v[()] for k, v in self._f[group].items()}

    def write_attrs(self, group: str, **values) -> None:
        """Set scalar attributes of ``/<group>`` (e.g. ``analysis``: results computed at the end of a
        run); a later call, after a resume, replaces them."""
        g = self._f.require_group(group)
        for name, v in values.items():
            g.attrs[name] = v

    def flush(self) -> None:
        """Flush HDF5 buffers and fsync the file, so the rows written so far survive a crash."""
        self._f.flush()
        os.fsync(self._f.id.get_vfd_handle())

    def close(self) -> None:
        if self._f.id.valid:
            self.flush()
            self._f.close()

    def __enter__(self) -> "H5Writer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _row_groups(f: h5py.File) -> list[h5py.Group]:
    groups = [f["stats"]] if "stats" in f else []
    return groups + (list(f["fields"].values()) if "fields" in f else [])


def read_attrs(path: str) -> dict:
    """Root attributes of an output file, with the ``*_json`` ones decoded (key without ``_json``)."""
    with h5py.File(path, "r") as f:
        out = {}
        for k, v in f.attrs.items():
            if k.endswith("_json"):
                out[k[:-5]] = json.loads(v)
            else:
                out[k] = v.tolist() if isinstance(v, np.ndarray) else v
    return out


def read_group(path: str, group: str) -> dict[str, np.ndarray]:
    """All datasets of one group of an output file, as numpy arrays."""
    with h5py.File(path, "r") as f:
        if group not in f:
            raise InputError("group", group, f"a group of {path} ({', '.join(_all_groups(f))})")
        return {k: v[()] for k, v in f[group].items()}


def _all_groups(f: h5py.File) -> list[str]:
    names = []
    f.visititems(lambda name, obj: names.append(name) if isinstance(obj, h5py.Group) else None)
    return names
