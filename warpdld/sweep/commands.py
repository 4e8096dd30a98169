"""The ``warpdld sweep`` and ``warpdld design`` subcommands (parsers and handlers; ``warpdld.cli`` adds
them and maps errors to exit codes)."""
from __future__ import annotations

import json
import os

#: ``warpdld sweep ACTION``; ``warpdld sweep SWEEP.toml`` means ``warpdld sweep run SWEEP.toml``.
ACTIONS = ("run", "status", "collect", "plot")


def add_parsers(sub, device) -> None:
    """Add ``sweep`` (with its actions) and ``design`` to the subparsers ``sub``; ``device`` is the
    parent parser with ``--device``."""
    s = sub.add_parser("sweep", help="run a grid of scenes (the mode diagram) and read its results",
                       description="Run a sweep (`warpdld sweep SWEEP.toml` = `warpdld sweep run SWEEP.toml`), "
                       "or show, collect or plot its results. File format and executors: docs/sweep.md.")
    actions = s.add_subparsers(dest="sweep_action", required=True, metavar="ACTION")
    r = actions.add_parser("run", parents=[device], help="run every point that is not done; resume interrupted ones",
                           description="Expand SWEEP.toml to its grid and run every point that is not done "
                           "(interrupted points resume from their checkpoint, failed ones are skipped unless "
                           "--retry-failed). Exit 0 when all points are done, 4 when some failed.")
    r.add_argument("sweep", metavar="SWEEP.toml")
    r.add_argument("--workspace", metavar="DIR", help="sweep directory (default: sweeps/<sweep name>); "
                   "rerunning into it skips finished points")
    r.add_argument("--executor", choices=("local", "dask"), default="local",
                   help="local: worker threads, one point process per device slot; dask: a Dask cluster")
    r.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler address (with --executor dask), "
                   "e.g. tcp://host:8786")
    r.add_argument("--workers", metavar="N", type=int, help="local CPU runs: points at once (default: one per core)")
    r.add_argument("--workers-per-gpu", metavar="K", type=int, default=1,
                   help="local GPU runs: points at once per GPU (default 1)")
    r.add_argument("--batch", metavar="R", type=int, default=1,
                   help="up to R points per process as batched replicas of one simulation (points that differ "
                        "only in Ca, row shift, seed and, with the matched cytosol mass, C; default 1: a process per point)")
    r.add_argument("--retry-failed", action="store_true", help="run failed points again")
    for name, text in (("status", "print one line per point: state, step, rows, I_d, mode, wall time"),
                       ("collect", "write the sweep's CSV (Ca, Δλ, C, seed, I_d, mode, u_RBC/U_ave, ...)"),
                       ("plot", "draw the mode diagram (Fig. 2) and the u_RBC/U_ave map (Fig. 3)")):
        a = actions.add_parser(name, help=text, description=text[0].upper() + text[1:] + ".")
        a.add_argument("dir", metavar="DIR", help="sweep workspace")
        if name != "status":
            a.add_argument("--out", metavar="FILE" if name == "collect" else "DIR",
                           help="default: DIR/sweep.csv" if name == "collect" else "default: DIR")

    d = sub.add_parser("design", help="row shifts that separate two cells, from a collected sweep",
                       description="From a collected sweep (DIR/sweep.csv), the row-shift range in which one "
                       "cell is displaced (DP) and the other zig-zags (ZZ) at the sweep's flow rate, with the "
                       "grid's uncertainty: Δλ_c(Ca) is bracketed per grid Ca and interpolated in log Ca.")
    d.add_argument("dir", metavar="DIR", help="sweep workspace, or a CSV of `warpdld sweep collect`")
    g = d.add_mutually_exclusive_group(required=True)
    g.add_argument("--ca", metavar=("A", "B"), nargs=2, type=float, help="capillary numbers of the two cells")
    g.add_argument("--shear-modulus", metavar=("MU_A", "MU_B"), nargs=2, type=float,
                   help="membrane shear moduli of the two cells [µN/m] (Ca from the sweep's shear rate)")
    d.add_argument("--viscosity-ratio", metavar="C", type=float, help="which C of the sweep (needed when it has several)")
    d.add_argument("--json", action="store_true", help="print the answer as one JSON object")


def with_default_action(argv: list[str]) -> list[str]:
    """``sweep SWEEP.toml ...`` → ``sweep run SWEEP.toml ...``."""
    if len(argv) > 1 and argv[0] == "sweep" and argv[1] not in ACTIONS + ("-h", "--help"):
        return [argv[0], "run", *argv[1:]]
    return argv


def sweep_command(args, extra) -> int:
    from ..io.paths import check_output_path
    from . import collect, load_sweep, plot_modes, run_sweep, status_table

    if args.sweep_action == "run":
        sweep = load_sweep(args.sweep)
        workspace = os.path.join("sweeps", sweep.name) if args.workspace is None else args.workspace
        return run_sweep(sweep, workspace, executor=args.executor, device=args.device, workers=args.workers,
                         workers_per_gpu=args.workers_per_gpu, scheduler=args.scheduler,
                         retry_failed=args.retry_failed, batch=args.batch,
                         echo=lambda line: print(line, flush=True))
    if args.sweep_action == "status":
        print(status_table(args.dir))
    elif args.sweep_action == "collect":
        if args.out is not None:  # before collect writes its temporary file beside it
            check_output_path("--out", args.out)
        print(f"wrote {collect(args.dir, args.out)}")
    else:
        for path in plot_modes(args.dir, args.out):
            print(f"wrote {path}")
    return 0


def design_command(args, extra) -> int:
    from ..design import design_query, format_answer
    from .results import sweep_rows

    answer = design_query(sweep_rows(args.dir), ca=args.ca, shear_moduli_uN_m=args.shear_modulus,
                          contrast=args.viscosity_ratio, source=args.dir)
    # allow_nan=False: a non-finite number would print as Infinity or NaN, which is not JSON
    print(json.dumps(answer, indent=1, allow_nan=False) if args.json else format_answer(answer))
    return 0
