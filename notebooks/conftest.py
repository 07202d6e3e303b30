"""The two notebooks that train and run MPC take 40-50 s each: `make test-all` runs them.

Their features have fast tests of their own under tests/; `make test` runs the other
notebooks.
"""

import pytest

SLOW_NOTEBOOKS = ("02_training.ipynb", "04_optimal_control.ipynb")


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items):
    for item in items:
        if item.path.name in SLOW_NOTEBOOKS:
            item.add_marker(pytest.mark.slow)
