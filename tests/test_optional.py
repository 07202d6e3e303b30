"""quadjax.optional: a missing framework names its extra; Brax imports without noise."""

import subprocess
import sys

import pytest

from quadjax.optional import EXTRAS, MissingExtraError, require

ADAPTERS = [
    ("quadjax.envs.gymnax_env", "gymnax", "gymnax"),
    ("quadjax.envs.gym_env", "gymnasium", "gymnasium"),
    ("quadjax.envs.sb3_env", "stable_baselines3", "sb3"),
    ("quadjax.envs.brax_env", "brax", "brax"),
]


def test_an_adapter_without_its_framework_names_the_extra():
    # One child process per adapter, where its framework cannot be imported (None in
    # sys.modules); the four run at once.
    procs = []
    for adapter, module, _ in ADAPTERS:
        code = (
            f"import sys; sys.modules[{module!r}] = None\n"
            "from quadjax.optional import MissingExtraError\n"
            f"try:\n    import {adapter}\n"
            "except MissingExtraError as e:\n    print('MISSING', e)\n"
        )
        procs.append(
            subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
        )  # fmt: skip
    for (adapter, module, extra), proc in zip(ADAPTERS, procs, strict=True):
        out, err = proc.communicate(timeout=300)
        assert f"MISSING {adapter} needs {module!r}" in out, out + err[-2000:]
        assert f"pip install 'quadjax[{extra}]'" in out
        assert EXTRAS[module] == extra


def test_require_returns_the_module_and_keeps_other_import_errors(monkeypatch):
    import json

    assert require("json") is json
    monkeypatch.setitem(sys.modules, "tqdm", None)
    monkeypatch.setitem(sys.modules, "tqdm.auto", None)  # imported by an earlier test
    with pytest.raises(MissingExtraError, match=r"training logs needs 'tqdm'.*quadjax\[brax\]"):
        require("tqdm.auto", "training logs")
    assert issubclass(MissingExtraError, ModuleNotFoundError)


@pytest.mark.brax
def test_brax_imports_without_the_warp_lines():
    code = "from quadjax.optional import require\nrequire('brax.envs')\nprint('AFTER')\n"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "warp" not in out.stdout and out.stdout.strip() == "AFTER", out.stdout


def test_the_quiet_import_drops_only_the_known_lines(tmp_path, monkeypatch, capsys):
    from quadjax.optional import _import_quietly

    (tmp_path / "noisy_pkg.py").write_text(
        "print('Failed to import warp: none here')\nprint('a line of its own')\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    _import_quietly("noisy_pkg")
    assert capsys.readouterr().out == "a line of its own\n"
