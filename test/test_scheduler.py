"""The replanning rules (rcs_planner.ros.scheduler) on a fake clock, and the planning worker thread."""

from __future__ import annotations

import math
import queue
import threading

import pytest

from rcs_planner.planning.planner import PlannerSettings, ScenePlanner
from rcs_planner.planning.scene import Agent, Obstacle, RiskConfig, Scene
from rcs_planner.ros.scheduler import ReplanScheduler
from rcs_planner.ros.worker import PlanJob, PlanningWorker, still_safe


class Clock:
    """A clock the test moves by hand."""

    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def scheduler(clock: Clock, **kwargs) -> ReplanScheduler:
    s = ReplanScheduler(clock=clock, **{"settle_s": 0.01, "rate_hz": 10.0, "startup_wait_s": 0.5, **kwargs})
    s.ready()
    return s


def test_nothing_is_due_before_the_problem_is_built_or_without_changes():
    clock = Clock()
    s = ReplanScheduler(clock=clock, settle_s=0.01, rate_hz=10.0)
    s.changed("goal", complete=True, obstacles=True)
    assert s.due() is None and s.start() is None
    s.ready()
    assert s.due() == clock.t
    ticket = s.start()
    s.finish(ticket, "solved")
    assert s.due() is None and not s.pending


def test_first_plan_waits_for_obstacle_data_up_to_the_startup_wait():
    clock = Clock()
    s = scheduler(clock)
    clock.t = 100.1
    s.changed("goal", complete=True)
    assert s.due() == pytest.approx(100.6)  # the goal came at 100.1: waits 0.5 s for obstacles
    clock.t = 100.2
    s.changed("obstacles", complete=True, obstacles=True)  # a cloud snapshot arrives: no more waiting
    assert s.due() == pytest.approx(100.2)
    assert s.start().trigger == "goal, obstacles"


def test_tracks_settle_and_every_message_restarts_the_wait_up_to_twice_the_settle_time():
    clock = Clock()
    s = scheduler(clock)
    s.changed("obstacles", obstacles=True)
    assert s.due() == pytest.approx(100.01)
    clock.t = 100.006
    s.changed("obstacles", obstacles=True)
    assert s.due() == pytest.approx(100.016)
    clock.t = 100.015
    s.changed("obstacles", obstacles=True)
    assert s.due() == pytest.approx(100.02)  # capped at 2 settle_s after the first message
    clock.t = 100.019
    assert s.start() is None  # not yet
    clock.t = 100.02
    assert s.start() is not None


def test_plan_starts_are_at_least_one_period_apart():
    clock = Clock()
    s = scheduler(clock)
    s.changed("goal", complete=True, obstacles=True)
    first = s.start()
    clock.t += 0.03
    s.finish(first, "solved")
    s.changed("goal", complete=True)
    assert s.due() == pytest.approx(first.started + 0.1)
    clock.t = first.started + 0.1
    second = s.start()
    assert second.started - first.started >= s.period - 1e-12


def test_a_start_with_nothing_to_plan_does_not_count_against_the_rate_cap():
    clock = Clock()
    s = scheduler(clock)
    s.changed("obstacles", complete=True, obstacles=True)
    first = s.start()
    s.finish(first, "solved")
    clock.t += 0.15
    s.changed("activated", complete=True)
    idle = s.start()  # no goal yet
    s.finish(idle, "idle")
    clock.t += 0.01
    s.changed("goal", complete=True)
    assert s.due() == clock.t  # the idle start does not hold the goal back for a period
    refused = s.start()  # a goal inside an obstacle's safe distance, say: reported, not planned
    s.finish(refused, "skipped")
    s.changed("goal", complete=True)
    assert s.due() == pytest.approx(refused.started + 0.1)  # such reports stay rate-capped
    clock.t = refused.started + 0.1
    second = s.start()
    s.finish(second, "solved")
    s.changed("goal", complete=True)
    assert s.due() == pytest.approx(second.started + 0.1)  # a real start does


def test_newest_data_wins_while_busy_and_marks_the_running_plan_superseded():
    clock = Clock()
    s = scheduler(clock)
    s.changed("obstacles", complete=True, obstacles=True)
    running = s.start()
    assert s.busy and not s.superseded(running)
    for k in range(5):  # five updates while the plan runs: no queue, one plan after it
        clock.t += 0.01
        s.changed(f"obstacles {k}", complete=True, obstacles=True)
        assert s.due() is None  # never while busy
    assert s.superseded(running)
    clock.t += 0.2
    s.finish(running, "solved")
    nxt = s.start()
    assert nxt is not None and nxt.generation == s.generation and nxt.kind == "warm"
    assert s.start() is None  # the five updates made one plan
    s.finish(nxt, "solved")
    assert not s.pending


def test_failed_warm_resolve_schedules_one_cold_plan_at_once_and_a_superseded_one_is_not_publishable():
    clock = Clock()
    s = scheduler(clock)
    s.changed("obstacles", complete=True, obstacles=True)
    warm = s.start()
    clock.t += 0.01
    s.finish(warm, "kept")
    cold = s.start()  # due at once: not held back by the rate cap
    assert cold is not None and cold.kind == "cold"
    assert s.publishable(cold)
    clock.t += 0.02
    s.changed("obstacles", complete=True, obstacles=True)  # newer data while the cold plan runs
    assert not s.publishable(cold)
    s.finish(cold, "solved")
    assert s.due() == pytest.approx(warm.started + s.period)  # the rate cap counts from the warm start
    clock.t = warm.started + s.period
    nxt = s.start()
    assert nxt.kind == "warm"  # the newer data plans warm (from the cold result)
    s.finish(nxt, "solved")
    assert s.start() is None
    # a warm plan superseded by newer data is still published: it is the newest plan there is
    s.changed("obstacles", complete=True, obstacles=True)
    clock.t += 1.0
    w = s.start()
    s.changed("obstacles", complete=True, obstacles=True)
    assert s.publishable(w)


def test_bad_settings_are_refused_with_the_name():
    clock = Clock()
    with pytest.raises(ValueError, match="replan_rate_hz"):
        ReplanScheduler(clock=clock, rate_hz=0.0)
    with pytest.raises(ValueError, match="replan.settle_s"):
        ReplanScheduler(clock=clock, settle_s=math.nan)


# ----------------------------------------------------------------------------- the worker
def small_scene(n: int = 1, y: float = 2.0) -> Scene:
    obstacles = tuple(Obstacle((3.0 + 2.0 * i, y), (0.0, -0.25), (0.0, 0.05), id=f"o{i}") for i in range(n))
    return Scene(name="small", agent=Agent(model="unicycle", start=(0.0, 0.0), goal=(10.0, 0.0), max_speed=1.0),
                 safe_distance=0.6, obstacles=obstacles, risk=RiskConfig(weight=1.0))


def collect(events: queue.SimpleQueue, count: int, timeout_s: float = 60.0) -> list:
    return [events.get(timeout=timeout_s) for _ in range(count)]


def test_worker_reports_the_path_then_its_risk_and_replaces_jobs_not_started():
    planner = ScenePlanner(PlannerSettings(intervals=10, substeps=2, max_starts=2, monte_carlo=False, slots=4))
    events: queue.SimpleQueue = queue.SimpleQueue()
    clock = Clock()
    sched = scheduler(clock)
    worker = PlanningWorker(planner, events.put, lambda: sched.generation)
    try:
        built: queue.SimpleQueue = queue.SimpleQueue()
        worker.build(small_scene(), built.put)
        assert built.get(timeout=60.0) is None
        assert planner.builds == 1
        sched.changed("goal", complete=True, obstacles=True)
        ticket = sched.start()
        worker.submit(PlanJob(ticket=ticket, scene=small_scene(2), samples=200))
        path, risk = collect(events, 2)
        assert (path.kind, risk.kind) == ("path", "risk") and risk.final and not path.final
        assert path.plan is risk.plan and path.plan.solved
        assert 0.0 <= risk.plan.collision_probability <= 1.0
        assert planner.builds == 1  # two obstacles in the four-slot problem: no new build
        # jobs submitted faster than they run: the newest replaces the one not started yet
        jobs = [PlanJob(ticket=sched.start() or ticket, scene=small_scene(1, y=2.0 + 0.1 * k)) for k in range(6)]
        for job in jobs:
            worker.submit(job)
        seen = []
        while not seen or seen[-1].job is not jobs[-1]:
            event = events.get(timeout=60.0)
            if event.final:
                seen.append(event)
        assert len(seen) < len(jobs)
        assert all(e.kind == "risk" for e in seen)
    finally:
        assert worker.stop(timeout=60.0)


def test_worker_publishes_from_its_thread_before_the_risk_and_says_whether():
    """With a publish callable the worker publishes each solved plan itself, on its own thread and
    before the collision probability; a refused publish (a superseded cold plan) is reported."""
    planner = ScenePlanner(PlannerSettings(intervals=10, substeps=2, max_starts=2, monte_carlo=False, slots=4))
    events: queue.SimpleQueue = queue.SimpleQueue()
    calls: list[tuple] = []
    answer = [True]

    def publish(job: PlanJob, plan) -> bool:
        calls.append((threading.current_thread().name, job, plan.collision_probability))
        return answer[0]

    sched = scheduler(Clock())
    worker = PlanningWorker(planner, events.put, lambda: sched.generation, name="test_worker", publish=publish)
    try:
        sched.changed("goal", complete=True, obstacles=True)
        ticket = sched.start()
        job = PlanJob(ticket=ticket, scene=small_scene(1), samples=100)
        worker.submit(job)
        path, risk = collect(events, 2)
        assert (path.kind, risk.kind, path.published) == ("path", "risk", True)
        assert calls == [("test_worker", job, None)]  # published on the worker, before P_c existed
        assert risk.plan.collision_probability is not None
        answer[0] = False
        worker.submit(PlanJob(ticket=ticket, scene=small_scene(1, y=2.2)))
        path, _risk = collect(events, 2)
        assert path.kind == "path" and path.published is False and len(calls) == 2
    finally:
        assert worker.stop(timeout=60.0)


def test_a_failed_warm_resolve_keeps_a_plan_that_is_still_safe():
    planner = ScenePlanner(PlannerSettings(intervals=10, substeps=2, max_starts=2, monte_carlo=False, slots=4))
    scene = small_scene(1)
    plan = planner.plan(scene)
    assert plan.solved
    # safe at the constraint points (every sub-step), for the scene it was planned for ...
    assert still_safe(plan, 0.0, scene, substeps=2)
    # ... and later, for the same obstacle moved on by the time the plan has run
    later = Scene(name="later", agent=Agent(model="unicycle", start=tuple(plan.position_at(1.0)), goal=(10.0, 0.0),
                                            max_speed=1.0),
                  safe_distance=0.6, obstacles=(scene.obstacles[0].propagated(1.0),), risk=scene.risk)
    assert still_safe(plan, 1.0, later, substeps=2)
    on_path = tuple(float(c) for c in plan.position_at(0.5 * plan.travel_time))
    moved = Scene(name="moved", agent=scene.agent, safe_distance=0.6,
                  obstacles=(Obstacle(on_path, (0.0, 0.0), (0.0, 0.05), id="o0"),), risk=scene.risk)
    assert not still_safe(plan, 0.0, moved, substeps=2)  # an obstacle on the old path
