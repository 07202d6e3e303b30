from pathlib import Path

import pytest

from quadjax.training.config import apply_overrides, check_config, load_config

CONFIGS = sorted((Path(__file__).parents[2] / "configs" / "train").glob("*.yaml"))


def test_every_shipped_config_exists_and_validates():
    names = {p.name for p in CONFIGS}
    for task in ("hover", "track"):
        assert {f"{task}_{t}.yaml" for t in ("brax", "sb3", "apg")} <= names
    for path in CONFIGS:
        cfg = load_config(path)
        assert cfg.trainer in path.name and cfg.task in path.name
        section = cfg.apg if cfg.trainer == "apg" else cfg.ppo
        assert section.num_timesteps > 0


def test_overrides_parse_yaml_values_and_nest(tiny_config):
    cfg = apply_overrides(tiny_config(), ["ppo.learning_rate=3e-4", "env.options.pos_range=0.1"])
    assert cfg["ppo"]["learning_rate"] == 3e-4
    assert cfg["env"]["options"]["initial"]["pos_range"] == 0.1  # the short form's section
    assert check_config(cfg).ppo.learning_rate == 3e-4
    # Brax's enum-valued argument takes its names.
    cfg = apply_overrides(tiny_config(), ["ppo.learning_rate_schedule=ADAPTIVE_KL"])
    assert check_config(cfg).ppo.learning_rate_schedule == "ADAPTIVE_KL"
    with pytest.raises(ValueError, match="KEY=VALUE"):
        apply_overrides(tiny_config(), ["ppo.learning_rate"])


@pytest.mark.parametrize(
    "edit,match",
    [
        (lambda c: c.update(bogus=1), "bogus: unknown key"),
        (lambda c: c["network"].update(layers=3), "network.layers: unknown key"),
        (lambda c: c["ppo"].update(learning_rat=1e-3), "ppo.learning_rat: unknown key"),
        (lambda c: c["ppo"].update(num_envs="many"), r"ppo.num_envs: expected an integer"),
        (lambda c: c["ppo"].update(learning_rate="fast"), r"ppo.learning_rate: expected a number"),
        (
            lambda c: c["ppo"].update(learning_rate_schedule="COSINE"),
            "ppo.learning_rate_schedule: expected one of 'NONE' or 'ADAPTIVE_KL'",
        ),
        (lambda c: c["ppo"].pop("num_timesteps"), "ppo.num_timesteps: required"),
        (lambda c: c.update(trainer="rllib"), "trainer: expected one of"),
        (lambda c: c.update(task="loop"), r"task: unknown task 'loop'; expected one of \['hover'"),
        (lambda c: c["network"].update(activation="gelu"), "network.activation"),
        (lambda c: c["network"].update(policy_hidden=[0]), "network.policy_hidden"),
        (
            lambda c: c["network"].update(value_obs="state"),
            "network.value_obs: expected one of 'observation' or 'privileged'",
        ),
        (lambda c: c["env"]["options"].update(bogus=1), "env.options.bogus: unknown key"),
        (lambda c: c["env"].update(params="no_such_drone"), "no_such_drone"),
        (lambda c: c["eval"].update(episodes=0), "eval.episodes"),
        (lambda c: c.update(stages={"num_timesteps": 900}), "stages: expected a list"),
        (lambda c: c.update(stages=[{"learning_rate": 1e-4}]), r"stages\[0\].num_timesteps"),
        (lambda c: c.update(stages=[{"num_timesteps": 300}]), "must exceed.* 400"),
        (
            lambda c: c.update(stages=[{"num_timesteps": 900, "normalize_observations": False}]),
            r"stages\[0\].normalize_observations",
        ),
        (
            lambda c: c.update(stages=[{"num_timesteps": 900, "lr": 1}]),
            r"stages\[0\].lr: unknown key",
        ),
        (
            lambda c: c.update(stages=[{"num_timesteps": 900, "learning_rate": "low"}]),
            r"stages\[0\].learning_rate: expected a number",
        ),
    ],
)
def test_bad_configs_name_the_problem(edit, match, tiny_config):
    cfg = tiny_config()
    edit(cfg)
    with pytest.raises((ValueError, FileNotFoundError), match=match):
        check_config(cfg)


def test_sb3_keys_are_checked_against_sb3(tiny_config):
    cfg = tiny_config("sb3")
    check_config(cfg)
    cfg["ppo"]["unroll_length"] = 10  # a Brax key
    with pytest.raises(ValueError, match="unroll_length"):
        check_config(cfg)
    cfg = tiny_config("sb3")
    cfg["network"]["value_obs"] = "privileged"  # the asymmetric critic is Brax's
    with pytest.raises(ValueError, match="network.value_obs: 'privileged'.*Brax-only"):
        check_config(cfg)


def test_load_config_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such file"):
        load_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("trainer: [brax\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        load_config(bad)
    bad.write_text("- 1\n- 2\n")
    with pytest.raises(ValueError, match="mapping"):
        load_config(bad)


@pytest.mark.parametrize(
    "override, match",
    [
        ("ppo.learning_rate=.nan", "ppo.learning_rate: must be finite"),
        ("ppo.learning_rate=-1", "ppo.learning_rate: must be > 0"),
        ("ppo.learning_rate=.inf", "ppo.learning_rate: must be finite"),
        ("ppo.num_envs=0", "ppo.num_envs: must be >= 1"),
        ("ppo.episode_length=-3", "ppo.episode_length: must be >= 1"),
        ("ppo.discounting=2.0", "ppo.discounting: must be <= 1"),
        ("ppo.entropy_cost=-0.1", "ppo.entropy_cost: must be >= 0"),
        ("env.options.crash_penalty=.nan", "env.options.reward.crash_penalty: must be finite"),
        ("env.options.target=[.nan,0,0]", r"env.options.target\[0\]: must be finite"),
        ("env.options.target=[0,0]", r"env.options.target\[2\]: required"),
        ("seed=-1", "seed: must be >= 0"),
        ("eval.seed=-5", "eval.seed"),
        ("network.init_noise_std=.inf", "network.init_noise_std"),
    ],
)
def test_every_number_is_finite_and_in_range(override, match):
    with pytest.raises(ValueError, match=match):
        load_config("hover_brax", [override])


def test_sb3_numbers_are_checked_too():
    for override, match in (
        ("ppo.gamma=1.5", "ppo.gamma"),
        ("ppo.n_steps=0", "ppo.n_steps"),
        ("ppo.clip_range=0", "ppo.clip_range"),
    ):
        with pytest.raises(ValueError, match=match):
            load_config("hover_sb3", [override])
    assert load_config("hover_sb3", ["ppo.learning_rate=3e-4"]).ppo.learning_rate == 3e-4


def test_trainer_lookup_by_name():
    from quadjax.training import train_apg, train_brax, trainer

    assert trainer("brax") is train_brax and trainer("apg") is train_apg
    with pytest.raises(ValueError, match="trainer: expected one of"):
        trainer("ppo")


def test_configs_load_without_importing_any_framework():
    # The ppo keys are listed by quadjax: checking a config imports neither trainer.
    import subprocess
    import sys

    code = (
        "import sys; from quadjax.training.config import load_config, train_config_schema; "
        "[load_config(n) for n in ('hover_brax', 'hover_sb3', 'hover_apg')]; "
        "train_config_schema(); "
        "print('IMPORTED', sorted(m for m in ('torch', 'stable_baselines3', 'brax') "
        "if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    line = [x for x in out.stdout.splitlines() if x.startswith("IMPORTED")]
    assert line == ["IMPORTED []"], out.stdout[-1000:] + out.stderr[-2000:]


@pytest.mark.brax
def test_listed_brax_keys_are_arguments_of_the_installed_ppo_train_with_its_defaults():
    import inspect

    from brax.training.agents.ppo import train as brax_ppo

    from quadjax.training.brax_ppo import BRAX_OWNED
    from quadjax.training.config import BRAX_PPO_KEYS

    sig = inspect.signature(brax_ppo.train).parameters
    assert {k: sig[k].default for k in BRAX_PPO_KEYS} == BRAX_PPO_KEYS
    assert not BRAX_OWNED & set(BRAX_PPO_KEYS) and BRAX_OWNED <= set(sig)


def test_listed_sb3_keys_are_arguments_of_the_installed_ppo_with_its_defaults():
    import inspect

    from stable_baselines3 import PPO

    from quadjax.training.config import SB3_PPO_KEYS
    from quadjax.training.sb3_ppo import SB3_OWNED

    sig = inspect.signature(PPO.__init__).parameters
    assert {k: sig[k].default for k in SB3_PPO_KEYS} == SB3_PPO_KEYS
    assert not SB3_OWNED & set(SB3_PPO_KEYS) and SB3_OWNED <= set(sig)


def test_passthrough_reaches_the_trainer_and_bad_keys_are_named():
    from stable_baselines3 import PPO

    from quadjax.training.config import ppo_arguments
    from quadjax.training.sb3_ppo import SB3_OWNED

    cfg = load_config("hover_sb3", ["ppo.passthrough={stats_window_size: 7}"])
    assert ppo_arguments(cfg.ppo, PPO.__init__, SB3_OWNED)["stats_window_size"] == 7
    for bad, match in (
        ("{gamma: 0.9}", "passthrough.gamma: a checked key; set it as ppo.gamma"),
        ("{env: 1}", "passthrough.env: not an argument"),
        ("{no_such_arg: 1}", "passthrough.no_such_arg: not an argument"),
    ):
        cfg = load_config("hover_sb3", [f"ppo.passthrough={bad}"])
        with pytest.raises(ValueError, match=match):
            ppo_arguments(cfg.ppo, PPO.__init__, SB3_OWNED)


def test_robust_config_randomises_the_whole_sim_to_real_loop():
    import jax
    import numpy as np

    from quadjax.training.config import make_env

    env = make_env(load_config("hover_robust_brax"))
    assert env.config.plant.action_mode == "attitude" and env.params.motor_tau_down is not None
    # 18 + 4 (last action) + 16 x 4 (history) + 3 (integral) + 3 (accelerometer) + 1 (charge)
    assert env.observation_size == 93
    _, s = env.reset_batch(jax.random.PRNGKey(0), 1000)
    for values, lo, hi in (
        (s.plant.actuator.latency, 0.0, 0.03),
        (s.plant.actuator.noise, 0.0, 5.0),
        (s.plant.actuator.charge, 0.2, 1.0),
        (s.params.mass / env.params.mass, 0.8, 1.2),
        (s.params.motor_tau / env.params.motor_tau, 0.8, 1.2),
    ):
        v = np.asarray(values)
        assert v.min() >= lo - 1e-6 and v.max() <= hi + 1e-6
        assert v.max() - v.min() > 0.9 * (hi - lo)  # spread over the whole range
