import json

import pytest

from quadjax import demo


def test_demo_writes_plot_and_summary(tmp_path, capsys):
    out = tmp_path / "run"
    assert demo.main(["--drones", "8", "--seconds", "3", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["all_finite"] and summary["final_position_error_m"]["max"] < 0.05
    assert (out / "trajectories.png").stat().st_size > 10_000
    assert "trajectories.png" in capsys.readouterr().out


def test_demo_never_overwrites_a_run_folder(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "keep.txt").write_text("precious")
    with pytest.raises(SystemExit, match="already exists"):
        demo.main(["--drones", "2", "--out", str(out)])
    assert (out / "keep.txt").read_text() == "precious"
