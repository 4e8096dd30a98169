"""The ``warpdld`` command: parse, call one function, map errors to exit codes.

Exit codes: 0 success, 1 a validation case failed, 2 bad input (one line ``warpdld: ...`` on stderr, no
traceback, no output directory left behind) or an output that cannot be written, 3 a failed simulation
(watchdog) or an internal error (one line; the traceback in a log file), 130 interrupted.
"""
from __future__ import annotations

import argparse
import difflib
import importlib.util
import inspect
import json
import os
import re
import shutil
import sys
import tomllib

from . import __version__
from .errors import InputError, RunError

_DEVICE_HELP = "cpu, cuda or cuda:N (default: the first CUDA device, else cpu)"


class _UsageError(Exception):
    """An argparse error, shown as one line instead of usage + message."""


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)  # a case option like --j must not become --json
        super().__init__(*args, **kwargs)

    def error(self, message):
        raise _UsageError(f"{self.prog}: {message}")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand (also used to generate the README CLI reference)."""
    device = _Parser(add_help=False)
    device.add_argument("--device", metavar="DEVICE", help=_DEVICE_HELP)
    p = _Parser(prog="warpdld", description="Red blood cells in DLD devices: SDPD + membrane in Warp.")
    p.add_argument("--version", action="version", version=f"warpdld {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    r = sub.add_parser("run", parents=[device], help="run a scene",
                       description="Run SCENE (a TOML file or a builtin scene name such as 'default').")
    r.add_argument("scene", metavar="SCENE")
    r.add_argument("--out", metavar="DIR", help="output directory (default: runs/<scene name>); must be "
                   "new or empty unless --resume")
    r.add_argument("-o", dest="overrides", metavar="SECTION.KEY=VALUE", action="append", default=[],
                   help="override a scene value (TOML syntax, bare words are strings); repeatable")
    r.add_argument("--resume", action="store_true", help="continue the run in DIR from its checkpoint")
    r.add_argument("--flow-cache", metavar="DIR", help="directory of developed flow-only states that a cell "
                   "run's pre-run reuses (default: $WARPDLD_CACHE/flows, i.e. ~/.cache/warpdld/flows)")

    v = sub.add_parser("validate", parents=[device], help="run a validation case",
                       description="Run validation CASE; further --name VALUE options go to the case "
                       "function as keyword arguments (e.g. --row-shift 2.4); an option the case does not "
                       "take is an input error. Exit 0 if every row passed, 1 otherwise.")
    v.add_argument("case", metavar="CASE", nargs="?")
    v.add_argument("--list", action="store_true", help="print the cases, one line each, with their options")
    v.add_argument("--quick", action="store_true", help="small CPU-sized version of the case")
    v.add_argument("--json", action="store_true", help="one JSON object per checked quantity per line")

    sub.add_parser("info", parents=[device], help="versions, devices and the kernel cache",
                   description="Print versions, devices and the Warp kernel cache directory.")

    u = sub.add_parser("export-usd", help="export a trajectory to USD",
                       description="Export particle or cell trajectories of OUT.h5 to a USD stage.")
    u.add_argument("h5", metavar="OUT.h5")
    u.add_argument("--out", metavar="FILE", help="USD file (.usda, .usd, .usdc; default: OUT.usda)")
    u.add_argument("--what", choices=("particles", "cell"), default=None,
                   help="what to export (default: the cell if the file holds one, else the particles)")
    u.add_argument("--every", metavar="STEPS", type=int, default=0,
                   help="keep reports whose step is a multiple of STEPS (default: all)")

    x = sub.add_parser("export-xdmf", help="write the XDMF sidecar that opens OUT.h5 in ParaView",
                       description="Write OUT.xdmf beside OUT.h5: the flow field, the walls and the cell "
                       "mesh over time, read by ParaView's XDMF reader from OUT.h5.")
    x.add_argument("h5", metavar="OUT.h5")
    x.add_argument("--out", metavar="FILE", help="XDMF file (default: OUT.xdmf)")

    pl = sub.add_parser("plot", help="PNG figures of a run (or of a sweep: plot modes DIR)",
                        description="Draw PNGs of RUN.h5: the cell's path over the post lattice, θ, θ_D, "
                        "a/a0 and W_eff against time, the mid-plane flow field (Chien et al. Figs. 1c, "
                        "6-8). `plot modes DIR` draws a sweep's mode diagram instead. Needs matplotlib "
                        "(pip install '.[plot]').")
    pl.add_argument("target", metavar="RUN.h5|modes")
    pl.add_argument("sweep_dir", metavar="DIR", nargs="?", help="with `modes`: the sweep workspace")
    pl.add_argument("--out", metavar="DIR", help="folder of the PNGs (default: beside RUN.h5)")

    from .sweep.commands import add_parsers

    add_parsers(sub, device)  # sweep (run, status, collect, plot) and design
    return p


def resolve_device(arg: str | None, key: str = "--device") -> str:
    """``None``/``"auto"`` → first CUDA device, else ``"cpu"``; ``"cuda"`` → ``"cuda:0"``.

    Raises:
        InputError: malformed name, or a CUDA device that does not exist.
    """
    if arg == "cpu":
        return "cpu"
    if arg is not None and not re.fullmatch(r"auto|cuda(:\d+)?", arg):
        raise InputError(key, arg, "cpu, cuda or cuda:N")
    n = _init_warp().get_cuda_device_count()
    if arg in (None, "auto"):
        return "cuda:0" if n else "cpu"
    index = int(arg.partition(":")[2] or 0)
    if index >= n:
        allowed = f"cpu or cuda:0 ... cuda:{n - 1}" if n else "cpu (no CUDA device found)"
        raise InputError(key, arg, allowed)
    return f"cuda:{index}"


def tool_device(arg: str | None, prog: str) -> str:
    """:func:`resolve_device` for the ``tools/`` scripts: a bad device is one line on stderr, naming
    the script, and exit 2."""
    try:
        return resolve_device(arg)
    except InputError as e:
        print(f"{prog}: {e}", file=sys.stderr)
        raise SystemExit(2) from None


def _init_warp():
    """Initialise Warp without its banner and without the native "no CUDA driver" line on stderr, so
    that an error stays one line; the devices found are what ``info`` and device errors report."""
    import warp as wp

    level, wp.config.log_level = wp.config.log_level, wp.LOG_ERROR
    saved, null = os.dup(2), os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 2)
    try:
        wp.init()  # a no-op once initialised
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(null)
        wp.config.log_level = level
    return wp


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code."""
    try:
        from .sweep.commands import design_command, sweep_command, with_default_action

        argv = with_default_action(list(sys.argv[1:] if argv is None else argv))
        args, extra = build_parser().parse_known_args(argv)
        if extra and args.command != "validate":
            raise _UsageError(f"warpdld {args.command}: unrecognized arguments: {' '.join(extra)}")
        return {"run": _run, "validate": _validate, "info": _info, "export-usd": _export_usd,
                "export-xdmf": _export_xdmf, "plot": _plot,
                "sweep": sweep_command, "design": design_command}[args.command](args, extra)
    except InputError as e:
        print(f"warpdld: {e}", file=sys.stderr)
        return 2
    except _UsageError as e:
        print(e, file=sys.stderr)
        return 2
    except RunError as e:
        print(f"warpdld: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print("warpdld: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # noqa: BLE001 (an internal error: one line, exit 3, the traceback in a log)
        import tempfile
        import traceback

        fd, path = tempfile.mkstemp(prefix="warpdld-error-", suffix=".log")
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            traceback.print_exc(file=fh)
        print(f"warpdld: internal error: {type(e).__name__}: {e} (traceback in {path})", file=sys.stderr)
        return 3


def _run(args, extra) -> int:
    from .scene import load_scene

    scene = load_scene(args.scene, args.overrides)
    if args.device:
        device = resolve_device(args.device)
    else:
        device = resolve_device(scene.run.device, "run.device")
    out = os.path.join("runs", os.path.splitext(os.path.basename(args.scene))[0]) if args.out is None else args.out
    existed = os.path.exists(out)
    if existed and not os.path.isdir(out):
        raise InputError("--out", out, "a directory")
    if args.resume and not existed:
        raise InputError("--out", out, "an existing output directory to --resume")
    if not args.resume and existed and os.listdir(out):
        raise InputError("--out", out, "a new or empty directory (or --resume to continue it)")
    wp = _init_warp()
    wp.config.log_level = wp.LOG_WARNING  # progress lines, not kernel-cache lines
    from . import driver

    try:
        return driver.run_scene(scene, out, device, args.resume,
                                **({"flow_cache": args.flow_cache} if args.flow_cache else {}))
    except InputError:
        # bad input found while setting up: leave nothing behind that this call created
        if not existed:
            shutil.rmtree(out, ignore_errors=True)
        raise


def _validate(args, extra) -> int:
    from . import validate

    if args.list:
        if extra or args.case is not None:
            raise _UsageError(f"warpdld validate --list: unrecognized arguments: "
                              f"{' '.join(([args.case] if args.case is not None else []) + extra)}")
        for name in validate.case_names():
            print(validate.case_summary(name))
        return 0
    if args.case is None:
        raise _UsageError("warpdld validate: the following arguments are required: CASE (or --list)")
    wp = _init_warp()  # before any case starts Warp, so that its banner stays out of --json output
    if args.json:
        wp.config.log_level = wp.LOG_WARNING  # module-load lines would break one JSON object per line
    device = resolve_device(args.device)
    names = validate.case_names()
    if args.case not in names:
        raise InputError("CASE", args.case, "one of " + ", ".join(names))
    case = validate.get_case(args.case)
    options = _case_options(args.case, extra)
    if importlib.util.find_spec("scipy") is None:  # the cases' host-side fits and pair searches
        raise InputError("validate", args.case, "scipy installed: python3 -m pip install '.[validate]'")
    rows = case(device, args.quick, **options)
    if args.json:
        for row in rows:
            print(json.dumps(row.as_dict()), flush=True)
    else:
        _print_table(rows)
    return 0 if rows and all(row.passed for row in rows) else 1


def _case_options(case_name: str, extra: list[str]) -> dict:
    """``--row-shift 2.4 --flag`` → ``{"row_shift": 2.4, "flag": True}``, checked against the case's
    named keyword parameters (``validate.case_options``); values use TOML syntax, bare words are strings."""
    from .scene import MAX_SEED
    from .validate import case_options

    named = case_options(case_name)
    options, i = {}, 0
    while i < len(extra):
        token = extra[i]
        if not token.startswith("--") or len(token) < 3:
            raise _UsageError(f"warpdld validate: unrecognized argument {token!r}")
        flag, eq, text = token[2:].partition("=")
        if not eq:
            has_value = i + 1 < len(extra) and not extra[i + 1].startswith("--")
            text = extra[i + 1] if has_value else "true"
            i += has_value
        i += 1
        name = flag.replace("-", "_")
        if name not in named:
            known = [n.replace("_", "-") for n in named]
            close = difflib.get_close_matches(flag, known, n=1)
            hint = (f"an option of case {case_name}: " + ", ".join(f"--{k}" for k in known)
                    + (f" (did you mean --{close[0]}?)" if close else "")) if known else (
                f"no option (case {case_name} takes none)")
            raise InputError(f"--{flag}", text, hint)
        options[name] = _option_value(f"--{flag}", text, named.get(name))
        if name == "seed" and not 0 <= options[name] <= MAX_SEED:  # every case's seed, as run.seed
            raise InputError(f"--{flag}", options[name], f"an integer in [0, {MAX_SEED}]")
    return options


def _option_value(key: str, text: str, param):
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        value = text
    default = param.default if param is not None else inspect.Parameter.empty
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if default is not inspect.Parameter.empty and default is not None and type(value) is not type(default):
        raise InputError(key, value, f"a value of type {type(default).__name__} like the default {default!r}")
    return value


def _print_table(rows) -> None:
    def num(x):
        return "-" if x is None else f"{x:.6g}"

    table = [("case", "quantity", "measured", "expected", "tolerance", "unit", "result")]
    for r in rows:
        d = r.as_dict()
        table.append((d["case"], d["quantity"], num(d["measured"]), num(d["expected"]),
                      num(d["tolerance"]), d["unit"], "pass" if d["passed"] else "FAIL"))
    widths = [max(len(str(row[k])) for row in table) for k in range(len(table[0]))]
    for row in table:
        print("  ".join(str(c).ljust(w) for c, w in zip(row, widths)).rstrip())
    passed = sum(r.passed for r in rows)
    print(f"{passed}/{len(rows)} passed")


def _info(args, extra) -> int:
    import platform
    from importlib import metadata

    print(f"{'warpdld':<13}{__version__}")
    print(f"{'python':<13}{platform.python_version()} ({sys.executable})")
    for dist in ("warp-lang", "numpy", "h5py", "trimesh", "usd-core"):
        try:
            version = metadata.version(dist)
        except metadata.PackageNotFoundError:
            version = "not installed"
        print(f"{dist:<13}{version}")
    wp = _init_warp()
    for d in wp.get_devices():
        memory = f", {d.total_memory / 2**30:.1f} GiB" if d.is_cuda else ""
        print(f"{'device':<13}{d.alias}: {d.name}{memory}")
    print(f"{'selected':<13}{resolve_device(args.device)}")
    print(f"{'kernel cache':<13}{wp.config.kernel_cache_dir}")
    return 0


def _export_usd(args, extra) -> int:
    from .io.usd import export_usd
    from .scene import MAX_STEPS

    out = os.path.splitext(args.h5)[0] + ".usda" if args.out is None else args.out
    if not 0 <= args.every <= MAX_STEPS:  # a step number: larger ones overflow the int64 step arrays
        raise InputError("--every", args.every, f"an integer in [0, {MAX_STEPS}]")
    n = export_usd(args.h5, out, what=args.what, every_steps=args.every)
    print(f"wrote {out} ({n} time samples)")
    return 0


def _export_xdmf(args, extra) -> int:
    from .io.xdmf import write_xdmf

    print(f"wrote {write_xdmf(args.h5, args.out)}")
    return 0


def _plot(args, extra) -> int:
    if args.target == "modes":
        if args.sweep_dir is None:
            raise InputError("plot modes", None, "a sweep workspace: warpdld plot modes DIR")
        try:
            from .sweep import plot_modes
        except ImportError:
            raise InputError("plot", "modes", "a warpdld with the sweep module (warpdld.sweep.plot_modes)") from None
        paths = plot_modes(args.sweep_dir, args.out)
    else:
        if args.sweep_dir is not None:
            raise _UsageError(f"warpdld plot: unrecognized arguments: {args.sweep_dir}")
        from .plots import plot_run

        paths = plot_run(args.target, args.out)
    for path in paths:
        print(f"wrote {path}")
    return 0
