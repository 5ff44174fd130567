"""Shared fixtures of the Python tests.

Tests that need the BROAD data use the ``broad_dir`` fixture: they are skipped
(with the reason) when ``OTOLITH_BROAD`` is unset, and FAIL when it is set but
does not point at a BROAD folder with data, so that CI cannot pass by silently
not finding the data.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

BROAD_ENV = "OTOLITH_BROAD"


@pytest.fixture(scope="session")
def broad_dir() -> Path:
    value = os.environ.get(BROAD_ENV)
    if not value:
        pytest.skip(f"{BROAD_ENV} is not set (point it at the BROAD data folder, e.g. ../shared/broad)")
    path = Path(value)
    if not path.is_dir():
        pytest.fail(f"{BROAD_ENV}={value}: folder does not exist")
    if not (path / "trials.json").is_file():
        pytest.fail(f"{BROAD_ENV}={value}: no trials.json in this folder")
    from otolith.broad import list_trials

    available, _ = list_trials(path)
    if not available:
        pytest.fail(f"{BROAD_ENV}={value}: trials.json lists no trial with a data file here")
    return path
