"""Smoke test of the benchmark (dualslip_ros.tools.bench.node): both halves run briefly and report numbers.

Benchmarks are not timed tests: nothing here asserts a performance target, only that every measurement
comes back, with the keys the ``bench`` command prints, as a finite number.
"""

from __future__ import annotations

import math

import pytest

from dualslip_ros.tools.bench.estimator import run_estimator_benchmark
from dualslip_ros.tools.bench.figures import TARGETS, format_targets, summary
from dualslip_ros.tools.bench.node import COMPARED, format_comparison, main, run_node_benchmark

from conftest import test_domain

ROS_DOMAIN_ID = test_domain(57)  # this module's own DDS domain (conftest's 30-60 test band)

ESTIMATOR_KEYS = (
    "library_load_s",
    "sample_cost_mean_us",
    "sample_cost_p99_us",
    "step_cost_mean_us",
    "step_cost_max_us",
    "actuation_cost_mean_us",
    "estimator_cpu_share_pct",
)
# Measured in any run that reaches the node; the actuation keys need a locked estimator and may be NaN here.
NODE_KEYS = (
    "node_first_diagnostics_s",
    "feeder_rate_achieved_hz",
    "feeder_cpu_share_pct",
    "samples_sent_per_stream",
    "node_received_com",
    "node_cpu_share_pct",
    "intents_received",
    "intent_latency_mean_ms",
    "intent_latency_p99_ms",
    "node_diag_callback_mean_us",
    "node_callback_mean_us",
    "node_callback_p99_us",
    "node_step_callback_mean_us",
    "intent_node_latency_mean_ms",
    "intent_node_latency_max_ms",
    "intent_transport_in_mean_ms",
)


def test_summary_is_mean_p99_max() -> None:
    mean, p99, worst = summary([1.0] * 99 + [101.0])
    assert mean == pytest.approx(2.0) and worst == 101.0 and 1.0 < p99 < 101.0
    assert all(math.isnan(v) for v in summary([]))


def test_targets_are_each_stated_with_the_value_and_whether_met() -> None:
    results = {t.key: t.limit for t in TARGETS}  # exactly at every limit: all met
    results.update(actuation_lag_first_tenth_ms=0.5, actuation_lag_last_tenth_ms=1.5)
    lines = format_targets(results).splitlines()[2:]
    assert len(lines) == len(TARGETS) and all(line.startswith("MET ") for line in lines), lines
    results["node_cpu_share_pct"] = 21.0
    del results["intent_node_latency_max_ms"]  # not measured: not met
    text = format_targets(results)
    assert "NOT MET  node CPU" in text and "21.000 <= 20" in text
    assert "NOT MET  intent within 5 ms, node side" in text and "n/a" in text


@pytest.mark.slow
def test_estimator_benchmark_reports_finite_costs() -> None:
    result = run_estimator_benchmark(steps=3, rate_hz=1000.0)
    assert all(isinstance(v, float) for v in result.values()), result
    for key in ESTIMATOR_KEYS:
        assert math.isfinite(result[key]) and result[key] >= 0.0, (key, result[key])
    assert result["steps_completed"] >= 1.0
    assert result["step_cost_mean_us"] >= result["sample_cost_mean_us"]  # a step's work is in those calls


@pytest.mark.slow
def test_node_benchmark_reports_finite_numbers() -> None:
    result = run_node_benchmark(
        duration_s=4.0, rate_hz=1000.0, domain_id=ROS_DOMAIN_ID, warmup_s=0.5, callback_seconds=1.5
    )
    assert all(isinstance(v, float) for v in result.values()), result
    for key in NODE_KEYS:
        assert math.isfinite(result[key]), (key, result)
    assert result["samples_sent_per_stream"] >= 1500.0
    assert 0.0 < result["node_received_com"] <= result["samples_sent_per_stream"]
    assert result["intents_received"] >= 1.0


def test_comparison_shows_every_run_of_both_trees(tmp_path: pytest.TempPathFactory) -> None:
    ours = [dict.fromkeys(COMPARED, 1.0), dict.fromkeys(COMPARED, 2.0)]
    theirs = [dict.fromkeys(COMPARED, 30.0), {}]  # a figure the other tree did not measure: nan
    text = format_comparison(tmp_path, ours, theirs).splitlines()
    rows = {line.split()[0]: line for line in text[3:]}
    assert set(rows) == set(COMPARED)
    assert all("1 / 2" in r and "30 / nan" in r for r in rows.values())


def test_against_refuses_what_is_not_a_source_tree(
    tmp_path: pytest.TempPathFactory, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["--against", str(tmp_path)])
    assert stop.value.code == 2
    assert "not a source tree of this package" in capsys.readouterr().err
