"""warpdld: red blood cells flowing through deterministic-lateral-displacement devices.

SDPD fluid with spin (Müller, Fedosov & Gompper 2015), frozen-particle walls and the Fedosov (2010)
membrane, written as NVIDIA Warp kernels that run on the CPU and on CUDA GPUs from one code path.
"""
import os as _os

__version__ = "0.1.0"

# Installed, the kernels are the subpackage warpdld/kernels. In a plain source checkout (PYTHONPATH
# pointing at the repository) they sit at the top level in kernels/: make that folder the subpackage.
_here = _os.path.dirname(__file__)
if not _os.path.isdir(_os.path.join(_here, "kernels")):
    _root = _os.path.dirname(_here)
    if _os.path.isfile(_os.path.join(_root, "kernels", "__init__.py")):
        __path__.append(_root)  # noqa: F821  (module attribute of a package)

# The public Python API (docs/python.md), imported on first use so that `import warpdld` does not start
# Warp: name → the module that defines it. Thin on purpose: these are the modules' own objects.
_PUBLIC = {
    # scenes and the run job
    "load_scene": "scene", "scene_from_dict": "scene", "scene_to_dict": "scene", "build": "builder",
    "build_simulation": "builder", "Simulation": "simulation", "run_scene": "driver", "InputError": "errors",
    # diagnostics
    "FlowSampler": "walls", "flow_summary": "analysis.flow", "gap_profile": "analysis.flow",
    "first_stream_width": "analysis.flow", "inglis_critical_diameter": "analysis.flow",
    "cell_dynamics": "analysis.dld_cell", "displacement_index": "analysis.dld_cell",
    "post_distances": "analysis.dld_cell", "summarise": "analysis.dld_cell", "verdict": "analysis.dld_cell",
    # writers and readers
    "H5Writer": "io.h5", "read_attrs": "io.h5", "read_group": "io.h5", "save_checkpoint": "io.checkpoint",
    "load_checkpoint": "io.checkpoint", "export_usd": "io.usd", "write_xdmf": "io.xdmf", "plot_run": "plots",
}
__all__ = [*_PUBLIC, "__version__"]


def __getattr__(name):
    if name in _PUBLIC:
        import importlib

        return getattr(importlib.import_module(f"{__name__}.{_PUBLIC[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted({*globals(), *_PUBLIC})
