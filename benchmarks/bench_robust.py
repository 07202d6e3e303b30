"""Hover success of a robust policy, a nominal policy and the geometric controller, per
condition of the sim-to-real randomisation.

    python benchmarks/bench_robust.py --robust RUN [RUN ...] --nominal RUN [RUN ...]
        [--episodes 1000] [--seed 12345]

Every controller flies the same episodes (same seed) on the robust policy's environment
(``configs/train/hover_robust_brax.yaml``): first the whole randomised distribution it
was trained on, then the nominal loop (no latency, no motor noise, a full battery,
nominal physics), then each randomised quantity held at one end of its range while all
the others stay randomised. The nominal policy was trained with the same observation
(``--set`` overrides that switch the randomisation off, see docs/environments.md) and
so reads the same vector. The geometric controller commands rotor speeds through the
same physics (latency, noise, battery, motor lag). Several runs per kind (seeds) give
one column each; a run folder flies the checkpoint its training chose (``eval.select``,
``RUN/selected.json``) or else its newest, a checkpoint folder flies itself. Prints
the hover success per condition and a Markdown table.
"""

from __future__ import annotations

import argparse
import time

PHYSICS = ("mass", "inertia", "motor_tau")


ACTUATOR = ("plant", "actuator")
BATTERY = ("plant", "powertrain", "battery")


def _with(options: dict, section: tuple[str, ...], key: str, value) -> dict:
    """A copy of ``options`` with ``options[section...][key] = value`` (sections nested)."""
    if not section:
        return {**options, key: value}
    head, rest = section[0], section[1:]
    return {**options, head: _with(options.get(head) or {}, rest, key, value)}


def _get(options: dict, section: tuple[str, ...], key: str):
    for name in section:
        options = options[name]
    return options[key]


def conditions(options: dict, ranges: dict):
    """(label, env options, randomization mapping or None) per condition.

    ``options``: the run's task options in sections (``plant.actuator``,
    ``plant.powertrain.battery``), as a run's resolved config records them.
    """
    nominal = _with(options, ACTUATOR, "latency", [0.0, 0.0])
    nominal = _with(nominal, ACTUATOR, "motor_noise", 0.0)
    nominal = _with(nominal, BATTERY, "charge", [1.0, 1.0])
    out = [("randomised", options, ranges), ("nominal loop", nominal, None)]
    lo, hi = _get(options, ACTUATOR, "latency")
    for v in (lo, hi):
        out.append(
            (f"latency {1000 * v:g} ms", _with(options, ACTUATOR, "latency", [v, v]), ranges)
        )
    lo, hi = _get(options, ACTUATOR, "motor_noise")
    for v in (lo, hi):
        out.append(
            (f"motor noise {v:g} rad/s", _with(options, ACTUATOR, "motor_noise", v), ranges)
        )
    for v in _get(options, BATTERY, "charge"):
        out.append((f"charge {100 * v:g} %", _with(options, BATTERY, "charge", [v, v]), ranges))
    for name in PHYSICS:
        for v in ranges[name]:
            edge = {**ranges, name: [v, v]}
            out.append((f"{name} x{v:g}", options, edge))
    return out


def column_names(kind: str, policies) -> list[str]:
    """``robust s0``, ...; the checkpoint's step joins a name that would repeat."""
    names = [f"{kind} s{p.meta['config']['seed']}" for p in policies]
    return [
        f"{n} {p.step / 1e6:.1f}M" if names.count(n) > 1 else n
        for n, p in zip(names, policies, strict=True)
    ]


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robust", nargs="+", required=True, help="run folders of the robust policy")
    ap.add_argument("--nominal", nargs="*", default=[], help="run folders of the nominal policy")
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=12345)
    args = ap.parse_args()

    from quadjax.plant.randomization import load_randomization
    from quadjax.training import load_policy
    from quadjax.training.evaluation import baseline_action, baseline_env, evaluate

    robust = [load_policy(r) for r in args.robust]
    nominal = [load_policy(r) for r in args.nominal]
    env_cfg = robust[0].meta["config"]["env"]
    options = env_cfg["options"]
    rand = load_randomization(env_cfg["randomization"])
    ranges = {name: [lo, hi] for name, lo, hi in rand.ranges}
    ranges["edge_probability"] = rand.edge_probability
    columns = column_names("robust", robust) + column_names("nominal", nominal) + ["geometric"]
    for name, policy in zip(columns, robust + nominal, strict=False):  # (selected or newest)
        print(f"{name}: {policy.meta['path']} ({policy.step / 1e6:.1f} M steps)")
    rows = []
    t0 = time.perf_counter()
    for label, opts, randomization in conditions(options, ranges):
        env = robust[0].make_env(options=opts, randomization=randomization)
        row = {}
        for name, policy in zip(columns, robust + nominal, strict=False):
            out = evaluate(env, lambda obs, s, p=policy: p(obs), args.episodes, args.seed)
            row[name] = float(out["success"].mean())
        # The geometric controller commands rotor speeds (it cannot drive a CTBR loop):
        # the same physics, latency, noise and battery with per-rotor actions.
        geo_env = baseline_env(env)
        geo = evaluate(geo_env, baseline_action(geo_env), args.episodes, args.seed)
        row["geometric"] = float(geo["success"].mean())
        rows.append((label, row))
        print(f"{label:<22} " + "  ".join(f"{k} {v:.3f}" for k, v in row.items()), flush=True)
    print(f"\n{args.episodes} episodes per cell, {time.perf_counter() - t0:.0f} s")
    print(f"\n| condition | {' | '.join(columns)} |")
    print(f"|---|{'---|' * len(columns)}")
    for label, row in rows:
        print(f"| {label} | " + " | ".join(f"{row[c]:.3f}" for c in columns) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
