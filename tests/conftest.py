"""Fixtures shared by the test modules (the helpers themselves are in ``helpers``), and the split of
the machine's cores between pytest-xdist's workers.

``pyproject.toml`` runs the tests in ``-n auto`` worker processes (one per core, at most
``MAX_WORKERS``), a module to a worker (``--dist loadscope``: the module-scoped runs, such as
test_stomp's whole scene, are made once).  Each worker gets its share of the cores as Numba threads
($SNOWSIM_THREADS, read when snowsim is imported below), so the workers do not oversubscribe the
machine: on 2 cores two one-thread workers ran the suite in 0.78x the time of one two-thread process
(2026-12-22), as most tests are too small for the threads to scale.  A test that needs a thread count
sets it itself (test_regression: 2).
"""

import os

MAX_WORKERS = 4
"""-n auto's ceiling: each worker loads every cached kernel again (a few seconds, ~0.5 GB)."""

if os.environ.get("PYTEST_XDIST_WORKER") and "SNOWSIM_THREADS" not in os.environ:
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    os.environ["SNOWSIM_THREADS"] = str(max(1, (os.cpu_count() or 1) // workers))

import pytest  # noqa: E402
from helpers import scene  # noqa: E402 - imports snowsim, which reads SNOWSIM_THREADS


def pytest_xdist_auto_num_workers(config):
    return max(1, min(os.cpu_count() or 1, MAX_WORKERS))


@pytest.fixture
def make_scene():
    return scene
