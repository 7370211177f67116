"""pytest's hooks and fixtures; the helpers the tests import are in tests/helpers.py."""

from __future__ import annotations

import subprocess

import pytest


@pytest.fixture
def reap():
    """Whatever a test started is stopped by PID at the end, pass or fail."""
    started: list[subprocess.Popen] = []
    yield started
    for proc in started:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--fault-report",
        metavar="PATH",
        help="tests/test_faults.py also writes its latency report (JSON) here; tests/reliability_doc.py reads it",
    )
