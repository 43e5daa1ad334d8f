"""Fixtures of the ES tests; the small test environments are in :mod:`es_test_envs`."""

from __future__ import annotations

import pytest
from es_test_envs import StepCounter  # importing it registers the es_bench_test/* envs


@pytest.fixture
def step_counter():
    StepCounter.steps = 0
    return StepCounter
