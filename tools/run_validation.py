"""Run several validation cases in one process and collect their JSON rows in one file.

    python3 tools/run_validation.py --device cuda --out results.jsonl temperature viscosity \
        stream-width:row_shift=2.4 stream-width:row_shift=3.6 [--quick]

Each row gets the keys ``device_name`` (e.g. "NVIDIA H100 80GB HBM3"), ``date``, ``command``,
``case_seconds``, ``warpdld_path`` (the package that ran) and ``commit`` (``$WARPDLD_COMMIT``, else the
checkout's, or None for an installed copy) besides the case's own. The checkout this script sits in comes first on the path,
so its code runs, not an older installed copy. A case that raises is recorded as one failed row with the
error, and the others still run. Exit code: 0 when every row passed, 1 otherwise.
"""
import argparse
import datetime
import json
import os
import subprocess
import sys
import time
import traceback

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if os.path.isfile(os.path.join(_ROOT, "warpdld", "__init__.py")):
    sys.path.insert(0, _ROOT)


def parse_case(spec: str):
    name, _, opts = spec.partition(":")
    options = {}
    for item in filter(None, opts.split(",")):
        k, _, v = item.partition("=")
        try:
            options[k] = float(v) if "." in v else int(v)
        except ValueError:
            options[k] = v
    return name, options


def provenance() -> dict:
    """Which warpdld ran (its folder) and, for a checkout, its commit (git, or a COMMIT file beside it)."""
    import warpdld

    root = os.path.dirname(os.path.dirname(os.path.abspath(warpdld.__file__)))
    commit = None
    if not os.path.isfile(os.path.join(root, "pyproject.toml")):  # an installed copy: no commit to name
        return {"warpdld_path": os.path.dirname(os.path.abspath(warpdld.__file__)), "commit": None}
    commit = os.environ.get("WARPDLD_COMMIT") or None  # a copy whose .git is stale (the GPU machine's) names it
    try:
        commit = commit or subprocess.run(["git", "-C", root, "rev-parse", "--short", "HEAD"], capture_output=True,
                                          text=True, timeout=10).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        pass
    if commit is None and os.path.isfile(os.path.join(root, "COMMIT")):
        with open(os.path.join(root, "COMMIT")) as fh:
            commit = (fh.read().split() or [None])[0]
    return {"warpdld_path": os.path.dirname(os.path.abspath(warpdld.__file__)), "commit": commit}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cases", nargs="+", help="CASE or CASE:key=value,key=value")
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", required=True, help="JSON-lines file to append rows to")
    ap.add_argument("--viscosity-calibration", type=float, default=0.0,
                    help="run with this factor instead of fluid.VISCOSITY_CALIBRATION's (lucy, 9 per h³); "
                         "each row records it (docs/fluid.md, 'Viscosity calibration')")
    args = ap.parse_args(argv)
    if args.viscosity_calibration:
        if not 0.5 <= args.viscosity_calibration <= 3.0:
            print(f"run_validation: --viscosity-calibration: got {args.viscosity_calibration:g}, expected a factor "
                  "in [0.5, 3]", file=sys.stderr)
            return 2
        import warpdld.fluid as fluid

        fluid.VISCOSITY_CALIBRATION[("lucy", 9.0)] = args.viscosity_calibration

    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    wp.init()
    from warpdld.validate import get_case

    device_name = wp.get_device(args.device).name
    command = " ".join(["python3", "tools/run_validation.py", *(argv if argv is not None else sys.argv[1:])])
    where = provenance()
    ok = True
    with open(args.out, "a") as out:
        for spec in args.cases:
            name, options = parse_case(spec)
            t0 = time.perf_counter()
            stamp = {"device_name": device_name, "date": datetime.date.today().isoformat(), "command": command,
                     **where}
            if args.viscosity_calibration:
                stamp["viscosity_calibration"] = args.viscosity_calibration
            try:
                rows = [r.as_dict() for r in get_case(name)(args.device, args.quick, **options)]
            except Exception as e:  # a broken case must not hide the others' results
                rows = [{"case": name, "quantity": "error", "measured": None, "expected": None, "unit": "",
                         "tolerance": None, "passed": False, "error": f"{type(e).__name__}: {e}",
                         "traceback": traceback.format_exc()[-2000:]}]
            seconds = time.perf_counter() - t0
            for r in rows:
                r.update(stamp, case_seconds=round(seconds, 1), options=options)
                out.write(json.dumps(r) + "\n")
                ok &= bool(r["passed"])
            out.flush()
            passed = sum(bool(r["passed"]) for r in rows)
            print(f"{spec}: {passed}/{len(rows)} passed in {seconds:.1f} s", flush=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
