"""Command line: ``python -m quadjax.sysid fit DATA --params PRESET --out fitted.yaml``.

Subcommands:
- ``fit DATA --params P --out OUT.yaml [--fit k_thrust k_drag inertia] [--report R.json]``:
  fit parameters to a flight log (``.npz`` or ``.csv``, see ``quadjax.sysid.data``),
  starting from preset or YAML ``P`` (its other parameters are taken as known), and
  write a preset that ``quadjax.load_params`` reads back. Existing outputs are never
  overwritten unless ``--force``.
- ``simulate OUT --params P [--duration 10] [--rate 200] [--noise] [--seed 0]``: fly an
  exciting flight in quadjax and log it (to plan experiments or test the pipeline).
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

from quadjax.params import load_params, save_params
from quadjax.sysid.data import load_flight, save_flight
from quadjax.sysid.excitation import add_measurement_noise, simulate_excited_flight
from quadjax.sysid.fit import FITTABLE, IdentifiabilityWarning, fit


def _refuse_overwrite(path: Path, force: bool) -> None:
    if path.exists() and not force:
        raise SystemExit(f"error: {path} exists; pass --force to replace it")


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m quadjax.sysid", description=__doc__.split("\n")[0]
    )
    sub = ap.add_subparsers(dest="command", required=True)
    f = sub.add_parser("fit", help="fit parameters to a flight log")
    f.add_argument("data", type=Path)
    f.add_argument("--params", required=True, help="initial guess: preset name or YAML path")
    f.add_argument("--out", required=True, type=Path, help="fitted parameters (YAML)")
    f.add_argument("--fit", nargs="+", default=["k_thrust", "k_drag", "inertia"], choices=FITTABLE)
    f.add_argument("--report", type=Path, help="also write the fit report as JSON")
    f.add_argument("--max-iter", type=int, default=200)
    f.add_argument("--force", action="store_true", help="replace existing output files")
    s = sub.add_parser("simulate", help="log a simulated exciting flight")
    s.add_argument("out", type=Path)
    s.add_argument("--params", required=True)
    s.add_argument("--duration", type=float, default=10.0)
    s.add_argument("--rate", type=float, default=200.0)
    s.add_argument("--amplitude", type=float, default=0.3)
    s.add_argument("--noise", action="store_true", help="add the default measurement noise")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--force", action="store_true")
    return ap


def _simulate(args) -> int:
    _refuse_overwrite(args.out, args.force)
    params = load_params(args.params)
    t, xs, us = simulate_excited_flight(
        params, args.duration, args.rate, args.amplitude, seed=args.seed
    )
    if args.noise:
        xs = add_measurement_noise(xs, seed=args.seed)
    save_flight(t, xs, us, args.out)
    print(f"wrote {len(t)} samples to {args.out}")
    return 0


def _run_fit(args):
    """Check the outputs can be written (before the fit, not after it), then fit."""
    from quadjax.files import writable_folder

    for path in (args.out, args.report):
        if path is not None:
            _refuse_overwrite(path, args.force)
            writable_folder(Path(path).parent)
    flight = load_flight(args.data)
    params0 = load_params(args.params)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IdentifiabilityWarning)  # printed below instead
        return fit(flight, None, None, params0, fit=tuple(args.fit), max_iter=args.max_iter)


_SUMMARY = (
    "fitted", "identifiable", "relative_std", "converged", "message", "iterations",
    "final_loss", "samples_used", "samples_dropped", "warnings",
)  # fmt: skip
"""The report entries printed after a fit."""


def _write_fit(args, params, report) -> int:
    """Print the summary; write the preset (and report) if the fit is usable."""
    from quadjax.files import write_json

    print(json.dumps({k: getattr(report, k) for k in _SUMMARY}, indent=2))
    if not report.usable:
        print(f"error: nothing written: {report.message}", file=sys.stderr)
        return 2
    if report.samples_dropped:
        print(f"note: {report.samples_dropped} non-finite rows were left out of the fit")
    source = (
        f"fitted by quadjax.sysid from {args.data} (initial guess {args.params};"
        f" fitted {', '.join(args.fit)}; final loss {report.final_loss:.3g})"
    )
    if args.report is not None:
        write_json(args.report, report.to_dict())
    save_params(params, args.out, source=source)
    print(f"wrote {args.out}")
    kept = [
        k for k, v in report.identifiable.items() if "no" in (v if isinstance(v, list) else [v])
    ]
    if kept:
        print(f"note: not identifiable from this data, kept at the initial guess: {kept}")
    return 0 if report.converged and not kept else 1


def main(argv=None) -> int:
    """Entry point of ``python -m quadjax.sysid``."""
    args = _parser().parse_args(argv)
    from quadjax.errors import USER_ERRORS, fail

    try:
        if args.command == "simulate":
            return _simulate(args)
        params, report = _run_fit(args)
    except USER_ERRORS as err:
        return fail(err)
    return _write_fit(args, params, report)


if __name__ == "__main__":
    sys.exit(main())
