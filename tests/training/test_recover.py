import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("brax")

from quadjax.cli import recover_main  # noqa: E402
from quadjax.training import load_policy  # noqa: E402
from quadjax.training.recover import RECOVERY_NOISE, parse_start, train_recovery  # noqa: E402

# 60 degrees of roll, 1.5 m/s sideways and 4 rad/s: the hardest recovery start.
THROWN = (0.1, -0.1, 0.0, 0.8660254, 0.5, 0.0, 0.0, 0.0, 1.5, 0.0, 4.0, 0.0, 0.0)


def test_parse_start_names_the_problem():
    assert parse_start(",".join(map(str, THROWN))) == THROWN
    with pytest.raises(ValueError, match="expected 13 comma-separated numbers"):
        parse_start("0,0,0")
    with pytest.raises(ValueError, match="entry 2 is not a number"):
        parse_start("0,x," + ",".join(["0"] * 11))
    with pytest.raises(ValueError, match="entry 13 is not finite"):
        parse_start(",".join(["1"] * 12 + ["nan"]))


def test_a_recovery_run_is_an_ordinary_run_around_its_start(tmp_path):
    run = tmp_path / "run"
    record = train_recovery(THROWN, run, episodes=8, updates=1)
    saved = json.loads((run / "recovery.json").read_text())
    assert saved == record
    for key in ("train_s", "compile_s", "success_rate", "episodes"):
        assert key in saved
    assert saved["episodes"] == 8 and 0.0 <= saved["success_rate"] <= 1.0
    assert saved["train_s"] > 0 and saved["compile_s"] > 0
    policy = load_policy(run)
    env = policy.make_env()
    assert env.config.start_state == THROWN
    _, states = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), 64))
    x = np.asarray(states.x)
    r = RECOVERY_NOISE
    assert np.all(np.abs(x[:, 0:3] - np.array(THROWN[0:3])) <= r["pos_range"] + 1e-6)
    assert np.all(np.abs(x[:, 7:10] - np.array(THROWN[7:10])) <= r["vel_range"] + 1e-6)
    assert np.all(np.abs(x[:, 10:13] - np.array(THROWN[10:13])) <= r["rate_range"] + 1e-6)
    cos_half = np.abs(x[:, 3:7] @ np.array(THROWN[3:7]))  # angle between the attitudes
    assert np.all(2 * np.degrees(np.arccos(np.minimum(cos_half, 1.0))) <= r["max_tilt_deg"] + 1e-3)
    assert policy(jnp.asarray(np.zeros(env.observation_size, np.float32))).shape == (4,)


def test_the_command_refuses_a_start_beyond_the_box_before_training(tmp_path, capsys):
    far = ",".join(map(str, (0.7,) + THROWN[1:]))
    assert recover_main(["--start", far, "--out", str(tmp_path / "r"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "max_pos_error" in err
    assert not (tmp_path / "r").exists()
    zero_q = "0,0,0,0,0,0,0,0,0,0,0,0,0"
    assert recover_main(["--start", zero_q, "--out", str(tmp_path / "r"), "--quiet"]) == 2
    assert "quaternion" in capsys.readouterr().err
