"""The cell-in-fluid case at a chosen added-friction Courant number and coupling exponent (the scan
behind ``fluid.ADDED_FRICTION_COURANT``, docs/fluid.md "Time step"): one JSON line per checked
quantity, with the dt used.

    python3 tools/scan_added_friction.py --courant 1.8 --exponent 1 --steps 3000 --device cpu
"""
import argparse
import json
import sys


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--courant", type=float, required=True, help="(fluid + coupling friction rate) · dt")
    ap.add_argument("--exponent", type=float, default=1.0, help="k of the coupling weight (1 − r/r_c)^k")
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args(argv)
    if not 0.0 < args.courant < 2.1 or args.exponent < 0.0 or args.steps <= 200:
        print(f"scan_added_friction: --courant {args.courant} (0, 2.1), --exponent {args.exponent} (>= 0), "
              f"--steps {args.steps} (> 200, the warm-up)", file=sys.stderr)
        return 2
    import warp as wp

    wp.config.quiet = True
    import warpdld.cells as cells
    import warpdld.fluid as fluid
    from warpdld.cli import tool_device
    from warpdld.validate.cells import cell_in_fluid

    device = tool_device(args.device, "scan_added_friction")
    # the builder's defaults, replaced for this process only
    coupling = cells.CouplingSettings(exponent=args.exponent)
    cells.add_cells.__kwdefaults__["coupling"] = coupling
    cells.scene_coupling_friction_rate.__defaults__ = (coupling,)
    fluid.SDPDParams.with_added_friction.__defaults__ = (args.courant,)
    for row in cell_in_fluid(device, True, steps=args.steps):
        print(json.dumps({"courant": args.courant, "exponent": args.exponent, "quantity": row.quantity,
                          "measured": row.measured, "passed": row.passed, "dt": row.extra.get("dt"),
                          "standard_error_naive": row.extra.get("standard_error_naive"),
                          "steps": args.steps}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
