"""The documentation builds strictly (broken API references or links fail), and the
README stays a newcomer's page."""

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_docs_build_strictly(tmp_path):
    mkdocs = shutil.which("mkdocs", path=str(Path(sys.executable).parent))
    assert mkdocs, "mkdocs is a dev dependency"
    res = subprocess.run(
        [mkdocs, "build", "--strict", "--site-dir", str(tmp_path / "site")],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr[-3000:]
    api = (tmp_path / "site" / "api" / "index.html").read_text()
    for name in ("QuadjaxGymnaxEnv", "StepResult", "load_params", "find_config"):
        assert name in api, name


def test_readme_is_short_and_links_resolve():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    for target in ("docs/index.md", "docs/installing.md", "CHANGELOG.md", "train/README.md",
                   "docs/img/quadjax.png"):  # fmt: skip
        assert f"]({target})" in text and (ROOT / target).exists(), target
