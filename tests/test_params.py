import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import quadjax as qj
from quadjax.resources import dump_yaml, load_yaml, read_config_text


def test_create_float32_default_and_leaves(make_params):
    p = make_params()
    assert p.mass.dtype == jnp.float32
    assert p.num_rotors == 4 and p.state_dim == 13
    leaves = jax.tree_util.tree_leaves(p)
    # every numeric field is a leaf; the model switches (motor_dynamics, aero,
    # full_inertia, ground_effect) are static
    assert len(leaves) == 20  # motor_tau_down: None (symmetric motors)
    assert p.model_terms == (False, False, False, False)


def test_create_float64_under_x64(x64, make_params):
    assert make_params().mass.dtype == jnp.float64


def test_frames_plus_and_x_follow_the_source(make_params):
    p = make_params("+")
    np.testing.assert_allclose(np.rad2deg(p.rotor_angles), [0, 90, 180, 270], atol=1e-5)
    np.testing.assert_array_equal(p.rotor_spins, [1, -1, 1, -1])
    p = make_params("x")
    np.testing.assert_allclose(np.rad2deg(p.rotor_angles), [-45, 45, 135, -135], atol=1e-5)


def test_explicit_layout_hexacopter(make_params):
    p = make_params({"angles_deg": [0, 60, 120, 180, 240, 300], "spins": [1, -1] * 3})
    assert p.num_rotors == 6
    assert qj.allocation_matrix(p).shape == (4, 6)


@pytest.mark.parametrize(
    "field,value",
    [
        ("mass", 0.0),
        ("mass", -1.0),
        ("inertia", (1e-3, 0.0, 1e-3)),
        ("inertia", (1e-3, 1e-3)),
        ("arm_length", -0.1),
        ("k_thrust", 0.0),
        ("k_drag", -1e-9),
        ("rotor_inertia", -1.0),
        ("gravity", -9.81),
        ("motor_tau", 0.0),
        ("omega_min", -1.0),
        ("body_drag", (0.0, -0.1, 0.0)),
        ("mass", "heavy"),
        ("mass", True),
        ("mass", float("nan")),
        ("frame", "y"),
        ("frame", {"angles_deg": [0, 90, 180, 270], "spins": [1, -1, 1]}),
        ("frame", {"angles_deg": [0, 90, 180, 270], "spins": [1, -1, 1, 2]}),
        ("frame", {"angles": [0, 90, 180]}),
    ],
)
def test_bad_parameters_name_the_field(field, value, make_params):
    with pytest.raises(ValueError, match=field.split("_")[0]):
        make_params(**{field: value})


def test_omega_limits_checked(make_params):
    with pytest.raises(ValueError, match="omega_max"):
        make_params(omega_min=500.0, omega_max=400.0)


def test_motor_dynamics_flag_changes_state_dim(make_params):
    p = make_params(motor_dynamics=True)
    assert p.state_dim == 17
    with pytest.raises(ValueError, match="motor_dynamics"):
        make_params(motor_dynamics="yes")


@pytest.mark.parametrize("name", ["crazyflie_x", "crazyflie_plus", "quad450_x", "firefly_hex"])
def test_presets_load_and_cite_sources(name):
    p = qj.load_params(name)
    p.validate()
    text = read_config_text("params", name)[0]
    data = load_yaml(text)
    assert data["units"] == "SI" and len(data["source"]) > 20
    # Each preset can hover with margin below its top rotor speed.
    assert np.all(np.asarray(qj.hover_omega(p)) < 0.9 * float(p.omega_max))


def test_preset_rotor_counts():
    assert qj.load_params("firefly_hex").num_rotors == 6
    assert qj.load_params("crazyflie_plus").num_rotors == 4
    assert set(qj.list_presets()) >= {"crazyflie_x", "crazyflie_plus", "quad450_x", "firefly_hex"}


def _write(tmp_path, data, name="p.yaml"):
    path = tmp_path / name
    path.write_text(dump_yaml(data))
    return path


def _preset_dict():
    return load_yaml(read_config_text("params", "crazyflie_x")[0])


def test_yaml_unknown_key(tmp_path):
    d = _preset_dict() | {"mass_kg": 1.0}
    with pytest.raises(ValueError, match="mass_kg: unknown key"):
        qj.load_params(_write(tmp_path, d))


def test_yaml_missing_key(tmp_path):
    d = _preset_dict()
    del d["k_thrust"]
    with pytest.raises(ValueError, match="k_thrust: required"):
        qj.load_params(_write(tmp_path, d))


def test_yaml_wrong_units(tmp_path):
    d = _preset_dict() | {"units": "imperial"}
    with pytest.raises(ValueError, match="units"):
        qj.load_params(_write(tmp_path, d))


def test_yaml_wrong_value_type(tmp_path):
    d = _preset_dict() | {"mass": "30 g"}
    with pytest.raises(ValueError, match="mass"):
        qj.load_params(_write(tmp_path, d))


def test_yaml_not_a_mapping_and_bad_syntax(tmp_path):
    (tmp_path / "a.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(ValueError, match="mapping"):
        qj.load_params(tmp_path / "a.yaml")
    (tmp_path / "b.yaml").write_text("mass: [1, 2\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        qj.load_params(tmp_path / "b.yaml")


def test_yaml_safe_loader_rejects_python_tags(tmp_path):
    (tmp_path / "c.yaml").write_text("mass: !!python/object/apply:os.system ['true']\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        qj.load_params(tmp_path / "c.yaml")


def test_unknown_preset_and_missing_file(tmp_path):
    with pytest.raises(ValueError, match="unknown preset"):
        qj.load_params("no_such_drone")
    with pytest.raises(ValueError, match="no such file"):
        qj.load_params(tmp_path / "missing.yaml")


@pytest.mark.parametrize("preset", ["firefly_hex", "crazyflie_x_lag"])
def test_save_load_round_trip(tmp_path, preset):
    p = qj.load_params(preset)
    path = qj.save_params(p, tmp_path / "rt.yaml", source="round-trip test")
    q = qj.load_params(path)
    for f in dataclasses.fields(p):
        a, b = getattr(q, f.name), getattr(p, f.name)
        if b is None:  # an optional leaf that is off
            assert a is None, f.name
            continue
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6, atol=1e-6)
    assert not list(tmp_path.glob("*.tmp"))


def test_stack_and_validate(make_params):
    ps = qj.stack_params([make_params(mass=m) for m in (0.4, 0.5, 0.6)])
    assert ps.batch_shape == (3,)
    ps.validate()
    with pytest.raises(ValueError, match="mass"):
        ps.replace(mass=jnp.array([0.4, -0.5, 0.6])).validate()
    with pytest.raises(ValueError, match="same rotors"):
        qj.stack_params([make_params("+"), make_params("hex+")])


def test_yaml_1_2_floats_in_presets(tmp_path):
    text = read_config_text("params", "crazyflie_x")[0].replace("mass: 0.030", "mass: 3e-2")
    assert "3e-2" in text
    (tmp_path / "p.yaml").write_text(text)
    assert float(qj.load_params(tmp_path / "p.yaml").mass) == pytest.approx(0.03)
