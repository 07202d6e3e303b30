"""Cost of the sim-to-real options: env-steps per second with each one on, next to off.

Hover task, Brax env, a jitted ``lax.scan`` over ``jax.vmap(env.step)`` with random
actions (``bench_envs.brax_rate``), the option-free env measured in the same run as the
baseline. Latency 0-30 ms, action history 4, motor noise 20 rad/s, the battery, the
``pwm``, ``ctbr`` and ``attitude`` action modes (the last two at 5 sub-steps: the
firmware's 500 Hz loop), and all of them at once.

Usage: ``python benchmarks/bench_actuators.py [--envs 1024] [--steps 100]``
"""

from __future__ import annotations

import argparse

from bench_envs import brax_rate

from quadjax.envs.brax_env import QuadjaxBraxEnv

OPTIONS = {
    "off (baseline)": {},
    "latency 0-30 ms": {"actuator": {"latency": [0.0, 0.03]}},
    "action history 4": {"actuator": {"action_history": 4}},
    "motor noise 20 rad/s": {"actuator": {"motor_noise": 20.0}},
    "battery": {"powertrain": {"battery": {}}},
    "pwm + battery": {"action_mode": "pwm", "powertrain": {"battery": {}}},
    "sensors: IMU + mocap + estimator": {"sensors": {}},
    "sensors, mocap latency 20 ms + dropouts": {
        "sensors": {"mocap": {"latency": [0.0, 0.02], "dropout": 0.1}}
    },
    "off, 5 sub-steps": {"substeps": 5},
    "ctbr (5 sub-steps)": {"action_mode": "ctbr", "substeps": 5},
    "attitude (5 sub-steps)": {"action_mode": "attitude", "substeps": 5},
    "all: ctbr + latency + noise + battery": {
        "action_mode": "ctbr",
        "substeps": 5,
        "actuator": {"latency": [0.0, 0.03], "action_history": 4, "motor_noise": 20.0},
        "powertrain": {"battery": {}},
    },
}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=1024)
    ap.add_argument("--steps", type=int, default=100)
    args = ap.parse_args()
    print(f"hover, {args.envs} envs x {args.steps} steps (million env-steps/s)")
    base = None
    for name, opts in OPTIONS.items():
        rate = brax_rate(QuadjaxBraxEnv("hover", **opts), args.envs, args.steps) / 1e6
        base = rate if base is None else base
        print(f"{name:>40} | {rate:6.2f} | {rate / base:5.2f}x")


if __name__ == "__main__":
    main()
