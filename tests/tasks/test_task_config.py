"""The task config's sections and the top-level short form of their options."""

import dataclasses

import jax.numpy as jnp
import pytest

from quadjax.plant.config import PlantConfig
from quadjax.schema import ConfigError
from quadjax.tasks.config import SECTIONS, TaskConfig, traced_config
from quadjax.tasks.hover import HoverConfig
from quadjax.tasks.reach import ReachConfig
from quadjax.tasks.track import TrackConfig


def test_short_form_and_sections_build_the_same_config():
    short = HoverConfig.from_dict({"control_dt": 0.02, "w_pos": 1.0, "target": [0, 0, 1]})
    nested = HoverConfig.from_dict(
        {"plant": {"control_dt": 0.02}, "reward": {"w_pos": 1.0}, "target": [0, 0, 1]}
    )
    assert short == nested and hash(short) == hash(nested)
    assert short.plant.control_dt == 0.02 and short.control_dt == 0.02
    assert short.episode_steps == 250 and short.reward.w_pos == 1.0
    mixed = HoverConfig.from_dict(
        {"plant": {"control_dt": 0.02}, "w_pos": 1.0, "target": [0, 0, 1]}
    )
    assert mixed == short


def test_every_section_option_has_one_home():
    owner = TaskConfig.section_of()
    names = [f.name for base in SECTIONS.values() for f in dataclasses.fields(base)]
    assert len(names) == len(set(names)) == len(owner)
    top = {f.name for f in dataclasses.fields(TaskConfig)}
    for cls in (HoverConfig, TrackConfig, ReachConfig):
        own = {f.name for f in dataclasses.fields(cls)} - top
        assert not own & set(owner), f"{cls.__name__}: an option named like a section's"
        assert set(cls().flat()) == (own | top | set(owner)) - set(SECTIONS)


def test_messages_name_the_key_as_given():
    with pytest.raises(ConfigError, match=r"^env.options.crash_penalty: must be finite"):
        HoverConfig.from_dict({"crash_penalty": float("nan")}, "env.options")
    with pytest.raises(ConfigError, match=r"^env.options.reward.w_pos: must be >= 0"):
        HoverConfig.from_dict({"reward": {"w_pos": -1.0}}, "env.options")
    with pytest.raises(ValueError, match=r"plant: \['control_dt'\] given in the section and"):
        HoverConfig.from_dict({"plant": {"control_dt": 0.02}, "control_dt": 0.01})
    with pytest.raises(ConfigError, match="bogus: unknown key"):
        HoverConfig.from_dict({"bogus": 1})
    with pytest.raises(ConfigError, match="plant: expected a mapping of PlantConfig options"):
        HoverConfig.from_dict({"plant": None})


def test_a_task_keeps_its_own_section_defaults():
    track = TrackConfig.from_dict({"initial": {"pos_range": 0.1}})
    assert track.initial.pos_range == 0.1 and track.initial.max_tilt_deg == 10.0
    assert ReachConfig().initial.vel_range == 0.3 and HoverConfig().initial.vel_range == 1.0
    # the rule between the task's own options and a section's
    with pytest.raises(ConfigError, match="max_pos_error: must exceed"):
        ReachConfig.from_dict({"goal_range": 1.0, "pos_range": 0.5})


def test_replace_validates_and_keeps_the_rest():
    cfg = HoverConfig.from_dict({"w_tilt": 0.5, "actuator": {"latency": [0.0, 0.02]}})
    new = cfg.replace(action_mode="ctbr", w_pos=1.0, plant={"substeps": 4})
    assert new.plant.action_mode == "ctbr" and new.plant.substeps == 4
    assert new.plant.actuator == cfg.plant.actuator and new.reward.w_tilt == 0.5
    assert new.reward.w_pos == 1.0 and cfg.reward.w_pos == 2.0
    with pytest.raises(ValueError, match="thrust_range"):
        cfg.replace(thrust_range=2.0)
    with pytest.raises(ValueError, match="pwm"):
        cfg.replace(action_mode="pwm")  # a rule between the plant's options


def test_traced_config_puts_arrays_in_every_section():
    cfg = HoverConfig()
    view = traced_config(cfg, {"w_pos": jnp.float32(3.0), "pos_range": jnp.float32(0.25)})
    assert float(view.reward.w_pos) == 3.0 and float(view.initial.pos_range) == 0.25
    assert view.plant is not cfg.plant and view.plant.control_dt == cfg.plant.control_dt
    assert type(view.plant) is PlantConfig and cfg.reward.w_pos == 2.0


def test_the_sections_table_in_the_docs_matches_the_code():
    from pathlib import Path

    text = (Path(__file__).parents[2] / "docs" / "environments.md").read_text()
    for name, base in SECTIONS.items():
        row = next(line for line in text.splitlines() if line.startswith(f"| `{name}` | "))
        documented = row.split(" | ")[1].strip(" |").replace("`", "").split(", ")
        assert documented == [f.name for f in dataclasses.fields(base)], name
