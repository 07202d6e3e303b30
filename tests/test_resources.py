import pytest

import quadjax as qj
from quadjax import resources
from quadjax.resources import ConfigNotFoundError, find_config, list_configs
from quadjax.training.config import load_config


def test_shipped_configs_are_package_data():
    assert list_configs("train") == [
        "hover_apg",
        "hover_brax",
        "hover_ctbr_brax",
        "hover_dr_brax",
        "hover_robust_apg",
        "hover_robust_brax",
        "hover_rotors_brax",
        "hover_sb3",
        "hover_wind_brax",
        "track_apg",
        "track_brax",
        "track_ctbr_brax",
        "track_rotors_brax",
        "track_sb3",
    ]
    assert {"default", "corners"} <= set(list_configs("randomization"))
    assert "quadjax" in str(find_config("params", "crazyflie_x"))


def test_unknown_names_list_the_available_ones(tmp_path):
    with pytest.raises(ValueError, match=r"unknown training config 'hover'.*hover_brax"):
        load_config("hover")
    with pytest.raises(FileNotFoundError, match="unknown preset"):
        qj.load_params("no_such_drone")  # ConfigNotFoundError is both error types
    with pytest.raises(ConfigNotFoundError, match="is a folder"):
        load_config(tmp_path)
    with pytest.raises(ConfigNotFoundError, match="no such file"):
        load_config(tmp_path / "missing.yaml")
    with pytest.raises(ValueError, match="kind"):
        list_configs("weights")
    (tmp_path / "latin1.yaml").write_bytes(b"mass: \xe9\n")
    with pytest.raises(ValueError, match="latin1.yaml.*UTF-8"):
        qj.load_params(tmp_path / "latin1.yaml")


def test_config_dir_adds_and_overrides_names(tmp_path, monkeypatch):
    (tmp_path / "params").mkdir()
    text = find_config("params", "crazyflie_x").read_text(encoding="utf-8")
    (tmp_path / "params" / "my_drone.yaml").write_text(text.replace("0.03", "0.031", 1))
    monkeypatch.setenv("QUADJAX_CONFIG_DIR", str(tmp_path))
    assert "my_drone" in qj.list_presets() and "quad450_x" in qj.list_presets()
    assert qj.load_params("my_drone").num_rotors == 4
    (tmp_path / "params" / "quad450_x.yaml").write_text(text)  # shadows the shipped one
    assert float(qj.load_params("quad450_x").mass) == pytest.approx(
        float(qj.load_params("crazyflie_x").mass)
    )


def test_missing_package_data_is_named(monkeypatch, tmp_path):
    monkeypatch.setattr(resources.resources, "files", lambda pkg: tmp_path / "broken" / pkg)
    with pytest.raises(ConfigNotFoundError, match=r"package data is missing.*configs/params"):
        qj.list_presets()


def test_yaml_bombs_and_deep_files_are_refused_quickly_and_errors_echo_little():
    from quadjax.resources import load_yaml
    from quadjax.training.config import load_config

    lol = '"lol", ' * 8 + '"lol"'
    lines = [f"a: &a [{lol}]"]
    for prev, name in zip("abcdefgh", "bcdefghi", strict=True):
        lines.append(f"{name}: &{name} [" + ", ".join([f"*{prev}"] * 9) + "]")
    with pytest.raises(ValueError, match="more than 64 aliases"):
        load_yaml("\n".join(lines))
    with pytest.raises(ValueError, match="nested deeper than 64 levels"):
        load_yaml("a: " + "[" * 50_000 + "]" * 50_000)
    assert load_yaml("a: &x [1, 2]\nb: *x") == {"a": [1, 2], "b": [1, 2]}
    with pytest.raises(ValueError) as info:
        load_config("hover_brax", ["env.options.w_pos=" + "x" * 100_000])
    assert len(str(info.value)) < 400 and "..." in str(info.value)


def test_a_preset_link_loop_is_not_listed(tmp_path, monkeypatch):
    from quadjax.resources import list_configs

    (tmp_path / "params").mkdir()
    loop = tmp_path / "params" / "loop.yaml"
    loop.symlink_to(loop)
    monkeypatch.setenv("QUADJAX_CONFIG_DIR", str(tmp_path))
    assert "loop" not in list_configs("params") and "crazyflie_x" in list_configs("params")
