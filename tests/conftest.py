"""Shared fixtures: the nominal trim and the generated model functions."""

from __future__ import annotations

import matplotlib
import pytest

matplotlib.use("Agg")   # examples and plots run headless


@pytest.fixture(scope="session")
def nominal_trim():
    from ahvctl.blocks.trim import trim
    return trim()


@pytest.fixture(scope="session")
def cm():
    from ahvctl.model.codegen import compiled
    return compiled()
