"""Property-based fuzzing of the public entry points that read numbers and files.

Every input must give a right result or a named error (``ValueError``, of which
``ConfigNotFoundError`` and ``CheckpointError`` are kinds), never another exception type
and never a non-finite number in a result. Derandomised, so CI sees the same examples.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import quadjax as qj
from quadjax.plant.randomization import load_randomization
from quadjax.resources import dump_yaml, load_yaml, read_config_text
from quadjax.sysid import load_flight
from quadjax.training.config import load_config

FUZZ = settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)

numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2**40), max_value=2**40),
    st.sampled_from([0, 1, -1, 0.5, 1e-300, 1e300, 3e-4]),
)
scalars = st.one_of(
    numbers, st.booleans(), st.none(), st.text(max_size=8), st.lists(numbers, max_size=4)
)


def _yaml_text(value) -> str:
    text = dump_yaml(value, flow=True).strip()
    return text.removesuffix("...").strip()


def _finite_tree(cfg):
    if isinstance(cfg, dict):
        return all(_finite_tree(v) for v in cfg.values())
    if isinstance(cfg, list | tuple):
        return all(_finite_tree(v) for v in cfg)
    if isinstance(cfg, float):
        return math.isfinite(cfg)
    return True


CONFIG_KEYS = [
    "seed", "ppo.learning_rate", "ppo.num_envs", "ppo.batch_size", "ppo.num_timesteps",
    "ppo.discounting", "ppo.entropy_cost", "ppo.episode_length", "ppo.reward_scaling",
    "ppo.max_grad_norm", "network.init_noise_std", "network.policy_hidden", "eval.episodes",
    "eval.seed", "env.options.crash_penalty", "env.options.target", "env.options.w_pos",
    "env.options.control_dt", "env.options.substeps", "env.options.max_tilt_deg",
    "env.options.thrust_range", "env.options.obs_noise", "env.params", "env.randomization",
    "nonsense.key", "ppo.not_a_key",
]  # fmt: skip


@FUZZ
@given(key=st.sampled_from(CONFIG_KEYS), value=scalars)
def test_config_overrides_give_a_config_or_a_named_error(key, value):
    try:
        cfg = load_config("hover_brax", [f"{key}={_yaml_text(value)}"])
    except ValueError:
        return
    assert _finite_tree(cfg), cfg


PRESET_KEYS = ["mass", "inertia", "arm_length", "k_thrust", "k_drag", "rotor_inertia",
               "gravity", "motor_tau", "omega_min", "omega_max", "body_drag", "frame",
               "units", "bogus"]  # fmt: skip


@FUZZ
@given(key=st.sampled_from(PRESET_KEYS), value=scalars)
def test_preset_files_give_params_or_a_named_error(tmp_path_factory, key, value):
    data = load_yaml(read_config_text("params", "crazyflie_x")[0])
    data[key] = value
    path = tmp_path_factory.mktemp("p") / "p.yaml"
    path.write_text(dump_yaml(data))
    try:
        p = qj.load_params(path)
    except ValueError:
        return
    p.validate()  # finite and in range, or it would raise


@FUZZ
@given(text=st.text(max_size=60))
def test_arbitrary_yaml_text_gives_a_named_error(tmp_path_factory, text):
    folder = tmp_path_factory.mktemp("y")
    (folder / "p.yaml").write_text(text)
    (folder / "r.yaml").write_text(text)
    for load in (qj.load_params, load_randomization):
        try:
            out = load(folder / ("p.yaml" if load is qj.load_params else "r.yaml"))
        except ValueError:
            continue
        if isinstance(out, qj.QuadParams):
            out.validate()
        else:
            assert all(math.isfinite(v) for _, lo, hi in out.ranges for v in (lo, hi))


@FUZZ
@given(
    ranges=st.dictionaries(
        st.sampled_from(["mass", "k_thrust", "inertia", "wings", "edge_probability"]),
        scalars,
        max_size=3,
    )
)
def test_randomization_files_give_ranges_or_a_named_error(tmp_path_factory, ranges):
    path = tmp_path_factory.mktemp("r") / "r.yaml"
    path.write_text(dump_yaml(ranges))
    try:
        r = load_randomization(path)
    except ValueError:
        return
    for _, lo, hi in r.ranges:
        assert math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi
    assert 0 <= r.edge_probability <= 1


P = qj.load_params("crazyflie_x")
X0 = qj.hover_state(P)
U0 = qj.hover_omega(P)
dts = st.one_of(
    numbers,
    st.booleans(),
    st.none(),
    st.text(max_size=4),
    numbers.map(lambda v: np.asarray(v)),
    st.floats(allow_nan=True, allow_infinity=True, width=32).map(jnp.asarray),
    st.sampled_from([np.array(True), np.array([0.01, -0.01]), jnp.asarray(1j), b"0.1"]),
)


@FUZZ
@given(dt=dts, method=st.sampled_from(["rk4", "euler", "semi_implicit_euler", "rk45", 3]))
def test_step_arguments_give_a_finite_state_or_a_named_error(dt, method):
    try:
        out = qj.step(X0, U0, P, dt, method=method)
    except ValueError:
        return
    dt_arr = np.asarray(dt, dtype=np.float64)
    assert np.all(dt_arr > 0) and np.all(np.isfinite(dt_arr))
    if float(np.max(dt_arr)) < 1.0:  # a short step from hover stays finite
        assert np.all(np.isfinite(np.asarray(out)))


@FUZZ
@given(
    x_shape=st.sampled_from([(13,), (12,), (2, 13), (0, 13), (13, 1), ()]),
    u_shape=st.sampled_from([(4,), (3,), (2, 4), (0, 4), ()]),
    steps=st.sampled_from([0, 1, 2]),
)
def test_state_and_input_shapes_give_a_result_or_a_named_error(x_shape, u_shape, steps):
    x = jnp.broadcast_to(X0[: x_shape[-1]] if x_shape else X0[0], x_shape)
    u = jnp.broadcast_to(U0[: u_shape[-1]] if u_shape else U0[0], u_shape)
    try:
        out = qj.rollout(x, jnp.broadcast_to(u, (steps, *u.shape)), P, 0.01)
    except ValueError:
        return
    assert out.shape[0] == steps and np.all(np.isfinite(np.asarray(out)))


COLUMNS = ["t", "px", "py", "pz", "qw", "qx", "qy", "qz", "vx", "vy", "vz", "wx", "wy", "wz",
           "u1", "u2", "u3", "u4", "u5", "omega1", "bogus"]  # fmt: skip
cells = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["", "nan", "1e400", "abc", "0", "-1", " 2 "]),
)


@FUZZ
@given(
    header=st.lists(st.sampled_from(COLUMNS), min_size=0, max_size=22),
    rows=st.lists(st.lists(cells, min_size=0, max_size=22), max_size=5),
    full=st.booleans(),
)
def test_csv_logs_give_a_flight_or_a_named_error(tmp_path_factory, header, rows, full):
    if full:  # a well-formed header, so the fuzz reaches the data rows too
        header = COLUMNS[:18]
    path = tmp_path_factory.mktemp("c") / "log.csv"
    path.write_text("\n".join([",".join(header)] + [",".join(r) for r in rows]) + "\n")
    try:
        flight = load_flight(path)
    except ValueError:
        return
    assert np.all(np.isfinite(flight.t)) and flight.us.shape[0] == flight.t.shape[0]


def test_a_directory_or_non_utf8_file_is_named(tmp_path):
    with pytest.raises(ValueError, match="is a folder"):
        load_flight(tmp_path)
    (tmp_path / "x.csv").write_bytes(b"t,px\n\xff\xfe\n")
    with pytest.raises(ValueError, match="x.csv is not UTF-8"):
        load_flight(tmp_path / "x.csv")
    (tmp_path / "h.csv").write_text(",".join(COLUMNS[:18]) + "\n")
    with pytest.raises(ValueError, match="no data rows"):
        load_flight(tmp_path / "h.csv")
    with pytest.raises(ValueError, match="is a folder"):
        qj.load_params(tmp_path)


SECTION_KEYS = [
    ("wind", "speed"), ("wind", "gust_amplitude"), ("wind", "gust_period"),
    ("wind", "turbulence"), ("wind", "altitude"), ("disturbance", "rate"),
    ("disturbance", "force"), ("disturbance", "torque"), ("disturbance", "duration"),
    ("disturbance", "until"), ("actuator", "latency"), ("actuator", "buffer_steps"),
    ("actuator", "action_history"), ("actuator", "motor_noise"),
    ("powertrain", "thrust_curve"), ("powertrain", "voltage"), ("sensors", "imu"),
    ("sensors", "mocap"), ("sensors", "estimator"), ("control_dt", None),
    ("episode_seconds", None), ("hover_estimator_tau", None),
]  # fmt: skip
extreme = st.sampled_from([float("nan"), float("inf"), -float("inf"), 1e300, -1e300, 1e-300,
                           0.0, -1.0, 10**7, 2.5])  # fmt: skip
section_values = st.one_of(extreme, st.lists(extreme, min_size=1, max_size=4), scalars)


@settings(FUZZ, max_examples=40)
@given(where=st.sampled_from(SECTION_KEYS), value=section_values)
def test_sim_to_real_wind_and_sensor_options_give_an_env_or_a_named_error(where, value):
    from quadjax.envs import QuadEnv

    section, key = where
    options = {section: value} if key is None else {section: {key: value}}
    if section == "disturbance" and key is not None:
        options[section].setdefault("rate", 1.0)
    try:
        env = QuadEnv("hover", **options)
    except ValueError:
        return
    _, s = env.reset(jax.random.PRNGKey(0))
    out = env.step(jax.random.PRNGKey(1), s, jnp.zeros(env.action_size))
    assert bool(jnp.all(jnp.isfinite(out.obs))) and bool(jnp.isfinite(out.reward))


@FUZZ
@given(wind=extreme, turbulence=extreme, push=extreme, factor=extreme)
def test_evaluate_flags_give_options_or_a_named_error(wind, turbulence, push, factor):
    from quadjax.envs import QuadEnv
    from quadjax.training.report import parse_perturbation, surroundings_options

    try:
        parse_perturbation([f"mass={factor}"])
    except ValueError:
        pass
    try:
        options = surroundings_options(wind, turbulence, push)
        QuadEnv("hover", **options)
    except ValueError:
        return
