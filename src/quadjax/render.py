"""3-D drawings of drones and references with matplotlib, and GIF animations of rollouts.

matplotlib and Pillow are imported lazily; nothing here is needed by the simulator.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from quadjax.optional import require
from quadjax.params import QuadParams

__all__ = ["render_frame", "save_gif"]


def _arms(x, params: QuadParams):
    """World positions of the rotor hubs (n, 3) of one drone state."""
    from quadjax.rotations import quat_to_rotmat

    ang = np.asarray(params.rotor_angles, dtype=np.float64).reshape(-1)
    d = float(np.asarray(params.arm_length).reshape(-1)[0])
    body = np.stack([d * np.cos(ang), d * np.sin(ang), np.zeros_like(ang)], axis=-1)
    R = np.asarray(quat_to_rotmat(np.asarray(x[3:7], dtype=np.float32)))
    return x[0:3] + body @ R.T


def _first(params: QuadParams) -> QuadParams:
    import jax

    if not params.batch_shape:
        return params
    return jax.tree_util.tree_map(
        lambda a: a.reshape((-1,) + a.shape[len(params.batch_shape) :])[0], params
    )


def _draw(ax, xs, params, ref, trails=None, scale=None):
    p = _first(params)
    xs = np.asarray(xs, dtype=np.float64)
    span = scale or max(1.0, float(np.abs(xs[:, 0:3]).max()) + 0.3)
    ax.cla()
    if ref is not None and len(ref):
        ref = np.asarray(ref)
        style = "r*" if len(ref) == 1 else "r--"
        ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], style, lw=1.0, ms=10, label="reference")
    if trails is not None:
        for k in range(trails.shape[1]):
            ax.plot(trails[:, k, 0], trails[:, k, 1], trails[:, k, 2], lw=0.6, alpha=0.6)
    arm_scale = max(1.0, 0.06 * span / float(np.asarray(p.arm_length)))
    for x in xs:
        hubs = _arms(x, p)
        c = x[0:3]
        hubs = c + (hubs - c) * arm_scale
        for h in hubs:
            ax.plot([c[0], h[0]], [c[1], h[1]], [c[2], h[2]], "k-", lw=1.5)
        ax.scatter(hubs[:, 0], hubs[:, 1], hubs[:, 2], s=12, c="tab:blue")
    ax.set_xlim(-span, span)
    ax.set_ylim(-span, span)
    ax.set_zlim(-span, span)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")


def render_frame(xs, params: QuadParams, ref=None, size=(480, 480)) -> np.ndarray:
    """RGB image (H, W, 3) uint8 of drones ``xs`` (N, 13+) and reference points (M, 3)."""
    require("matplotlib", "rendering")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(size[0] / 100, size[1] / 100), dpi=100)
    ax = fig.add_subplot(projection="3d")
    _draw(ax, np.atleast_2d(xs), params, ref)
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return img


def save_gif(
    traj,
    params: QuadParams,
    path: str | os.PathLike,
    ref=None,
    dt: float = 0.01,
    fps: int = 20,
    max_drones: int = 16,
) -> Path:
    """Animate a rollout ``traj`` (T, N, 13+) (or (T, 13+)) as a GIF at ``path``.

    Frames are subsampled to ``fps``; the file is written under a temporary name and
    renamed, so an interrupted run leaves no half-written GIF.
    """
    require("matplotlib", "rendering")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    require("PIL", "rendering")
    from PIL import Image

    traj = np.asarray(traj, dtype=np.float64)
    if traj.ndim == 2:
        traj = traj[:, None]
    if traj.ndim != 3 or traj.shape[-1] < 13:
        raise ValueError(f"traj: expected shape (T, N, 13+), got {traj.shape}")
    traj = traj[:, :max_drones]
    stride = max(1, int(round(1.0 / (fps * dt))))
    span = max(1.0, float(np.abs(traj[..., 0:3]).max()) + 0.3)
    fig = plt.figure(figsize=(4.8, 4.8), dpi=80)
    ax = fig.add_subplot(projection="3d")
    frames = []
    for t in range(0, traj.shape[0], stride):
        _draw(ax, traj[t], params, ref, trails=traj[: t + 1], scale=span)
        ax.set_title(f"t = {t * dt:.2f} s")
        fig.canvas.draw()
        frames.append(Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()))
    plt.close(fig)
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    frames[0].save(
        tmp, format="GIF", save_all=True, append_images=frames[1:], duration=1000 // fps, loop=0
    )
    os.replace(tmp, path)
    return path
