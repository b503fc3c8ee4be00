"""The experiments' tasks in worker processes (``rcs-experiments --jobs``): the same results as in
this process, in the order of the tasks, and a task's error reaches the caller."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor

import pytest

from rcs_planner.planning.planner import PlannerSettings, ScenePlanner, plan_risk
from rcs_planner.planning.scene import Scene
from rcs_planner.tools.experiments import runner, tasks, turns
from rcs_planner.tools.experiments.common import Context, scenario


def plan_task(planner: ScenePlanner, scene: Scene, weight: float) -> tuple[str, float, float, list[float]]:
    """A task: plan ``scene`` with this RCS weight; its name, travel time, exact P_c and x positions."""
    plan = planner.plan(scene.with_risk(weight=weight))
    return scene.name, plan.travel_time, plan_risk(scene, plan), plan.positions[:, 0].tolist()


def failing_task(planner: ScenePlanner, scene: Scene) -> None:
    """A task that fails in its worker."""
    raise ValueError(f"no plan for {scene.name}")


@pytest.mark.slow
def test_workers_give_the_results_of_this_process_in_task_order():
    """Two spawned workers plan the same scenes as this process does, to the last digit, and the
    results come back, and are announced, in the order of the tasks (the workers' planners keep the
    settings of the caller's)."""
    planner = ScenePlanner(PlannerSettings(max_starts=2, monte_carlo=False))
    items = [(scenario("multi_n2"), 0.33), (scenario("multi_n3"), 1.0), (scenario("multi_n2"), 0.0)]
    seen: list[int] = []
    here = tasks.run_tasks(None, plan_task, planner, items, lambda index, _result: seen.append(index))
    assert seen == [0, 1, 2]
    with tasks.pool(2) as executor:
        seen.clear()
        there = tasks.run_tasks(executor, plan_task, planner, items, lambda index, _result: seen.append(index))
        with pytest.raises(ValueError, match="no plan for multi_n3"):
            tasks.run_tasks(executor, failing_task, planner, [(scenario("multi_n3"),)])
    assert seen == [0, 1, 2]
    assert [r[0] for r in there] == ["multi_n2", "multi_n3", "multi_n2"]
    assert there == here
    assert here[0][2] < here[2][2]  # the penalty lowers the collision probability: the tasks differ


@pytest.mark.slow
def test_the_turn_tests_cases_run_in_workers_with_the_rows_of_this_process(tmp_path, monkeypatch):
    """The turn test's cases (``turns.turn_case``) in two workers give the rows and tested paths that
    they give in this process, in the same order."""
    pools: list = []

    def spy(executor, fn, planner, items, done=None):
        pools.append(executor)
        return tasks.run_tasks(executor, fn, planner, items, done)

    monkeypatch.setattr(turns, "run_tasks", spy)
    here = turns.sweep(Context(out=tmp_path, quick=True))
    ctx = Context(out=tmp_path, quick=True, jobs=2)
    try:
        there = turns.sweep(ctx)
    finally:
        ctx.close()
    assert pools[0] is None and isinstance(pools[1], ProcessPoolExecutor)  # here, then in the workers
    assert there["counts"] == here["counts"] and there["factors"] == here["factors"]
    assert [(r["N"], r["budget"], r["path"], r["relevance"]) for r in there["rows"]] == \
        [(r["N"], r["budget"], r["path"], r["relevance"]) for r in here["rows"]]
    for a, b in zip(there["rows"], here["rows"]):
        assert {k: v for k, v in a.items() if isinstance(v, float)} == \
            pytest.approx({k: v for k, v in b.items() if isinstance(v, float)}, rel=1e-6, nan_ok=True)
    assert there["paths"].keys() == here["paths"].keys()
    for key, (_t, xy, test) in here["paths"].items():
        assert there["paths"][key][1] == pytest.approx(xy, abs=1e-6)
        assert there["paths"][key][2].inadmissible == pytest.approx(test.inadmissible, abs=1e-9, nan_ok=True)


def test_jobs_are_checked_by_name(tmp_path):
    """--jobs takes an integer >= 1; a pool needs two workers; one job has no pool."""
    parser = runner.build_parser()
    assert parser.parse_args(["--jobs", "2"]).jobs == 2 and parser.parse_args([]).jobs == 1
    for bad in ("0", "-1", "two"):
        with pytest.raises(SystemExit):
            parser.parse_args(["--jobs", bad])
    with pytest.raises(ValueError, match="jobs"):
        tasks.pool(1)
    ctx = Context(out=tmp_path)
    assert ctx.executor is None
    ctx.close()
