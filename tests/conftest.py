"""How the tests are shared between pytest-xdist workers (``python -m pytest -n 2 --dist loadgroup``).

Every test file runs on one worker, so its module fixtures (a trained DDPG run, an Xvfb server)
are built once. The tests that start an embedded Ray are marked ``xdist_group("ray")`` and run on
one worker, one after another: each Ray starts a worker per core, and two at once would share the
cores twice over.
"""

from __future__ import annotations

import pytest


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Give each test without an ``xdist_group`` the group of its file."""
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))
