import json

import jax
import numpy as np
import pytest
from jax.test_util import check_grads

import quadjax as qj
from quadjax import sysid
from quadjax.sysid.__main__ import main as cli

P = qj.load_params("crazyflie_x")
GUESS = P.replace(
    k_thrust=P.k_thrust * 1.3, k_drag=P.k_drag * 0.7, inertia=P.inertia * np.array([1.3, 0.7, 1.3])
)


@pytest.fixture(scope="module")
def flight10():
    return sysid.simulate_excited_flight(P, duration=10.0, rate=200.0)


def _errors(fp):
    rel = lambda a, b: float(np.max(np.abs(np.asarray(a) / np.asarray(b) - 1)))  # noqa: E731
    return {
        "k_thrust": rel(fp.k_thrust, P.k_thrust),
        "Ixx_Iyy": rel(fp.inertia[:2], P.inertia[:2]),
        "kd_over_Izz": rel(fp.k_drag / fp.inertia[2], P.k_drag / P.inertia[2]),
    }


def test_recovery_on_noise_free_data(flight10):
    t, xs, us = flight10
    fp, rep = sysid.fit(t, xs, us, GUESS)
    assert rep.converged and rep.final_loss < 1e-5 * rep.initial_loss
    assert max(_errors(fp).values()) < 1e-4
    assert abs(float(fp.inertia[2] / P.inertia[2]) - 1) < 1e-3


def test_recovery_under_realistic_noise_within_one_percent(flight10):
    t, xs, us = flight10
    noisy = sysid.add_measurement_noise(xs, seed=1)
    fp, rep = sysid.fit(t, noisy, us, GUESS)
    err = _errors(fp)
    assert max(err.values()) < 0.01, err
    assert rep.wall_time_s < 30
    # The reported uncertainty is of the right size: within 5 sigma of the actual error.
    assert err["k_thrust"] < 5 * rep.relative_std["k_thrust"] + 1e-6
    assert err["Ixx_Iyy"] < 5 * max(rep.relative_std["inertia"][:2])
    assert set(rep.fitted) == {"k_thrust", "k_drag", "inertia"} and rep.iterations > 0


def test_loss_gradient_matches_finite_differences(x64, flight10):
    t, xs, us = flight10
    guess64 = jax.tree_util.tree_map(lambda a: jax.numpy.asarray(np.asarray(a), "float64"), GUESS)
    loss, theta0 = sysid.loss_function(t[:400], xs[:400], us[:400], guess64)
    assert theta0["k_thrust"].dtype == np.float64
    check_grads(loss, (theta0,), order=1, modes=("rev",), atol=1e-6, rtol=1e-5)


def test_yaw_only_flight_warns_that_only_kdrag_over_izz_is_known():
    t, xs, us = sysid.simulate_excited_flight(P, 6.0, 200.0, amplitude=(0.2, 0.0, 0.0, 0.5))
    guess = P.replace(k_drag=P.k_drag * 1.3, inertia=P.inertia * 1.2)
    with pytest.warns(sysid.IdentifiabilityWarning) as record:
        fp, rep = sysid.fit(t, xs, us, guess, fit=("k_drag", "inertia"))
    text = " ".join(str(w.message) for w in record)
    assert "k_drag" in text and "Izz" in text
    ratio = float(fp.k_drag / fp.inertia[2] / (P.k_drag / P.inertia[2]))
    assert abs(ratio - 1) < 1e-3  # the ratio itself is well determined
    assert rep.warnings


def test_round_trip_data_fit_yaml_load(tmp_path, flight10):
    t, xs, us = flight10
    for suffix in (".npz", ".csv"):
        data = tmp_path / f"flight{suffix}"
        sysid.save_flight(t, sysid.add_measurement_noise(xs), us, data)
        out = tmp_path / f"fitted{suffix}.yaml"
        report = tmp_path / f"report{suffix}.json"
        code = cli(
            [
                "fit",
                str(data),
                "--params",
                "crazyflie_x",
                "--out",
                str(out),
                "--report",
                str(report),
            ]
        )
        assert code == 0
        fitted = qj.load_params(out)
        assert abs(float(fitted.k_thrust / P.k_thrust) - 1) < 0.01
        assert json.loads(report.read_text())["converged"] is True
        # never overwrites silently
        with pytest.raises(SystemExit, match="exists"):
            cli(["fit", str(data), "--params", "crazyflie_x", "--out", str(out)])


def test_cli_simulate_and_bad_data(tmp_path, capsys):
    path = tmp_path / "sim.npz"
    assert cli(["simulate", str(path), "--params", "crazyflie_x", "--duration", "1"]) == 0
    assert sysid.load_flight(path).t.shape == (200,)
    bad = tmp_path / "bad.csv"
    bad.write_text("t,px\n0,0\n")
    assert (
        cli(["fit", str(bad), "--params", "crazyflie_x", "--out", str(tmp_path / "o.yaml")]) == 2
    )
    assert "columns" in capsys.readouterr().err


def _short():
    t, xs, us = sysid.simulate_excited_flight(P, 2.0, 200.0)
    return t, xs, us


def test_bad_inputs_are_rejected():
    t, xs, us = _short()
    with pytest.raises(ValueError, match="mismatched lengths"):
        sysid.fit(t[:-1], xs, us, GUESS)
    t2 = t.copy()
    t2[10] = t2[9]
    with pytest.raises(ValueError, match="duplicated"):
        sysid.fit(t2, xs, us, GUESS)
    t3 = t.copy()
    t3[10], t3[11] = t3[11], t3[10]
    with pytest.raises(ValueError, match="strictly increasing"):
        sysid.fit(t3, xs, us, GUESS)
    with pytest.raises(ValueError, match="uniform"):
        sysid.fit(t * np.linspace(1, 1.2, len(t)), xs, us, GUESS)
    us_neg = us.copy()
    us_neg[5, 0] = -10
    with pytest.raises(ValueError, match="rotor speeds must be >= 0"):
        sysid.fit(t, xs, us_neg, GUESS)
    with pytest.raises(ValueError, match="unknown or repeated names"):
        sysid.fit(t, xs, us, GUESS, fit=("k_thrust", "wingspan"))
    with pytest.raises(ValueError, match="motor_tau needs logged rotor speeds"):
        sysid.fit(t, xs, us, GUESS, fit=("motor_tau",))
    with pytest.raises(ValueError, match="rotor_inertia: the initial guess must be > 0"):
        sysid.fit(
            t, xs, us, GUESS.replace(rotor_inertia=GUESS.rotor_inertia * 0), fit=("rotor_inertia",)
        )
    with pytest.raises(ValueError, match="unknown options"):
        sysid.fit(t, xs, us, GUESS, learning_rate=0.1)
    with pytest.raises(ValueError, match="rotor columns"):
        sysid.fit(t, xs, us[:, :3], GUESS)


def test_nan_rows_are_dropped_and_reported():
    t, xs, us = _short()
    xs = xs.copy()
    xs[100:103, 8] = np.nan
    fp, rep = sysid.fit(t, xs, us, GUESS)
    assert rep.samples_dropped == 3 and np.isfinite(float(fp.k_thrust))
    assert rep.samples_used < len(t) - 3


def test_non_convergence_is_reported_not_hidden():
    t, xs, us = _short()
    fp, rep = sysid.fit(t, xs, us, GUESS, max_iter=1)
    assert not rep.converged and "iteration limit" in rep.message
    assert np.isfinite(float(fp.k_thrust))


def test_the_compiled_fit_steps_as_optax_does_and_compiles_once_per_layout():
    """The fit's loop in one compile equals L-BFGS stepped by hand; a second log reuses it."""
    import importlib

    import optax

    fit_module = importlib.import_module("quadjax.sysid.fit")
    t, xs, us = _short()
    _, rep = sysid.fit(t, xs, us, GUESS, max_iter=4, warn=False)
    with jax.enable_x64(True):
        guess64 = jax.tree_util.tree_map(
            lambda a: jax.numpy.asarray(np.asarray(a), "float64"), GUESS
        )
        loss, theta = sysid.loss_function(t, xs, us, guess64)
        opt = optax.lbfgs()
        state, losses = opt.init(theta), [float(loss(theta))]
        value_and_grad = optax.value_and_grad_from_state(loss)

        @jax.jit
        def by_hand(theta, state):
            value, grad = value_and_grad(theta, state=state)
            updates, state = opt.update(grad, state, theta, value=value, grad=grad, value_fn=loss)
            return optax.apply_updates(theta, updates), state, value

        for _ in range(4):
            theta, state, value = by_hand(theta, state)
            losses.append(float(value))  # the loss of the iterate the step started from
    assert rep.iterations == 4 and len(rep.loss_history) == len(rep.param_history) == 5
    np.testing.assert_allclose(rep.loss_history, losses, rtol=1e-9)
    np.testing.assert_allclose(
        rep.param_history[-1]["k_thrust"], float(np.exp(theta["k_thrust"])), rtol=1e-9
    )
    solve = fit_module._solver((7, 8, 9, 10, 11, 12), 4)
    assert solve._cache_size() == 1
    sysid.fit(t, sysid.add_measurement_noise(xs, seed=3), us, GUESS, max_iter=4, warn=False)
    assert solve._cache_size() == 1  # another log of the same layout: no new compile


def test_excitation_signal_properties():
    t = np.arange(20000) / 200.0  # 100 s
    e = sysid.multisine(t)
    assert e.shape == (20000, 4) and np.allclose(np.abs(e).max(0), 1.0)
    # channels are nearly uncorrelated over a long window (disjoint frequencies)
    c = np.corrcoef(e.T)
    assert np.max(np.abs(c - np.eye(4))) < 0.1


def _constant_flight(omega, seconds=3.0, rate=200.0):
    """A log of rotor speeds held at ``omega`` from hover (pure hover, or motors off)."""
    T = int(seconds * rate)
    x0 = qj.hover_state(P)
    us = np.broadcast_to(np.asarray(omega, np.float64), (T, 4)).copy()
    xs = np.concatenate([np.asarray(x0)[None], np.asarray(qj.rollout(x0, us[:-1], P, 1 / rate))])
    return np.arange(T) / rate, xs, us


def test_pure_hover_identifies_only_k_thrust_and_keeps_the_rest():
    t, xs, us = _constant_flight(qj.hover_omega(P))
    with pytest.warns(sysid.IdentifiabilityWarning, match="Ixx"):
        fp, rep = sysid.fit(t, xs, us, GUESS)
    assert rep.identifiable == {"inertia": ["no", "no", "no"], "k_drag": "no", "k_thrust": "yes"}
    assert rep.relative_std["inertia"] == [None, None, None] and rep.relative_std["k_drag"] is None
    np.testing.assert_allclose(fp.inertia, GUESS.inertia)  # kept at the guess, not inf
    np.testing.assert_allclose(fp.k_drag, GUESS.k_drag)
    assert abs(float(fp.k_thrust / P.k_thrust) - 1) < 1e-3 and rep.usable


def test_motors_off_log_is_not_usable_and_the_cli_writes_nothing(tmp_path, capsys):
    t, xs, us = _constant_flight(np.zeros(4), seconds=2.0)
    with pytest.warns(sysid.IdentifiabilityWarning):
        _, rep = sysid.fit(t, xs, us, GUESS)
    assert not rep.converged and not rep.usable and "identifiable" in rep.message
    path = tmp_path / "off.npz"
    sysid.save_flight(t, xs, us, path)
    out = tmp_path / "fit.yaml"
    assert cli(["fit", str(path), "--params", "crazyflie_x", "--out", str(out)]) == 2
    assert not out.exists() and "nothing written" in capsys.readouterr().err


def test_fit_options_and_guess_are_validated(tmp_path):
    t, xs, us = _constant_flight(qj.hover_omega(P), seconds=1.0)
    for kw, match in (
        ({"max_iter": -1}, "max_iter"),
        ({"max_iter": 2.5}, "max_iter"),
        ({"tol": float("nan")}, "tol"),
        ({"half_window": 0}, "half_window"),
        ({"warn": "yes"}, "warn"),
        ({"seed": 0}, "unknown options"),
    ):
        with pytest.raises(ValueError, match=match):
            sysid.fit(t, xs, us, GUESS, **kw)
    with pytest.raises(ValueError, match="params0.mass"):
        sysid.fit(t, xs, us, P.replace(mass=-P.mass))
    for kw, match in (({"duration": 0.0}, "duration"), ({"amplitude": -1.0}, "amplitude"),
                      ({"rate": float("nan")}, "rate"), ({"seed": -2}, "seed")):  # fmt: skip
        with pytest.raises(ValueError, match=match):
            sysid.simulate_excited_flight(P, **{"duration": 1.0, **kw})
    assert cli(["simulate", str(tmp_path / "z.npz"), "--params", "crazyflie_x",
                "--duration", "0"]) == 2  # fmt: skip
    path = tmp_path / "h.npz"
    sysid.save_flight(t, xs, us, path)
    out = tmp_path / "fit.yaml"
    code = cli(["fit", str(path), "--params", "crazyflie_x", "--out", str(out),
                "--report", str(tmp_path / "nodir" / "sub" / "r.json")])  # fmt: skip
    assert code in (0, 1) and out.exists()  # the report folder is made before the fit
    blocked = tmp_path / "file"
    blocked.write_text("")
    out2 = tmp_path / "fit2.yaml"
    code = cli(["fit", str(path), "--params", "crazyflie_x", "--out", str(out2),
                "--report", str(blocked / "r.json")])  # fmt: skip
    assert code == 2 and not out2.exists()  # refused before anything was written


def test_fit_recovers_rotor_and_parasitic_drag_from_a_flight_in_known_wind():
    import warnings

    p = qj.load_params("crazyflie_x_aero", parasitic_drag=[2e-3, 2e-3, 3e-3])
    wind = np.array([2.5, -1.0, 0.8])
    t, xs, us = sysid.simulate_excited_flight(p, 4.0, 200.0, wind=wind, amplitude=0.5)
    guess = p.replace(
        rotor_drag=p.rotor_drag * np.array([1.3, 0.7]), parasitic_drag=p.parasitic_drag * 1.4
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fitted, rep = sysid.fit(t, xs, us, guess, fit=("rotor_drag", "parasitic_drag"), wind=wind)
    np.testing.assert_allclose(fitted.rotor_drag, p.rotor_drag, rtol=0.02)
    np.testing.assert_allclose(fitted.parasitic_drag[:2], p.parasitic_drag[:2], rtol=0.05)
    assert rep.identifiable["rotor_drag"][0] == "yes"
    # in still air only the flight's own motion excites the drag: the report's 1-sigma
    # of the parasitic drag is far larger (about 10x on this flight)
    t, xs, us = sysid.simulate_excited_flight(p, 4.0, 200.0, amplitude=0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _, still = sysid.fit(t, xs, us, guess, fit=("rotor_drag", "parasitic_drag"))
    windy_std = max(rep.relative_std["parasitic_drag"])
    assert min(v or np.inf for v in still.relative_std["parasitic_drag"]) > 3 * windy_std


def test_fit_of_aero_coefficients_needs_aero_on_and_a_valid_wind():
    p = qj.load_params("crazyflie_x")
    t, xs, us = sysid.simulate_excited_flight(p, 1.0, 200.0)
    with pytest.raises(ValueError, match="rotor_drag: fitting an aerodynamic coefficient"):
        sysid.fit(t, xs, us, p, fit=("rotor_drag",))
    pa = qj.load_params("crazyflie_x_aero")
    with pytest.raises(ValueError, match="wind: expected"):
        sysid.fit(t, xs, us, pa, fit=("rotor_drag",), wind=np.zeros(2))


def test_fit_recovers_products_of_inertia_from_a_zero_guess():
    import warnings

    J = np.diag([1.43e-5, 1.43e-5, 2.89e-5])
    J[0, 1] = J[1, 0] = 6e-7
    J[0, 2] = J[2, 0] = -4e-7
    J[1, 2] = J[2, 1] = 3e-7
    p = qj.load_params("crazyflie_x", inertia=J.tolist())
    t, xs, us = sysid.simulate_excited_flight(p, 4.0, 200.0)
    guess = p.replace(products_of_inertia=p.products_of_inertia * 0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fitted, rep = sysid.fit(t, xs, us, guess, fit=("products_of_inertia",))
    np.testing.assert_allclose(fitted.products_of_inertia, p.products_of_inertia, atol=2e-8)
    assert rep.identifiable["products_of_inertia"] == ["yes"] * 3
    with pytest.raises(ValueError, match="products_of_inertia: fitting them needs"):
        sysid.fit(t, xs, us, qj.load_params("crazyflie_x"), fit=("products_of_inertia",))


def test_fit_recovers_asymmetric_motor_time_constants_from_rotor_speed_logs():
    """Rise and fall time constants from commanded and measured rotor speeds (2 s, 200 Hz)."""
    true = qj.load_params("crazyflie_x_lag")
    rate, seconds = 200.0, 2.0
    t = np.arange(int(rate * seconds)) / rate
    hover = np.asarray(qj.hover_omega(true))
    phases = np.array([0.0, 1.3, 2.1, 4.0])
    us = hover * (1 + 0.08 * np.sin(2 * np.pi * 1.7 * t[:, None] + phases))
    sub = 5
    x0 = np.asarray(qj.hover_state(true))
    xs = np.asarray(
        qj.rollout(x0, np.repeat(us, sub, axis=0), true, 1 / (rate * sub))[::sub][: len(t)]
    )
    guess = true.replace(motor_tau=true.motor_tau * 1.4, motor_tau_down=true.motor_tau_down * 0.7)
    fp, report = sysid.fit(t, xs, us, guess, fit=("motor_tau", "motor_tau_down"))
    assert abs(float(fp.motor_tau) / 0.136 - 1) < 0.02, report.fitted
    assert abs(float(fp.motor_tau_down) / 0.120 - 1) < 0.02, report.fitted
    with pytest.raises(ValueError, match="motor_tau_down: params0 has symmetric motors"):
        sysid.fit(t, xs, us, qj.load_params("crazyflie_x"), fit=("motor_tau_down",))


def _lagged_log(latency, rate=200.0, seconds=2.0):
    """Commands and the motion they give when each acts ``latency`` s after its log time."""
    true = qj.load_params("crazyflie_x_lag")
    return (*sysid.simulate_lagged_rotors(true, latency, seconds, rate), true)


def test_delay_commands_shifts_and_blends():
    us = np.arange(6.0)[:, None] * np.ones((1, 4))
    np.testing.assert_allclose(sysid.delay_commands(us, 0.0, 0.01), us)
    np.testing.assert_allclose(sysid.delay_commands(us, 0.02, 0.01)[:, 0], [0, 0, 0, 1, 2, 3])
    np.testing.assert_allclose(
        sysid.delay_commands(us, 0.015, 0.01)[:, 0], [0, 0, 0.5, 1.5, 2.5, 3.5]
    )
    with pytest.raises(ValueError, match="latency"):
        sysid.delay_commands(us, -0.01, 0.01)


def test_fit_latency_picks_the_whole_sample_latency(monkeypatch):
    """A 20 ms latency at 100 Hz, searched on whole samples only (3 fits, fast)."""
    t, xs, us, true = _lagged_log(0.02, rate=100.0, seconds=2.0)
    guess = true.replace(motor_tau=true.motor_tau * 1.3, motor_tau_down=true.motor_tau_down * 0.8)
    latency, fp, _ = sysid.fit_latency(t, xs, us, guess, max_latency=0.02, resolution=0.01)
    assert latency == pytest.approx(0.02)
    assert abs(float(fp.motor_tau) / 0.136 - 1) < 0.03
    with pytest.raises(ValueError, match="max_latency"):
        sysid.fit_latency(t, xs, us, guess, max_latency=-0.01)
    # Searches that would hang or plan too many fits are refused before any fit.
    with pytest.raises(ValueError, match=r"max_latency: 5 s is not shorter than the log"):
        sysid.fit_latency(t, xs, us, guess, max_latency=5.0)
    with pytest.raises(ValueError, match=r"max_latency: 1e\+09 s is not shorter"):
        sysid.fit_latency(t, xs, us, guess, max_latency=1e9)
    with pytest.raises(ValueError, match="resolution: 1e-20 s is below 0.001 of a sample"):
        sysid.fit_latency(t, xs, us, guess, max_latency=0.02, resolution=1e-20)
    monkeypatch.setattr("quadjax.sysid.latency.MAX_GRID_FITS", 10)
    with pytest.raises(ValueError, match="0.5 s is 51 samples, more than the 10 fits"):
        sysid.fit_latency(t, xs, us, guess, max_latency=0.5)
    with pytest.raises(ValueError, match="latency"):
        sysid.simulate_lagged_rotors(true, latency=-0.01)


@pytest.mark.slow
def test_fit_latency_recovers_latency_and_time_constants():
    """A 17.5 ms latency (3.5 samples at 200 Hz) and the lag time constants, from 2 s."""
    t, xs, us, true = _lagged_log(0.0175)
    guess = true.replace(motor_tau=true.motor_tau * 1.4, motor_tau_down=true.motor_tau_down * 0.7)
    latency, fp, report = sysid.fit_latency(t, xs, us, guess, max_latency=0.025)
    assert abs(latency - 0.0175) < 0.001, latency
    assert abs(float(fp.motor_tau) / 0.136 - 1) < 0.03, report.fitted
    assert abs(float(fp.motor_tau_down) / 0.120 - 1) < 0.03, report.fitted


def test_a_csv_with_a_byte_order_mark_loads(tmp_path, flight10):
    t, xs, us = flight10
    plain = tmp_path / "plain.csv"
    sysid.save_flight(t, xs, us, plain)
    bom = tmp_path / "bom.csv"
    bom.write_bytes(b"\xef\xbb\xbf" + plain.read_bytes())
    a, b = sysid.load_flight(plain), sysid.load_flight(bom)
    np.testing.assert_array_equal(a.xs, b.xs)
    with pytest.raises(ValueError, match="half_window"):
        sysid.fit(a.t, a.xs, a.us, P, ("k_thrust",), half_window=10**300)
