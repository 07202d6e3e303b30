"""The code blocks of README.md and docs/ run as tests (pytest-markdown-docs).

The two that train or plan for half a minute each are marked ``slow`` (``make test-all``).
"""

import pytest

SLOW_DOC_BLOCKS = (
    "docs/control.md::[CodeFence#1]",  # iLQR and MPC compiled: ~40 s
    "docs/environments.md::[CodeFence#3]",  # Brax and SB3 PPO, tiny budgets: ~30 s
)


def pytest_collection_modifyitems(config, items):
    """Mark the long documentation blocks slow."""
    for item in items:
        if item.nodeid.startswith(SLOW_DOC_BLOCKS):
            item.add_marker(pytest.mark.slow)
