"""Hover under wind and pushes: a calm-air policy, a wind-trained policy, the geometric
controller.

    python benchmarks/bench_wind.py --calm RUN --wind RUN [--episodes 1000]
        [--speeds 0 1 2 3 4] [--turbulence 0.3] [--push 0.3] [--plot docs/img/wind_success.png]

Every controller flies the same episodes (same seed: starts, wind directions, gusts and
turbulence draws) on the Crazyflie with RotorPy's rotor drag (``crazyflie_x_aero``; wind
acts through it): calm air, then each mean wind speed with Dryden turbulence of
``--turbulence`` (sigma_w, m/s), then calm air with pushes of ``--push`` of the weight
(0.1 s each, one per second on average, none after 2.5 s: the hold window at the end
judges the recovery; ``evaluate --push``). Prints hover success and crash rates per
condition and, with ``--plot``, draws success against the wind speed. The calm policy
(``configs/train/hover_brax.yaml``, trained on the drag-free crazyflie_x) flies the
aero vehicle here too.
"""

from __future__ import annotations

import argparse
import time


def conditions(speeds, turbulence, push):
    """(label, speed or None, evaluate options) per condition."""
    from quadjax.training.report import surroundings_options

    out = [("calm", 0.0, {})]
    for v in speeds:
        if v == 0 and not turbulence:
            continue
        out.append((f"{v:g} m/s + turb", v, surroundings_options(v, turbulence)))
    if push:
        out.append((f"push {push:g} mg", None, surroundings_options(push=push)))
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--calm", required=True, help="run folder of a calm-air hover policy")
    ap.add_argument("--wind", required=True, help="run folder of the wind-trained policy")
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=12345)
    ap.add_argument("--speeds", type=float, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--turbulence", type=float, default=0.3, help="Dryden sigma_w, m/s")
    ap.add_argument("--push", type=float, default=0.3, help="push force / weight")
    ap.add_argument("--plot", help="PNG of success against wind speed")
    args = ap.parse_args()

    from quadjax.training import load_policy
    from quadjax.training.evaluation import baseline_action, evaluate
    from quadjax.training.report import with_surroundings

    policies = {"calm-air policy": load_policy(args.calm), "wind policy": load_policy(args.wind)}
    rows = []
    t0 = time.perf_counter()
    for label, speed, options in conditions(args.speeds, args.turbulence, args.push):
        row = {"condition": label, "speed": speed}
        for name, policy in policies.items():
            # the condition's wind and pushes instead of the run's own (none: calm air)
            here = {"wind": None, "disturbance": None, **options}
            opts = with_surroundings(policy.meta["config"]["env"].get("options", {}), here)
            env = policy.make_env(params="crazyflie_x_aero", options=opts)
            out = evaluate(env, lambda obs, s, p=policy: p(obs), args.episodes, args.seed)
            row[name] = (float(out["success"].mean()), float(out["crashed"].mean()))
            if name == "wind policy":  # the geometric controller on the same episodes
                geo = evaluate(env, baseline_action(env), args.episodes, args.seed)
                row["geometric"] = (float(geo["success"].mean()), float(geo["crashed"].mean()))
        rows.append(row)
        cells = "  ".join(
            f"{k} {v[0]:.3f} (crash {v[1]:.3f})" for k, v in row.items() if isinstance(v, tuple)
        )
        print(f"{label:<18} {cells}", flush=True)
    print(f"\n{args.episodes} episodes per cell, {time.perf_counter() - t0:.0f} s")

    names = [*policies, "geometric"]
    print(f"\n| condition | {' | '.join(names)} |")
    print(f"|---|{'---|' * len(names)}")
    for row in rows:
        print(f"| {row['condition']} | " + " | ".join(f"{row[n][0]:.3f}" for n in names) + " |")

    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 3.6))
        wind_rows = [r for r in rows if r["speed"] is not None and r["condition"] != "calm"]
        for n, marker in zip(names, "osd", strict=True):
            ax.plot(
                [r["speed"] for r in wind_rows],
                [r[n][0] for r in wind_rows],
                marker=marker,
                label=n,
            )
            calm = rows[0][n][0]
            ax.scatter([0], [calm], marker=marker, facecolors="none", edgecolors="k")
        ax.axhline(0.9, color="grey", lw=0.8, ls="--")
        ax.set_xlabel(
            f"mean wind speed, m/s (with Dryden turbulence sigma_w {args.turbulence} m/s)"
        )
        ax.set_ylabel("hover success")
        ax.set_ylim(0, 1.02)
        ax.set_title("Crazyflie with rotor drag; open markers: calm air")
        ax.legend(loc="lower left")
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        print(f"wrote {args.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
