"""Property-based fuzzing of the LCP solver and its callers (issue 15), bounded for CI.

The properties and strategies live in ``benchmarks/fuzz.py`` (which runs 10 000+
examples with counts by outcome): no crash, no NaN in any output, a ValueError or
TypeError naming the argument for malformed input, a status for a numerical failure,
and no false CONVERGED.
"""

import importlib.util
import sys
from pathlib import Path

import pytest

pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "fuzz.py"


def _load():
    spec = importlib.util.spec_from_file_location("_benchmark_fuzz", _SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


fuzz = _load()

_CI = dict(deadline=None, derandomize=True, database=None, suppress_health_check=list(HealthCheck))


def _good(outcome: str) -> None:
    assert not outcome.startswith("FAIL"), outcome


@settings(max_examples=150, **_CI)
@given(st.data())
def test_fuzz_solve(data):
    _good(fuzz.check_solve(data))


@settings(max_examples=120, **_CI)
@given(st.data())
def test_fuzz_solve_batch(data):
    _good(fuzz.check_solve_batch(data))


@settings(max_examples=100, **_CI)
@given(st.data())
def test_fuzz_factored_lcp(data):
    _good(fuzz.check_factored(data))


@settings(max_examples=100, **_CI)
@given(st.data())
def test_fuzz_time_varying_lcp_evaluate(data):
    _good(fuzz.check_tvlcp(data))


@settings(max_examples=60, **_CI)
@given(st.data())
def test_fuzz_controller_update(data):
    _good(fuzz.check_controller(data))


def test_outcomes_are_counted():
    """The benchmark's runner counts outcomes without raising."""
    c = fuzz.run_target("solve", 30)
    assert sum(c.values()) == 30
    assert all(isinstance(k, str) for k in c)
