"""``make demo``: fly a batch of drones from random initial states back to hover.

A batch of Crazyflies starts scattered (position offsets, tilts up to 60 degrees, random
velocities and body rates); the geometric SE(3) controller brings each one to its hover
point. The whole closed loop (controller + 4 RK4 sub-steps at 500 Hz) runs in one compiled
``lax.scan``, vmapped over drones. Writes a PNG of the trajectories and a JSON summary to a
new run folder and prints where they are.

Usage: ``python -m quadjax.demo [--drones 64] [--seconds 4] [--out runs/demo-...]``
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import quadjax as qj
from quadjax.controllers import geometric_control
from quadjax.rotations import quat_from_axis_angle


def random_states(key, params, n, max_tilt_deg=60.0):
    """Scattered initial states around the origin: offsets, tilts, velocities, rates."""
    max_tilt = np.deg2rad(max_tilt_deg)
    k1, k2, k3, k4, k5 = jax.random.split(key, 5)
    pos = jax.random.uniform(k1, (n, 3), minval=-0.5, maxval=0.5)
    axis = jax.random.normal(k2, (n, 3)) * jnp.array([1.0, 1.0, 0.0]) + jnp.array([0, 0, 1e-6])
    tilt = jax.random.uniform(k3, (n,), maxval=max_tilt)
    quat = quat_from_axis_angle(axis, tilt)
    vel = jax.random.uniform(k4, (n, 3), minval=-1.0, maxval=1.0)
    rate = jax.random.uniform(k5, (n, 3), minval=-1.0, maxval=1.0)
    return jnp.concatenate([pos, quat, vel, rate], axis=-1)


def fly(x0, params, seconds, control_dt=0.01, substeps=4):
    """Closed-loop flight to the origin; returns states at every control step (T, n, 13)."""
    dt = control_dt / substeps

    def policy(x):
        return geometric_control(x, params)

    def physics(x, u):
        for _ in range(substeps):
            x = qj.step(x, u, params, dt)
        return x

    def body(x, _):
        u = jax.vmap(policy)(x)
        x = jax.vmap(physics)(x, u)
        return x, x

    steps = int(round(seconds / control_dt))
    return jax.lax.scan(body, x0, None, length=steps)[1]


def new_run_dir(out: str | None) -> Path:
    """A fresh run folder; an existing one is never overwritten."""
    if out is None:
        out = f"runs/demo-{time.strftime('%Y%m%d-%H%M%S')}"
    path = Path(out)
    if path.exists():
        raise SystemExit(f"error: run folder {path} already exists; pass another --out")
    path.mkdir(parents=True)
    return path


def plot(traj, t, path):
    """Save a 3-D view and position-error-vs-time plot of all trajectories."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(11, 4.5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    for i in range(traj.shape[1]):
        ax.plot(traj[:, i, 0], traj[:, i, 1], traj[:, i, 2], lw=0.8)
    ax.scatter(traj[0, :, 0], traj[0, :, 1], traj[0, :, 2], s=6, c="k", label="start")
    ax.scatter([0], [0], [0], s=60, c="r", marker="*", label="target")
    ax.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]", title="trajectories")
    ax.legend(loc="upper left")
    ax2 = fig.add_subplot(1, 2, 2)
    err = np.linalg.norm(traj[..., 0:3], axis=-1)
    ax2.semilogy(t, err, lw=0.6, alpha=0.7)
    ax2.set(xlabel="time [s]", ylabel="position error [m]", title="distance to target")
    ax2.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    """Command-line entry point of ``python -m quadjax.demo``."""
    ap = argparse.ArgumentParser(description="Fly a batch of drones back to hover.")
    ap.add_argument("--drones", type=int, default=64)
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--preset", default="crazyflie_x")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="run folder (must not exist)")
    args = ap.parse_args(argv)
    if args.drones < 1 or args.seconds <= 0:
        ap.error("--drones must be >= 1 and --seconds > 0")

    params = qj.load_params(args.preset)
    run = new_run_dir(args.out)
    x0 = random_states(jax.random.PRNGKey(args.seed), params, args.drones)
    t0 = time.perf_counter()
    traj = np.asarray(jax.jit(fly, static_argnums=(2,))(x0, params, args.seconds))
    wall = time.perf_counter() - t0
    t = np.arange(1, traj.shape[0] + 1) * 0.01
    final_err = np.linalg.norm(traj[-1, :, 0:3], axis=-1)
    summary = {
        "preset": args.preset,
        "drones": args.drones,
        "seconds": args.seconds,
        "final_position_error_m": {"max": float(final_err.max()), "mean": float(final_err.mean())},
        "all_finite": bool(np.isfinite(traj).all()),
        "wall_clock_s_including_compile": wall,
    }
    plot(traj, t, run / "trajectories.png")
    (run / "summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))
    print(f"plot:    {run / 'trajectories.png'}")
    print(f"summary: {run / 'summary.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
