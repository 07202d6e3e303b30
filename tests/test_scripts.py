"""Every command-line script under benchmarks/ and train/ answers ``--help``."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted(
    p
    for d in ("benchmarks", "train")
    for p in (ROOT / d).glob("*.py")
    if not p.name.startswith("_")
)
# Scripts that name Brax may import it (make test-newest leaves them out).
PARAMS = [
    pytest.param(p, marks=pytest.mark.brax) if "brax" in p.read_text() else p for p in SCRIPTS
]


@pytest.mark.parametrize("script", PARAMS, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_script_help(script):
    res = subprocess.run(
        [sys.executable, str(script), "--help"], capture_output=True, text=True, timeout=120
    )
    assert res.returncode == 0, res.stderr[-2000:]
    assert "usage:" in res.stdout


def test_the_robust_benchmark_holds_each_quantity_at_each_end_of_the_shipped_ranges():
    # bench_robust.py reads a run's sectioned task options (plant.actuator, ...).
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import bench_robust
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    from quadjax.training.config import load_config

    options = load_config("hover_robust_brax").env.options
    ranges = {"mass": [0.8, 1.2], "inertia": [0.8, 1.2], "motor_tau": [0.8, 1.2]}
    rows = {label: (opts, rand) for label, opts, rand in bench_robust.conditions(options, ranges)}
    assert list(rows)[:2] == ["randomised", "nominal loop"] and len(rows) == 14
    nominal = rows["nominal loop"][0]["plant"]
    assert nominal["actuator"]["latency"] == [0.0, 0.0]
    assert nominal["actuator"]["motor_noise"] == 0.0
    assert nominal["powertrain"]["battery"]["charge"] == [1.0, 1.0]
    assert rows["nominal loop"][1] is None
    assert rows["latency 30 ms"][0]["plant"]["actuator"]["latency"] == [0.03, 0.03]
    assert rows["charge 20 %"][0]["plant"]["powertrain"]["battery"]["charge"] == [0.2, 0.2]
    assert rows["mass x1.2"][1]["mass"] == [1.2, 1.2]
    assert options["plant"]["actuator"]["latency"] == [0.0, 0.03]  # the run's own untouched
