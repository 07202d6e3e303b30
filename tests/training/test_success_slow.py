"""The success criteria at full size (minutes each): run with ``make test-all``."""

from pathlib import Path

import pytest

from quadjax.training.brax_ppo import train_brax
from quadjax.training.config import load_config
from quadjax.training.report import evaluate_run

pytestmark = pytest.mark.brax

CONFIGS = Path(__file__).parents[2] / "configs" / "train"


@pytest.mark.slow
def test_hover_brax_config_reaches_95_percent_success(tmp_path):
    cfg = load_config(CONFIGS / "hover_brax.yaml")
    train_brax(cfg, tmp_path / "run", show_progress=False)
    report = evaluate_run(tmp_path / "run", episodes=1000, plots=False, gif=False)
    assert report["success_rate"] >= 0.95, report
    assert report["final_pos_error_median_m"] <= 0.01, report
