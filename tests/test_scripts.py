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
