"""forcelab tune on a tiny problem: at least as good as the defaults, reproducible with a seed."""

from __future__ import annotations

import tomllib

import polars as pl
import pytest

from analysis.pipeline import compute_metrics
from trials.batch import run_batch
from trials.spec import SpecError, parse
from forcelab.tune import PENALTY_N, Problem, check, fragment, gains_at, objective, spec_text, tune

# one trial a candidate, at the end-to-end tests' fast approach: seconds, not minutes
TINY = Problem("impedance_inner", ("kd_compliant",), clearances_mm=(1.0,), misalignments_mm=(-4.0,),
               speed_mps=0.05, time_limit_s=3.0)


def test_objective_as_stated():
    rows = [{"success": True, "peak_contact_force_n": 4.0, "insertion_time_s": 1.0},
            {"success": True, "peak_contact_force_n": 2.0, "insertion_time_s": 5.0},   # too slow
            {"success": False, "peak_contact_force_n": 1.0, "insertion_time_s": None},
            {"success": True, "peak_contact_force_n": 6.0, "insertion_time_s": 2.0}]
    assert objective(rows, 3.0) == pytest.approx((4.0 + PENALTY_N + PENALTY_N + 6.0) / 4)
    assert objective([], 3.0) == PENALTY_N


def test_gains_scale_whole_triples():
    assert gains_at(TINY, [0.0]) == {"kd_compliant": [600.0, 600.0, 3.0]}
    assert gains_at(TINY, [1.0]) == {"kd_compliant": [6000.0, 6000.0, 30.0]}
    assert gains_at(Problem("hybrid_pf"), [0.0, -1.0]) == {"kpf": 1500.0, "kvf": [1.0, 12.0, 12.0]}
    with pytest.raises(SpecError):
        check(Problem("hybrid_pf", ("nope",)))
    with pytest.raises(SpecError):
        check(Problem("nope"))


def test_tune_tiny_problem(tmp_path):
    # the seeded initial population alone (maxiter 0): five candidates, the defaults among them
    first = tune(TINY, tmp_path / "a", popsize=1, maxiter=0, seed=3)
    assert first.default_objective < PENALTY_N  # the defaults insert this peg
    assert first.evaluations >= 2
    # the numbers it reports are the objective of its gains, run afresh and measured from the logs
    assert first.history[0] == ([0.0], first.default_objective)  # the defaults were evaluated first
    for gains, reported in ((first.gains, first.objective), ({}, first.default_objective)):
        rundir = tmp_path / f"check-{len(gains)}"
        run_batch(parse(spec_text(TINY, gains), "check"), rundir, workers=1, recordings=False)
        assert objective(compute_metrics(rundir).to_dicts(), TINY.time_limit_s) == reported
    assert first.objective == min(value for _, value in first.history)
    second = tune(TINY, tmp_path / "b", popsize=1, maxiter=0, seed=3)
    assert second.gains == first.gains and second.objective == first.objective
    assert second.history == first.history
    text = fragment(TINY, first)
    spec = parse(text, "tuned")  # what `forcelab run` accepts: the paper's gains against the tuned
    assert spec.gain_sets == {"tuned": {"impedance_inner": first.gains}}
    assert tomllib.loads(text)["gain_sets"]["tuned"]["impedance_inner"]["kd_compliant"] == first.gains["kd_compliant"]
    params = spec.validate()
    assert {p.gain_set for p in params} == {"default", "tuned"}
    assert all(p.gains == (first.gains if p.gain_set == "tuned" else {}) for p in params)


def test_a_candidate_predicted_unstable_is_not_run_and_never_returned(monkeypatch, tmp_path):
    """Md scaled 0.1-10x on impedance_inner: the analysis puts both ends outside the stable region
    (0.1x: -1.6 on the peg along the wall; 3x and more: negative on the plate). Those candidates
    score the penalty without a trial; the others run; the result is predicted stable."""
    import forcelab.tune as T

    problem = Problem("impedance_inner", ("md",), clearances_mm=(1.0,), misalignments_mm=(-4.0,))
    assert T.predicted_margin(problem, T.gains_at(problem, [-1.0]))[0] < 0
    assert T.predicted_margin(problem, T.gains_at(problem, [0.0]))[0] > 0
    ran = []
    monkeypatch.setattr(T, "run_batch", lambda spec, rundir, **kw: ran.append(spec.defaults))
    monkeypatch.setattr("analysis.pipeline.compute_metrics", lambda rundir: pl.DataFrame(
        [{"success": True, "peak_contact_force_n": 5.0, "insertion_time_s": 1.0}]))
    result = T.tune(problem, tmp_path, popsize=3, maxiter=1, seed=0)
    assert result.unstable, "the search met no candidate predicted unstable: the test tests nothing"
    assert len(ran) == result.evaluations - len(result.unstable)
    for x, value in result.history:
        stable = T.predicted_margin(problem, T.gains_at(problem, x))[0] > 0
        assert (value == PENALTY_N) == (not stable) and (x in result.unstable) == (not stable)
    assert T.predicted_margin(problem, result.gains)[0] > 0
