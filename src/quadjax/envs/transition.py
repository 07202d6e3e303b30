"""One control step of any task: the action flown (start), reward and truncation (end)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from quadjax.envs.actions import (
    action_size,
    advance,
    command_to_omega,
    inner_loop_action,
    omega_limit,
)
from quadjax.envs.actuators import battery_of, bisect, discharge, open_circuit_voltage
from quadjax.envs.episode import (
    ACTUATOR_KEY,
    SENSORS_KEY,
    SURROUNDINGS_KEY,
    EnvState,
    EpisodeStats,
    action_hover,
    estimate_hover_scale,
    integrate_error,
)
from quadjax.envs.mixer import sanitize_action
from quadjax.envs.sensors import step_sensors
from quadjax.envs.surroundings import step_surroundings, surroundings_forcing
from quadjax.envs.task import HOVER_SUCCESS, StepResult, rmse_skip
from quadjax.envs.task_config import INNER_LOOP_MODES, TaskConfig
from quadjax.sim import step as sim_step

__all__ = ["apply_action", "finish_step", "option_active", "task_step"]


def task_step(task, key, state: EnvState, action, config):
    """One control step of a task: the skeleton every task's ``step`` is.

    The task (a :class:`~quadjax.envs.task.Task`) supplies only what is its own:
    ``errors(state, config) -> (position error vector (3,) m, velocity error m/s)``
    against its reference, ``terminated(err, config)``, ``observation(state, config,
    key)`` and ``success_at_end``; the plant (:func:`apply_action`) and the shared end
    (:func:`finish_step`) are the same for all.
    """
    a, new, finite = apply_action(state, action, config, key)
    err, vel_error = task.errors(new, config)
    new = integrate_error(new, err, config)
    obs = task.observation(new, config, key)
    # Anything non-finite (state, observation, or the plant's estimate, sensors, battery,
    # actuator queue) ends the episode: it never reaches a policy.
    finite = finite & jnp.all(jnp.isfinite(obs)) & _plant_finite(new)
    out = finish_step(new, a, finite, task.terminated(err, config), err, vel_error, obs, config)
    done = out.terminated | out.truncated
    success = done & ~out.terminated & task.success_at_end(out.state.stats, out.state.t, config)
    return out._replace(metrics={**out.metrics, "is_success": success})


def _plant_finite(state: EnvState):
    """Whether every float of the plant's state (sensors, actuator, onboard loops) is finite."""
    leaves = jax.tree_util.tree_leaves((state.sensors, state.actuator, state.controller))
    ok = jnp.array(True)
    for leaf in leaves:
        if jnp.issubdtype(jnp.asarray(leaf).dtype, jnp.floating):
            ok = ok & jnp.all(jnp.isfinite(leaf))
    return ok


def apply_action(state: EnvState, action, config: TaskConfig, key=None):
    """Check and map the action, then fly one control period.

    The episode's wind and push (if any) act over the period; ``key`` then advances them.

    Returns ``(a, new_state, finite)``: the sanitised action, the advanced state (step
    count + 1) and whether the new drone state is finite.
    """
    p = state.params
    n = action_size(config, p.num_rotors)
    if jnp.shape(action) != (n,):
        raise ValueError(f"action: expected shape ({n},), got {jnp.shape(action)}")
    a = sanitize_action(action, state.x.dtype)
    s = state.surroundings
    forcing = surroundings_forcing(s, config.wind, state.t * config.control_dt)
    if _plain(config):
        u = command_to_omega(a, p, config, action_hover(state))
        x = advance(state.x, u, p, config.control_dt, config.substeps, **forcing)
        actuator, controller = state.actuator, state.controller
    else:
        act = config.actuator
        if key is None and act is not None and act.motor_noise[1] > 0:
            raise ValueError("key: a task with motor noise needs the step's key")
        k = None if key is None else jax.random.fold_in(key, ACTUATOR_KEY)
        x, u, actuator, controller = _fly(state, a, config, forcing, k)
    if s is not None:
        if key is None:
            raise ValueError("key: a task with wind or pushes needs the step's key")
        k = jax.random.fold_in(key, SURROUNDINGS_KEY)
        s = step_surroundings(k, s, config, p, state.t + 1)
    new = state._replace(
        x=x,
        last_action=a,
        t=state.t + 1,
        last_omega=u,
        surroundings=s,
        actuator=actuator,
        controller=controller,
    )
    if state.sensors is not None:
        if key is None:
            raise ValueError("key: a task with sensors needs the step's key")
        k = jax.random.fold_in(key, SENSORS_KEY)
        new = new._replace(sensors=step_sensors(k, state.sensors, x, u, p, config))
    if config.hover_estimator_tau > 0:  # the reading after this period, for the next
        new = new._replace(hover_scale=estimate_hover_scale(new, config))
    return a, new, jnp.all(jnp.isfinite(x))


def _loaded_voltage(charge, cmd, p, power, battery, iterations: int = 24):
    """The terminal voltage V with V = terminal(load at rotor speeds min(cmd, cap(V))).

    The terminal voltage falls as the load grows and the load grows with V, so the
    equation has one root in [0, ocv]: bisection.
    """

    def root_above(v):
        u = jnp.minimum(cmd, omega_limit(p, power.thrust_curve, v))
        return discharge(charge, p.k_thrust * u**2, battery, 0.0)[1] > v

    return bisect(root_above, jnp.zeros_like(charge), open_circuit_voltage(charge), iterations)


def _plain(config) -> bool:
    """No latency, noise, powertrain or inner loop: one rotor command held per period."""
    act = config.actuator
    return (
        (act is None or not act.active)
        and config.powertrain is None
        and config.action_mode not in INNER_LOOP_MODES
    )


def _fly(state: EnvState, a, config, forcing, key):
    """One control period with the actuator options: sub-step by sub-step.

    At each physics sub-step: the action in force (after the latency), through the
    onboard loops (CTBR, attitude) to rotor commands, capped by the bus voltage, plus the
    period's motor noise; then the physics, then the battery's discharge.

    Returns ``(x, last rotor command, actuator state, controller state)``.
    """
    p = state.params
    T, S = config.control_dt, config.substeps
    h = T / S
    act, cfg_act = state.actuator, config.actuator
    power = config.powertrain
    battery = battery_of(config)
    queue = latency = None
    if act is not None and act.queue is not None:
        queue = jnp.concatenate([a[None], act.queue[:-1]], axis=0)
        latency = act.latency if cfg_act.latency[1] > 0 else None
    noise = None
    if act is not None and act.noise is not None:
        noise = act.noise * jax.random.normal(key, (p.num_rotors,), a.dtype)
    hover = action_hover(state)

    def in_force(j):
        if latency is None:
            return a
        back = jnp.ceil((latency - j * h) / T - 1e-6).astype(jnp.int32)
        return queue[jnp.clip(back, 0, queue.shape[0] - 1)]

    def body(carry, j):
        x, loop, charge, volts = carry
        aj = in_force(j)
        if config.action_mode in INNER_LOOP_MODES:
            loop, aj = inner_loop_action(loop, aj, x, config, h)
        u = command_to_omega(aj, p, config, hover, volts)
        if battery is not None and not p.motor_dynamics:
            # The bus voltage sags under the load it allows: solve that algebraic loop.
            volts = _loaded_voltage(charge, u, p, power, battery)
        if power is not None:
            u = jnp.minimum(u, omega_limit(p, power.thrust_curve, volts))
        if noise is not None and not p.motor_dynamics:
            u = jnp.maximum(u + noise, 0.0)
        x = sim_step(x, u, p, h, **forcing)
        if battery is not None:
            speeds = x[13:] if p.motor_dynamics else u
            charge, volts = discharge(charge, p.k_thrust * speeds**2, battery, h)
        return (x, loop, charge, volts), u

    charge = None if act is None else act.charge
    volts = None if act is None else act.voltage
    if volts is None and power is not None:
        volts = jnp.asarray(power.voltage, state.x.dtype)
    carry = (state.x, state.controller, charge, volts)
    (x, loop, charge, volts), us = jax.lax.scan(body, carry, jnp.arange(S))
    if noise is not None and p.motor_dynamics:  # RotorPy: noise on the rotor-speed state
        x = x.at[13:].set(jnp.maximum(x[13:] + noise, 0.0))
    if act is not None:
        act = act._replace(queue=queue if queue is not None else act.queue)
        if battery is not None:
            act = act._replace(charge=charge, voltage=volts)
    del volts
    return x, us[-1], act, loop


def option_active(value) -> bool:
    """Whether an optional term is computed: a nonzero number, or an array.

    Traced options (the gymnax adapter passes them) always compute; a 0 weight adds 0.
    """
    return not isinstance(value, int | float) or value != 0


def finish_step(new: EnvState, a, finite, terminated, position_error, vel_error, obs, config):
    """Truncation, reward and NaN-safe outputs shared by the tasks.

    ``finite`` is false where the step produced anything non-finite: the episode then
    terminates, ``metrics["nonfinite"]`` is set, and observation and reward are made
    finite.

    ``position_error`` is the world position error vector (3,), m, ``distance`` its
    norm; ``vel_error`` the speed or velocity error norm, m/s.

    Returns a :class:`~quadjax.envs.task.StepResult` (``final_obs`` is ``obs``); on a
    non-finite state the observation is zeros and the reward ``-crash_penalty``.
    """
    terminated = terminated | ~finite
    truncated = (~terminated) & (new.t >= config.episode_steps)
    distance = jnp.linalg.norm(position_error)
    cost = (
        config.w_pos * distance
        + config.w_vel * vel_error
        + config.w_rate * jnp.linalg.norm(new.x[10:13])
        + config.w_action * jnp.sum(a * a)
    )
    if option_active(config.w_pos_z):
        cost = cost + config.w_pos_z * jnp.abs(position_error[2])
    if option_active(config.w_tilt):  # 1 - R_zz of a unit quaternion (w, x, y, z)
        cost = cost + config.w_tilt * 2.0 * (new.x[4] ** 2 + new.x[5] ** 2)
    bonus = config.alive_bonus
    if option_active(config.w_pos_fine):
        bonus = bonus + config.w_pos_fine * jnp.exp(-distance / config.pos_fine_scale)
    reward = jnp.where(terminated, -config.crash_penalty, bonus - cost)
    reward = jnp.where(jnp.isfinite(reward), reward, -config.crash_penalty)
    obs = jnp.where(finite, obs, 0.0)
    new = new._replace(stats=_update_stats(new, reward, distance, vel_error, finite, config))
    metrics = {
        "pos_error": jnp.where(finite, distance, config.max_pos_error),
        "nonfinite": ~finite,
        "episode_return": new.stats.ret,
        "episode_length": new.t,
    }
    return StepResult(obs, new, reward, terminated, truncated, obs, metrics)


def _update_stats(new: EnvState, reward, distance, vel_error, finite, config) -> EpisodeStats:
    """The running statistics after this step (``vel_error`` is the speed in hold tasks)."""
    st = new.stats
    within = (distance < HOVER_SUCCESS["pos_error_m"]) & (vel_error < HOVER_SUCCESS["speed_m_s"])
    sampled = (new.t > rmse_skip(config)) & finite
    return EpisodeStats(
        ret=st.ret + reward.astype(st.ret.dtype),
        hold=jnp.where(within & finite, st.hold + 1, 0).astype(jnp.int32),
        sq_err=st.sq_err + jnp.where(sampled, distance**2, 0.0).astype(st.sq_err.dtype),
    )
