"""The real quick suite: deterministic, and equal on the local pool and on Ray."""

from __future__ import annotations

import pytest

from spectrl_dsl.suite import quick_suite, run_suite


@pytest.fixture(scope="module")
def local_results():
    return run_suite(quick_suite(), backend="local", workers=2)


@pytest.mark.slow
def test_quick_suite_runs_and_trains(local_results):
    assert [r.error for r in local_results] == [None] * len(local_results)
    first = local_results[0]
    assert first.job.benchmark == "reach_init"
    assert first.train_total == 6 and first.train_success >= 1
    assert first.artifact is not None and len(first.artifact) > 1000
    assert all(o.train for o in first.instances[:6])


@pytest.mark.slow
def test_quick_suite_is_deterministic_in_process(local_results):
    again = run_suite(quick_suite()[:1], backend="local", workers=1)
    assert again[0].outcome() == local_results[0].outcome()
    assert again[0].artifact == local_results[0].artifact


@pytest.mark.slow
def test_ray_backend_equals_local(local_results, monkeypatch):
    ray = pytest.importorskip("ray")
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    assert not ray.is_initialized()
    on_ray = run_suite(quick_suite(), backend="ray", workers=2)
    assert not ray.is_initialized()  # the suite shut down the Ray it started
    assert [r.outcome() for r in on_ray] == [r.outcome() for r in local_results]
    assert [r.artifact for r in on_ray] == [r.artifact for r in local_results]
