"""Smoke tests of the experiments package: quick runs of the cheap experiments into a tmp folder."""

from __future__ import annotations

import io
import json
import math
import os
import re

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from rcs_planner.tools.experiments import budget_study, common, main, runner  # noqa: E402
from rcs_planner.tools.experiments.common import Progress, best_reduction, pareto_front  # noqa: E402


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """A quick run of two experiments (their plan sweeps, figures and RESULTS.md): the tests using it are slow."""
    out = tmp_path_factory.mktemp("experiments")
    status = main(["--out", str(out), "--quick", "--only", "sensitivity_map", "car_vs_train"])
    return out, status


def _headline(out, name):
    return json.loads((out / "results" / f"{name}.json").read_text())


@pytest.mark.slow
def test_main_writes_figures_tables_and_results(quick_run):
    out, status = quick_run
    assert status == 0
    for name in ("sensitivity_map.png", "car_vs_train.png"):
        path = out / "figures" / name
        assert path.is_file() and path.stat().st_size > 10_000
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for name in ("sensitivity_map", "car_vs_train"):
        for ext in ("csv", "md", "json"):
            assert (out / "results" / f"{name}.{ext}").is_file()
    text = (out / "RESULTS.md").read_text()
    assert "](figures/sensitivity_map.png)" in text
    assert "](figures/car_vs_train.png)" in text
    assert "Quick run" in text
    assert not re.search(r"\bnan\b", text, re.IGNORECASE)


@pytest.mark.slow
def test_sensitivity_map_numbers(quick_run):
    out, _ = quick_run
    h = _headline(out, "sensitivity_map")
    assert h["quick"] is True
    # S_g through the core equals the closed form -(y_a - y_o) t / d
    assert h["closed_form_error"] < 1e-9
    assert h["relevance_error"] < 1e-12
    # the logistic derivative is at most 1/4, so |S_r| <= |S_g| / 4 everywhere
    assert h["max_ratio_Sr_Sg"] <= 0.25 + 1e-12
    assert h["max_abs_Sr"] <= 0.25 * h["max_abs_Sg"] + 1e-12
    # at t = 1 s, |S_g| = t |sin(bearing)| <= 1, reached above and below the obstacle
    assert 0.95 < h["max_abs_Sg"] <= 1.0 + 1e-12
    # S_g does not fade with distance, S_r does
    decay = {row["clearance_at_least"]: row for row in h["decay"]}
    assert decay[2.0]["max_abs_Sg"] > 0.95
    assert decay[2.0]["max_abs_Sr"] < 0.5 * h["max_abs_Sr"]


@pytest.mark.slow
def test_car_vs_train_numbers(quick_run):
    out, _ = quick_run
    h = _headline(out, "car_vs_train")
    assert h["gamma"] == 20.0 and h["v_max"] == 1.0
    rows = h["rows"]
    assert {(r["mode"], r["constraint"]) for r in rows} == {
        ("rcs", "track"), ("constraint_sensitivity", "track"), ("rcs", "distance")}
    for r in rows:
        assert r["status"] == "solved"
        assert 0.0 <= r["P_c"] <= 1.0
        # the car needs at least distance / v_max = 10 s
        assert r["T"] >= 10.0 - 1e-3
        assert math.isfinite(r["crossing_distance"])
        assert r["crossing_distance"] >= 0.6 - 0.05
    nominal = next(r for r in rows if r["alpha"] == 0.0 and r["constraint"] == "track")
    assert nominal["T"] == pytest.approx(10.0, abs=1e-3)


def test_pareto_front_keeps_non_dominated_points():
    pts = [(3.0, 0.1), (1.0, 0.5), (2.0, 0.6), (2.5, 0.2), (4.0, 0.1)]
    assert pareto_front(pts) == [(1.0, 0.5), (2.5, 0.2), (3.0, 0.1)]
    assert pareto_front([]) == []


def test_best_reduction_respects_the_time_budget():
    nominal = {"T": 10.0, "P_c": 0.4}
    rows = [
        {"status": "solved", "T": 10.5, "P_c": 0.2, "param": 1.0},
        {"status": "solved", "T": 12.0, "P_c": 0.0, "param": 10.0},   # over budget
        {"status": "failed", "T": 10.1, "P_c": 0.0, "param": 3.0},    # not solved
    ]
    best = best_reduction(rows, nominal)
    assert best["reduction"] == pytest.approx(0.5)
    assert best["param"] == 1.0
    worse = best_reduction([{"status": "solved", "T": 10.0, "P_c": 0.5, "param": 1.0}], nominal)
    assert worse["reduction"] == 0.0
    assert np.isnan(best_reduction([], nominal)["reduction"])


def test_progress_prints_one_line_per_step_off_a_terminal():
    stream = io.StringIO()
    bar = Progress("demo", 3, stream=stream, width=6)
    for i in range(3):
        bar.step(f"item {i}")
    lines = stream.getvalue().splitlines()
    assert len(lines) == 3
    assert lines[-1].startswith("demo [######] 3/3")


def test_unknown_experiment_is_refused(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--out", str(tmp_path), "--only", "no_such_experiment"])
    assert exc.value.code != 0
    assert "no_such_experiment" in capsys.readouterr().err
    assert set(runner.EXPERIMENTS) >= {"sensitivity_map", "multi_obstacle"}


def test_front_dominance_is_computed_from_the_points():
    """front_dominates compares the best P_c within each time budget (the nominal plan counts for both)."""
    nominal_t, nominal_p = 30.0, 0.3
    rcs = [(31.0, 0.2), (33.0, 0.1)]
    inflation = [(31.5, 0.25), (33.5, 0.05)]
    # within 1.1 x 30 = 33 s: RCS 0.1 against 0.25, but within 1.2 x: 0.1 against 0.05
    assert common.front_dominates(rcs, inflation, nominal_t, nominal_p, budgets=[1.0, 1.05, 1.1])
    assert not common.front_dominates(rcs, inflation, nominal_t, nominal_p, budgets=[1.0, 1.1, 1.2])
    assert common.front_dominates([], [], nominal_t, nominal_p)


def test_the_study_layouts_have_one_uncertain_component_each_and_the_later_sets_are_new():
    from rcs_planner.planning.exact_risk import exactly_computable
    from rcs_planner.planning.scene import validate_scene

    tuned, held_out = budget_study.tuning_layouts(), budget_study.held_out_layouts()
    unseen = budget_study.unseen_layouts()
    assert len(tuned) >= 4 and len(held_out) >= 4 and len(unseen) >= 4
    names = [s.name for s in tuned + held_out + unseen]
    assert len(set(names)) == len(names)
    for scene in tuned + held_out + unseen:
        validate_scene(scene)
        assert exactly_computable(scene.obstacles)
    # no held-out or unseen layout repeats the obstacles of an earlier set
    assert not {s.obstacles for s in held_out} & {s.obstacles for s in tuned}
    assert not {s.obstacles for s in unseen} & {s.obstacles for s in tuned + held_out}


def test_each_set_of_layouts_gets_its_sentence_computed_from_its_rows():
    """The share of the limit's reduction at +10% and +20%, the cases below 90% by name, and the count
    over every budget, for each set of layouts; a set without rows gets no sentence."""
    from rcs_planner.tools.experiments import multi_obstacle_prose as prose

    def rows(label, shares):
        return [{"label": label, "budget": b, "share": s} for b, s in zip((1.05, 1.1, 1.2, 1.3), shares)]

    h = {"held_out": [rows("a", [0.8, 0.95, 0.85, 0.91]), rows("b", [0.99, 0.92, 0.97, float("nan")])]}
    text = prose._layout_set(h["held_out"], prose.LAYOUT_SETS["held_out"])
    assert text.startswith("On 2 layouts held out from the budget search's design (a, b:")
    assert "reach 85-97% of the limit's reduction" in text
    assert "(3 of 4 cases at 90% or more; below it: a at +20%: 85.0%; 5 of 7 over all the budgets" in text
    assert prose._layout_set([], prose.LAYOUT_SETS["tuned"]) == ""
    # a share just below 90% reads below it, in the range and by name
    near = prose._layout_set([rows("c", [0.95, 0.8997, 0.93, 0.94])], prose.LAYOUT_SETS["held_out"])
    assert "reach 89.97-93% of the limit's reduction" in near and "below it: c at +10%: 89.97%;" in near


def test_the_single_obstacle_clearance_trend_is_read_from_the_rows():
    """The RCS plans' clearance is said to grow with Q only when no weight lowers it by more than 1 mm,
    and otherwise the weights where it falls are named."""
    from rcs_planner.tools.experiments.single_obstacle import _clearance_trend

    nominal = {"alpha": 0.0, "min_clearance": 0.13}

    def plans(clearances):
        return [{"alpha": a, "min_clearance": c} for a, c in zip((1.0, 10.0, 100.0), clearances)]

    steady = _clearance_trend(nominal, plans([0.1295, 2.0, 3.5]))  # a fall within 1 mm does not count
    assert "moves away from the obstacle as Q grows" in steady and "3.50 m at alpha = 100" in steady
    falls = _clearance_trend(nominal, plans([-0.001, 4.1, 3.9])[::-1])  # in any order
    assert "does not grow steadily with Q: it falls at alpha = 1, 100" in falls
    assert "3.90 m at alpha = 100" in falls


def test_the_car_vs_train_verdicts_are_read_from_the_rows():
    """The car is said to wait, the switch to be abrupt and the naive penalty to barely change the plan
    only when the rows show it."""
    from rcs_planner.tools.experiments.car_vs_train import prose

    def row(mode, alpha, T, P_c, constraint="track"):
        return {"mode": mode, "constraint": constraint, "alpha": alpha, "T": T, "P_c": P_c, "crossing_distance": 1.0}

    nominal = row("rcs", 0.0, 10.0, 0.3)
    abrupt = {"gamma": 20, "v_max": 1.0, "rows": [nominal, row("rcs", 1.0, 10.1, 0.29), row("rcs", 10.0, 25.0, 0.1),
                                                   row("rcs", 100.0, 26.0, 0.07), row("constraint_sensitivity", 1.0,
                                                                                      10.1, 0.29)]}
    text = prose(abrupt)
    assert "the car slows down and lets the train pass" in text
    assert "The switch is abrupt: for alpha < 10 the car still goes first" in text
    assert "The naive penalty with the track constraint barely changes the plan" in text
    # a weight after the first that waits goes first again; the naive penalty halves P_c
    mixed = {"gamma": 20, "v_max": 1.0, "rows": [nominal, row("rcs", 1.0, 10.1, 0.29), row("rcs", 10.0, 25.0, 0.1),
                                                  row("rcs", 100.0, 10.5, 0.2), row("constraint_sensitivity", 1.0,
                                                                                     10.2, 0.15)]}
    text = prose(mixed)
    assert "abrupt" not in text and "The car waits (T more than 1.5 times nominal) for alpha = 10 and goes" in text
    assert "The naive penalty with the track constraint changes the plan" in text


def test_every_set_of_layouts_the_study_runs_has_its_sentence(tmp_path):
    """The sets of layouts the budget study runs (their keys in the results) are the sets the prose
    has a sentence for, in the same order: a new set needs both, and a missing one would drop silently."""
    from rcs_planner.tools.experiments import multi_obstacle_prose as prose

    keys = [key for key, _group, _layouts in budget_study._layout_sets(common.Context(out=tmp_path, quick=True))]
    assert keys == list(prose.LAYOUT_SETS)


def test_codegen_reaches_the_planners_and_results_md_says_how_it_ran(tmp_path):
    """``--codegen`` gives every planner of the run compiled functions; RESULTS.md names the command
    and, per experiment, the functions and the machine's cores, as recorded by the run."""
    assert common.Context(out=tmp_path, codegen=True).planner().settings.sqp.codegen
    assert common.Context(out=tmp_path, codegen=True).planner().settings.solver.codegen
    assert not common.Context(out=tmp_path).planner().settings.sqp.codegen
    assert main(["--out", str(tmp_path), "--quick", "--codegen", "--only", "sensitivity_map"]) == 0
    h = _headline(tmp_path, "sensitivity_map")
    assert h["codegen"] is True and h["cpu_count"] == os.cpu_count()
    text = (tmp_path / "RESULTS.md").read_text()
    assert "Generated by `rcs-experiments --out docs --codegen`" in text
    assert re.search(r"\| sensitivity_map \| [^|]+ \| compiled \| \d+ \|", text)
    assert f"on a machine with {os.cpu_count()} cores" in text
    assert main(["--out", str(tmp_path), "--quick", "--only", "sensitivity_map"]) == 0
    text = (tmp_path / "RESULTS.md").read_text()
    assert "Generated by `rcs-experiments --out docs`" in text and "| interpreted |" in text


def test_the_budget_study_takes_one_progress_step_per_scene(tmp_path, monkeypatch):
    """Its steps, counted into the experiment's progress bar, are the steps it takes: one per scene of
    the sigma = 0.1 reading and, outside a quick run, one per tuned-on, held-out and unseen layout."""
    monkeypatch.setattr(budget_study, "scenario", lambda name: name)
    monkeypatch.setattr(budget_study, "budget_rows", lambda *args, **kwargs: [])
    monkeypatch.setattr(budget_study, "nominal_reference", lambda *args: (0.5, 30.0))
    for quick in (False, True):
        ctx = common.Context(out=tmp_path, quick=quick)
        progress = common.Progress("study", 100, stream=io.StringIO())
        budget_study.sweep(ctx, None, [2, 3], [1.1], progress)
        expected = 2 + (0 if quick else len(budget_study.tuning_layouts()) + len(budget_study.held_out_layouts())
                        + len(budget_study.unseen_layouts()))
        assert progress.count == budget_study.steps(ctx, [2, 3]) == expected
