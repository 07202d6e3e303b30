"""Evaluate a policy and the classical baseline on the same episodes.

``evaluate(env, act, episodes, seed)`` flies ``episodes`` full episodes (no auto-reset)
in one jitted, vmapped ``lax.scan`` and returns per-episode metrics; :func:`summarize`
turns them into the report's numbers. The baseline is the geometric SE(3) controller
(:func:`quadjax.controllers.geometric_control`) on the NOMINAL vehicle, driving the env
through the same action interface as the policy, so both face the same limits.

Definitions (all over the episode's own time, metrics stop at a termination):

- crash: the episode terminated (position error limit or non-finite state).
- success: the task's own criterion (:attr:`~quadjax.tasks.task.Task.success`). Hover
  and reach: no crash, and over the last 1 s position error < 0.05 m and speed
  < 0.1 m/s at every control step. Tracking: no crash and tracking RMSE <
  ``TRACK_SUCCESS_RMSE_M``.
- ``final_pos_error_m`` (hold tasks): mean over non-crashed episodes of the final position
  error; ``final_pos_error_median_m`` its median: a success rate alone can hide a policy
  that settles 4.8 cm off inside the 5 cm criterion.
- ``within_1cm_rate`` / ``within_2cm_rate`` (hold tasks): fraction of all episodes that did
  not crash and stayed within 1 cm / 2 cm of the target over the whole last second.
- ``rmse_m``: mean over non-crashed episodes of the episode's position RMSE after the
  first second (the initial transient from the random start is excluded).
- ``control_effort``: mean squared action (per rotor, in action units [-1, 1]) over the
  steps flown.
"""

from __future__ import annotations

import copy
import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from quadjax.dynamics import QUAT, VEL
from quadjax.schema import Count, check
from quadjax.tasks.task import HOVER_SUCCESS, TRACK_SUCCESS_RMSE_M, hold_window, rmse_skip

__all__ = [
    "HOVER_SUCCESS",
    "TRACK_SUCCESS_RMSE_M",
    "baseline_action",
    "baseline_env",
    "check_episodes",
    "evaluate",
    "evaluate_weights",
    "evaluate_numpy",
    "summarize",
]


def baseline_env(env):
    """The env the geometric baseline flies beside a policy trained on ``env``.

    ``env`` itself, except in the "ctbr" and "attitude" action modes: the baseline
    commands rotor speeds and cannot drive an onboard loop, so it flies a copy with
    per-rotor actions (same physics, latency, noise, battery, sensors and episodes).
    """
    from quadjax.plant.config import INNER_LOOP_MODES

    if env.config.plant.action_mode not in INNER_LOOP_MODES:
        return env
    out = copy.copy(env)
    out.config = env.config.replace(action_mode="rotors")
    return out


def baseline_action(env, knows_physics: bool = False):
    """The classical controller as ``act(obs, state) -> action`` for ``env``.

    Args:
        env: the environment.
        knows_physics: give the controller each episode's TRUE parameters instead of the
            nominal vehicle's: an oracle, to judge how hard an off-nominal vehicle is.
    """
    from quadjax.controllers import geometric_control
    from quadjax.plant.actions import omega_to_command
    from quadjax.plant.sensors import observed_state
    from quadjax.plant.state import action_hover

    nominal = env.params
    cfg = env.config

    def act(obs, state):
        # Aim at the reference of the step the action will be applied over.
        pos_r, vel_r, acc_r = env.reference(state, state.t + 1)
        model = state.params if knows_physics else nominal
        # what a policy sees: the estimate when the task has sensors
        x = observed_state(state.plant, state.x, cfg.plant)
        w = geometric_control(x, model, pos_r, vel_r, acc_r)
        return omega_to_command(w, nominal, cfg.plant, action_hover(state.plant))

    return act


def _episode_keys(key):
    """(reset key, rollout key) of one evaluation episode."""
    return jax.random.split(key)


def evaluation_starts(env, episodes: int, seed: int):
    """The episode states at step 0 that ``evaluate(env, ..., episodes, seed)`` flies.

    A batched :class:`~quadjax.envs.EnvState` (leading axis ``episodes``): initial drone
    states, physics and references, for flying another controller (e.g. MPC) from the
    very same starts.
    """
    keys = jax.random.split(jax.random.PRNGKey(seed), episodes)
    return jax.vmap(lambda k: env.reset(_episode_keys(k)[0])[1])(keys)


def evaluate(env, act, episodes: int, seed: int, keep: int = 0) -> dict[str, Any]:
    """Fly ``episodes`` episodes of ``env`` with ``act(obs, state) -> action``.

    Args:
        env: a :class:`~quadjax.envs.QuadEnv`.
        act: the controller; a trained :class:`~quadjax.training.Policy` ``p`` is
            ``lambda obs, state: p(obs)``.
        episodes: number of episodes; the same ``seed`` gives the same initial states
            and physics, so two controllers can be compared on identical episodes.
        keep: also return the state trajectories of the first ``keep`` episodes.

    Returns:
        per-episode NumPy arrays: ``crashed``, ``success``, ``final_pos_error``,
        ``hold_error`` (the largest position error over the last second), ``rmse``,
        ``control_effort``, ``steps``; with ``keep``, ``traj`` (keep, T+1, 13+)
        and ``ref_pos`` (keep, T+1, 3).
    """
    check_episodes(episodes)
    run = _runner(env, lambda weights, obs, state: act(obs, state), keep)
    return _fly(run, None, episodes, seed, keep)


def evaluate_weights(env, apply, weights: list, episodes: int, seed: int) -> list[dict]:
    """:func:`evaluate` for several weights of one network, compiled once.

    ``apply(weights, obs) -> action`` (:attr:`~quadjax.training.Policy.apply`); the
    weights are an argument of the compiled evaluation, not constants in it, so every
    set after the first reuses its program. Returns one result per set, each equal to
    :func:`evaluate` of that policy on the same episodes.
    """
    check_episodes(episodes)
    run = _runner(env, lambda w, obs, state: apply(w, obs), 0)
    return [_fly(run, w, episodes, seed, 0) for w in weights]


def _runner(env, act, keep: int):
    """The compiled evaluation of one chunk: ``run(weights, keys)``."""

    @jax.jit
    def run(weights, keys):
        one = functools.partial(_episode, env, functools.partial(act, weights))
        out, traj, ref = jax.vmap(one)(keys)
        return out, traj[:keep], ref[:keep]

    return run


def _fly(run, weights, episodes: int, seed: int, keep: int) -> dict[str, Any]:
    """Every episode, in fixed-size chunks (the last one padded): bounded memory."""
    keys = jax.random.split(jax.random.PRNGKey(seed), episodes)
    chunk = min(episodes, CHUNK_EPISODES)
    parts = []
    for start in range(0, episodes, chunk):
        k = keys[start : start + chunk]
        if k.shape[0] < chunk:
            k = jnp.concatenate([k, jnp.broadcast_to(k[-1:], (chunk - k.shape[0],) + k.shape[1:])])
        parts.append(jax.device_get(run(weights, k)))
    out = {name: np.concatenate([p[0][name] for p in parts])[:episodes] for name in parts[0][0]}
    result = {k: np.asarray(v) for k, v in out.items()}
    if keep:
        result["traj"] = np.asarray(parts[0][1])
        result["ref_pos"] = np.asarray(parts[0][2])
    return result


def _episode(env, act, key):
    """One evaluation episode: ``(summary, trajectory (T+1, nx), reference (T+1, 3))``."""
    T = env.episode_steps
    k_reset, k_run = _episode_keys(key)
    obs, s = env.reset(k_reset)

    def body(carry, k):
        obs, s, alive = carry
        a = act(obs, s)
        out = env.step(k, s, a)
        s2 = out.state
        flew = alive
        alive = alive & ~out.terminated
        speed = jnp.linalg.norm(s2.x[VEL])
        effort = jnp.mean(jnp.clip(a, -1.0, 1.0) ** 2)
        rec = (out.metrics["pos_error"], speed, effort, flew, s2.x, env.reference(s2, s2.t)[0])
        return (out.obs, s2, alive), rec

    keys = jax.random.split(k_run, T)
    (_, _, alive), (err, speed, effort, flew, xs, refs) = jax.lax.scan(
        body, (obs, s, jnp.array(True)), keys
    )
    summary = _summary(env, alive, err, speed, effort, flew)
    traj = jnp.concatenate([s.x[None], xs])
    ref_pos = jnp.concatenate([env.reference(s, 0)[0][None], refs])
    return summary, traj, ref_pos


def evaluate_numpy(env, policy, episodes: int, seed: int) -> dict[str, Any]:
    """:func:`evaluate` for a policy that is not JAX: NumPy or torch, on the host.

    ``policy(obs)`` takes a NumPy array (episodes, obs) and returns actions (episodes, n)
    as anything ``np.asarray`` takes (a NumPy array, a CPU torch tensor, a list). The
    episodes, their starts and physics, the success rule and the returned arrays are
    :func:`evaluate`'s with the same ``seed``, so the report (:func:`summarize`) compares
    with a JAX policy's. The env steps are one compiled call per step for all episodes.
    """
    check_episodes(episodes)
    T = env.episode_steps
    keys = jax.random.split(jax.random.PRNGKey(seed), episodes)
    k_reset, k_run = (jnp.stack(k) for k in zip(*[_episode_keys(k) for k in keys], strict=True))
    obs, s = jax.jit(jax.vmap(env.reset))(k_reset)
    step_keys = jax.vmap(lambda k: jax.random.split(k, T))(k_run)

    @jax.jit
    def step(keys_t, s, a, alive):
        out = jax.vmap(env.step)(keys_t, s, a)
        speed = jnp.linalg.norm(out.state.x[:, VEL], axis=-1)
        effort = jnp.mean(jnp.clip(a, -1.0, 1.0) ** 2, axis=-1)
        return out.obs, out.state, alive & ~out.terminated, out.metrics["pos_error"], speed, effort

    alive = jnp.ones(episodes, bool)
    errs, speeds, efforts, flown = [], [], [], []
    for t in range(T):
        a = np.asarray(policy(np.asarray(obs)), dtype=np.float32)
        if a.shape != (episodes, env.action_size):
            raise ValueError(
                f"policy: expected actions of shape {(episodes, env.action_size)}, got {a.shape}"
            )
        flown.append(np.asarray(alive))
        obs, s, alive, err, speed, effort = step(step_keys[:, t], s, jnp.asarray(a), alive)
        errs.append(np.asarray(err))
        speeds.append(np.asarray(speed))
        efforts.append(np.asarray(effort))
    records = (np.stack(r, 1) for r in (errs, speeds, efforts, flown))
    summary = jax.vmap(functools.partial(_summary, env))(alive, *records)
    return {k: np.asarray(v) for k, v in jax.device_get(summary).items()}


def _summary(env, alive, err, speed, effort, flew) -> dict[str, Any]:
    """One episode's figures from its per-step records and whether it survived.

    The records are position error, speed, effort and whether the drone still flew.
    """
    rmse = jnp.sqrt(jnp.mean(err[rmse_skip(env.config) :] ** 2))
    n_flown = jnp.sum(flew)
    return {
        "crashed": ~alive,
        "success": env.task.success(alive, err, speed, rmse, env.config),
        "final_pos_error": err[-1],
        "hold_error": jnp.max(err[-hold_window(env.config) :]),
        "rmse": rmse,
        "control_effort": jnp.sum(effort * flew) / jnp.maximum(n_flown, 1),
        "steps": n_flown,
    }


PRECISION_CM = (1, 2)
"""Radii (cm) of the report's ``within_<r>cm_rate``: held that close over the last second."""
CHUNK_EPISODES = 2048
"""Episodes flown per compiled call of :func:`evaluate`."""
MAX_EPISODES = 1_000_000
"""Largest evaluation: its keys and per-episode results take about 40 MB."""


def check_episodes(episodes) -> int:
    """Validate an episode count before any work starts.

    Raises:
        ValueError: not an integer in [1, :data:`MAX_EPISODES`] (the message says why).
    """
    episodes = check("episodes", episodes, Count)
    if episodes > MAX_EPISODES:
        raise ValueError(
            f"episodes: at most {MAX_EPISODES:,} (evaluation results are kept per episode; "
            f"{episodes:,} would need about {episodes * 40 / 1e6:,.0f} MB and the time of "
            f"{episodes // CHUNK_EPISODES + 1:,} compiled calls), got {episodes:,}"
        )
    return int(episodes)


def _mean_or_none(values, mask):
    return float(np.mean(values[mask])) if np.any(mask) else None


def summarize(result: dict[str, Any], task: str) -> dict[str, Any]:
    """Report numbers from :func:`evaluate`'s per-episode arrays (``task``: its name)."""
    from quadjax.registry import get_task

    ok = ~result["crashed"]
    out = {
        "episodes": int(result["crashed"].size),
        "success_rate": float(np.mean(result["success"])),
        "crash_rate": float(np.mean(result["crashed"])),
        "control_effort": float(np.mean(result["control_effort"])),
    }
    if get_task(task).error_metric == "final_pos_error_m":
        out["final_pos_error_m"] = _mean_or_none(result["final_pos_error"], ok)
        out["final_pos_error_median_m"] = (
            float(np.median(result["final_pos_error"][ok])) if np.any(ok) else None
        )
        for cm in PRECISION_CM:
            held = ok & (result["hold_error"] < cm / 100)
            out[f"within_{cm}cm_rate"] = float(np.mean(held))
    out["rmse_m"] = _mean_or_none(result["rmse"], ok)
    return out


def attitude_deg(traj) -> np.ndarray:
    """Roll, pitch, yaw (degrees) along state trajectories (..., 13+)."""
    from quadjax.rotations import euler_from_quat

    return np.degrees(np.asarray(euler_from_quat(jnp.asarray(traj[..., QUAT]))))
