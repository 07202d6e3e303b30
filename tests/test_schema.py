"""The one configuration schema: JSON Schema export, and the shipped files against it."""

import json

import jsonschema
import pytest

from quadjax.cli import schema_main as main
from quadjax.resources import list_configs, read_config
from quadjax.schema import ConfigError
from quadjax.schema_export import json_schemas


@pytest.fixture(scope="module")
def schemas():
    return json_schemas()


def test_every_shipped_file_validates_against_its_exported_schema(schemas):
    for kind, name in (("params", "params"), ("randomization", "randomization")):
        for preset in list_configs(kind):
            data, _ = read_config(kind, preset)
            jsonschema.validate(data, schemas[f"{name}.schema.json"])
    for config in list_configs("train"):
        data, _ = read_config("train", config)
        jsonschema.validate(data, schemas["train.schema.json"])
        task = data.get("task", "hover")
        jsonschema.validate(data["env"].get("options", {}), schemas[f"task-{task}.schema.json"])


def test_exported_schema_refuses_what_the_loader_refuses(schemas):
    train = jsonschema.Draft202012Validator(schemas["train.schema.json"])
    data, _ = read_config("train", "hover_brax")
    assert train.is_valid(data)
    bad = json.loads(json.dumps(data))
    bad["ppo"]["learning_rate"] = -1.0
    assert not train.is_valid(bad)
    assert not train.is_valid({**data, "bogus": 1})
    assert not train.is_valid({**data, "trainer": "rllib"})
    params = jsonschema.Draft202012Validator(schemas["params.schema.json"])
    preset, _ = read_config("params", "crazyflie_x")
    assert params.is_valid(preset)
    assert not params.is_valid({**preset, "mass": 0.0})
    assert not params.is_valid({**preset, "frame": "y"})


def test_schema_cli_writes_every_file(tmp_path, capsys):
    assert main(["--out", str(tmp_path / "schema")]) == 0
    written = sorted(p.name for p in (tmp_path / "schema").iterdir())
    assert written == sorted(json_schemas())
    train = json.loads((tmp_path / "schema" / "train.schema.json").read_text())
    assert {"brax", "sb3"} <= set(json.dumps(train["discriminator"]["mapping"]).split('"'))


def test_config_error_is_a_value_error_naming_every_bad_key():
    from quadjax.tasks.hover import HoverConfig

    with pytest.raises(ConfigError) as info:
        HoverConfig.from_dict({"w_pos": -1.0, "target": [0, 0], "bogus": 1}, "env.options")
    text = str(info.value)
    assert isinstance(info.value, ValueError)
    for part in (
        "env.options.w_pos: must be >= 0",
        "env.options.target[2]: required",
        "env.options.bogus: unknown key",
    ):
        assert part in text, text
