"""The planning worker: a thread that owns the scene planner and runs one job at a time.

The planner node builds a :class:`PlanJob` on its executor thread (the scene of the newest
data, the plan to warm-start from) and hands it to :meth:`PlanningWorker.submit`; it never
waits. The worker plans and reports through the ``post`` callback (thread-safe on the
node's side), in order:

1. ``path``: the plan is solved; publish it now (or, with a ``publish`` callable, it was
   already published from the worker thread, before the collision probability is computed:
   ``PlanEvent.published`` says whether). A budget search of a job with ``progress`` (and a
   ``publish`` callable) publishes each better plan that meets the budget while it runs, each with
   a ``path`` event marked ``searching``; the chosen plan, when it is the last of them, has no second
   one;
2. ``risk``: the same plan with its Monte Carlo collision probability (the job's last event);

or, when the solve fails, one of

- ``kept``: a warm re-solve failed, but the last published plan still keeps the safe
  distance to the new obstacle estimates (a cold multi-start follows as its own job);
- ``failed``: the solve failed and there is no safe plan to keep;
- ``refused``: the plan solved but takes longer than the job's ``max_travel_time``;
- ``error``: the planner raised;

or ``interrupted``: a budget search ended early, when the job's ``superseded`` said so (a newer
goal, another budget) or the worker stops; its best plan so far is not published (with ``progress``,
the better plans it found before it was superseded were), and the next job searches again.

A job that has not started yet is replaced by a newer one (the newest data wins; nothing is
queued). Nothing here imports ROS.
"""

from __future__ import annotations

import math
import threading
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from rcs_planner.planning.budget import INTERRUPTED, MAX_SOLVES, BudgetResult, plan_within_budget
from rcs_planner.planning.plan import Plan
from rcs_planner.planning.planner import ScenePlanner, attach_risk
from rcs_planner.planning.scene import Scene
from rcs_planner.ros.scheduler import Ticket

#: a kept plan may come this close to an obstacle, relative to the safe distance
KEEP_TOLERANCE = 1e-3


@dataclass
class PlanJob:
    """One planning request: the scene at its start and what to warm-start from."""

    ticket: Ticket
    scene: Scene
    #: plan to warm-start from, and the time since it started
    warm: Plan | None = None
    shift: float = 0.0
    #: the last published plan and its age: kept on a failed warm re-solve if still safe
    keep: Plan | None = None
    keep_shift: float = 0.0
    #: Monte Carlo samples of the collision probability (0: none)
    samples: int = 0
    #: node-clock time of the scene (the plan's start)
    stamp: float = 0.0
    #: free data of the caller, returned with the events
    info: dict = field(default_factory=dict)
    #: a solved plan that takes longer than this is refused (a ``refused`` event that says why), s
    max_travel_time: float = math.inf
    #: a budget (see :mod:`rcs_planner.planning.budget`): a cold plan searches the weights for it, warm
    #: re-solves keep the weights found (and a time budget's arrival time); None: the scene's weight
    time_budget: float | None = None
    risk_budget: float | None = None
    #: the bounds on a budget search's solves and wall time (s; None: none)
    max_solves: int = MAX_SOLVES
    max_search_time: float | None = None
    #: asked, from the worker thread, before each solve of a budget search and each path it prices: True
    #: ends the search (an ``interrupted`` event), when what it plans for is gone (a newer goal or
    #: budget); None: never
    superseded: Callable[[], bool] | None = None
    #: publish each better plan of a budget search while it runs (``path`` events before the last one)
    progress: bool = False


@dataclass
class PlanEvent:
    """What the worker reports about a job."""

    job: PlanJob
    kind: str
    plan: Plan | None = None
    message: str = ""
    #: True for the last event of the job (the worker is free again)
    final: bool = False
    #: ``path`` events with a ``publish`` callable: whether it published the plan (None: no callable)
    published: bool | None = None
    #: ``path`` events: a better plan a budget search published while it runs (its last may be the
    #: chosen one, which the ``risk`` event then reports)
    searching: bool = False


def still_safe(plan: Plan, shift: float, scene: Scene, substeps: int = 1,
               tolerance: float = KEEP_TOLERANCE) -> bool:
    """True when ``plan``, from ``shift`` seconds after its start on, keeps every obstacle of
    ``scene`` (positions at the scene's time 0, that is at ``shift``) at its safe distance, within
    ``tolerance`` of it, at the points where its constraints hold: the knots and ``substeps``
    points of every interval (the plan moves straight between knots)."""
    if not scene.obstacles:
        return True
    k = np.arange(plan.t.size - 1)[:, None] + (np.arange(substeps) + 1)[None, :] / substeps
    times = np.concatenate([[0.0], np.interp(k.reshape(-1), np.arange(plan.t.size), plan.t)])
    times = times[times >= shift]
    if times.size == 0:
        return False
    xy = plan.position_at(times)
    pos = np.array([o.position for o in scene.obstacles])
    vel = np.array([o.velocity for o in scene.obstacles])
    radii = np.array([scene.safe_distance_of(o) for o in scene.obstacles])
    centres = pos[None, :, :] + (times - shift)[:, None, None] * vel[None, :, :]
    dist = np.hypot(*np.moveaxis(xy[:, None, :] - centres, -1, 0))
    return bool(np.min(dist - radii[None, :]) >= -tolerance * float(np.min(radii)))


def budget_of(job: PlanJob) -> tuple:
    """What a job's budget search depends on besides the scene: the budgets and the bounds on it
    (a search made for another budget is not reused, also when the budget changed during it)."""
    return job.time_budget, job.risk_budget, job.max_solves, job.max_search_time


def budget_risk(found: BudgetResult, job: PlanJob) -> dict:
    """The risk settings of a warm re-solve of a budgeted plan: the search's weights, matched to the
    job's obstacles, and the arrival time of the plan it continues (its travel time bound less the
    time since it started), with its time weights' times as far back."""
    settings = found.risk_settings(job.scene)
    bound = job.warm.travel_time_bound
    settings["travel_time_bound"] = None if bound is None else float(bound) - job.shift
    risk = job.warm.settings.get("risk", {}) if job.warm.settings else {}
    settings["time_weight_start"] = float(risk.get("time_weight_start", found.time_weight_start)) - job.shift
    return settings


class PlanningWorker:
    """A thread that owns ``planner``; see the module docstring."""

    def __init__(self, planner: ScenePlanner, post: Callable[[PlanEvent], None],
                 generation: Callable[[], int], name: str = "rcs_planner_worker",
                 publish: Callable[[PlanJob, Plan], bool] | None = None) -> None:
        self.planner = planner
        self._post = post
        #: called on the worker thread with each solved plan; returns whether it published it
        self._publish = publish
        #: the last budget search (warm re-solves of a budget keep its weight, weighting and factors,
        #: and its arrival time); None: the next budgeted plan searches again, as does one whose budget
        #: differs (:func:`budget_of`)
        self.budget_search: BudgetResult | None = None
        #: the budget :attr:`budget_search` was made for (:func:`budget_of` of its job)
        self._searched_for: tuple | None = None
        self._generation = generation
        self._lock = threading.Condition()
        self._job: PlanJob | None = None
        self._builds: list[tuple[Scene, Callable[[str | None], None]]] = []
        self._requests: list[tuple[Scene, Callable[[Plan | None, str], None]]] = []
        self._stop = False
        self._busy = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    # ---------------------------------------------------------------- caller side
    def submit(self, job: PlanJob) -> None:
        """Run ``job`` next; a job that has not started yet is dropped for it."""
        with self._lock:
            self._job = job
            self._lock.notify()

    def request(self, scene: Scene, done: Callable[[Plan | None, str], None]) -> None:
        """Plan ``scene`` cold once, between two jobs (a plan on request), then call ``done(plan, "")``
        (or ``done(None, reason)``); requests are served in turn, each after at most one job."""
        with self._lock:
            self._requests.append((scene, done))
            self._lock.notify()

    def build(self, scene: Scene, done: Callable[[str | None], None]) -> None:
        """Build the problem of ``scene``'s structure, then call ``done(None)`` (or ``done(reason)``)."""
        with self._lock:
            self._builds.append((scene, done))
            self._lock.notify()

    @property
    def busy(self) -> bool:
        """True while a job, a build or a request runs or waits."""
        with self._lock:
            return self._busy or self._job is not None or bool(self._builds) or bool(self._requests)

    def stop(self, timeout: float = 10.0) -> bool:
        """Ask the thread to end after its current job (a budget search ends before its next solve)
        and wait up to ``timeout``; True if it ended."""
        with self._lock:
            self._stop = True
            self._lock.notify()
        self._thread.join(timeout)
        return not self._thread.is_alive()

    # ---------------------------------------------------------------- thread
    def _run(self) -> None:
        while True:
            with self._lock:
                while not self._stop and self._job is None and not self._builds and not self._requests:
                    self._lock.wait()
                if self._stop:
                    return
                build = self._builds.pop(0) if self._builds else None
                request = self._requests.pop(0) if build is None and self._requests else None
                job = None if build is not None or request is not None else self._job
                if job is not None:
                    self._job = None
                self._busy = True
            try:
                if build is not None:
                    self._build(*build)
                elif request is not None:
                    self._request(*request)
                else:
                    self._plan(job)
            finally:
                with self._lock:
                    self._busy = False

    def _request(self, scene: Scene, done: Callable[[Plan | None, str], None]) -> None:
        try:
            plan = self.planner.plan(scene)
        except Exception as exc:  # a request that fails is answered, never raised into the thread
            done(None, traceback.format_exception_only(type(exc), exc)[-1].strip())
            return
        done(plan, "")

    def _build(self, scene: Scene, done: Callable[[str | None], None]) -> None:
        try:
            self.planner.problem(scene)
        except Exception as exc:  # a build that fails is reported, never raised into the thread
            done(f"{type(exc).__name__}: {exc}")
            return
        done(None)

    def _plan(self, job: PlanJob) -> None:
        ticket = job.ticket
        budgeted = job.time_budget is not None or job.risk_budget is not None
        if not budgeted:  # a budget set again later searches again
            self.budget_search = self._searched_for = None
        shown: list[Plan] = []  # the plans a budget search published while it ran

        def superseded() -> bool:
            return self._stop or bool(job.superseded and job.superseded())

        def progress(plan: Plan) -> None:
            if superseded() or self._publish is None or not plan.travel_time <= job.max_travel_time:
                return
            if self._publish(job, plan):
                shown.append(plan)
                self._post(PlanEvent(job, "path", plan, published=True, searching=True))
        try:
            if budgeted and (ticket.kind == "cold" or job.warm is None or self.budget_search is None
                             or self._searched_for != budget_of(job)):
                found = plan_within_budget(self.planner, job.scene, time_budget=job.time_budget,
                                           risk_budget=job.risk_budget, max_solves=job.max_solves,
                                           max_time_s=job.max_search_time, interrupt=superseded,
                                           on_progress=progress if job.progress else None)
                if found.status == INTERRUPTED:
                    self.budget_search = self._searched_for = None
                    self._post(PlanEvent(job, "interrupted", found.plan,
                                         f"budget search stopped after {found.solves} solves: "
                                         f"{'the worker stops' if self._stop else 'superseded'}", final=True))
                    return
                plan = found.plan
                self.budget_search, self._searched_for = found, budget_of(job)
                plan.budget = {"status": found.status, "weight_used": found.weight_used,
                               "obstacle_ids": found.obstacle_ids,
                               "nominal_travel_time": found.nominal_travel_time, **found.report()}
            elif ticket.kind == "cold" or job.warm is None:
                plan = self.planner.plan(job.scene, interrupt=lambda: self._generation() > ticket.generation)
            else:
                scene = job.scene.with_risk(**budget_risk(self.budget_search, job)) if budgeted else job.scene
                plan = self.planner.plan(scene, warm_start=job.warm, shift=job.shift, cold_fallback=False)
                if budgeted and job.warm.budget:
                    plan.budget = dict(job.warm.budget)
                if budgeted and not plan.solved:
                    self.budget_search = None  # the budget's settings no longer fit: the next plan searches
        except Exception as exc:  # the planner must never take the worker down: report and go on
            detail = traceback.format_exception_only(type(exc), exc)[-1].strip()
            self._post(PlanEvent(job, "error", None, f"planning failed: {detail}", final=True))
            return
        if plan.solved and not plan.travel_time <= job.max_travel_time:
            self._post(PlanEvent(job, "refused", plan, f"plan of {plan.travel_time:.6g} s refused: it takes longer "
                                                      f"than max_travel_time_s = {job.max_travel_time:g}", final=True))
            return
        if not plan.solved:
            if ticket.kind == "warm" and job.warm is not None and job.keep is not None \
                    and still_safe(job.keep, job.keep_shift, job.scene, self.planner.settings.substeps):
                self._post(PlanEvent(job, "kept", plan, "warm re-solve failed; the last plan is still safe",
                                     final=True))
            else:
                self._post(PlanEvent(job, "failed", plan, f"solve {plan.status.value}", final=True))
            return
        if not (shown and shown[-1] is plan):  # else published while the search ran, with its path event
            published = None
            if self._publish is not None:
                try:
                    published = bool(self._publish(job, plan))
                except Exception as exc:  # a failed publish is reported with the path event
                    detail = traceback.format_exception_only(type(exc), exc)[-1].strip()
                    self._post(PlanEvent(job, "error", None, f"publishing the plan failed: {detail}", final=True))
                    return
            self._post(PlanEvent(job, "path", plan, published=published))
        message = ""
        if job.samples > 0:
            try:
                attach_risk(job.scene, plan, samples=job.samples)
            except (ValueError, FloatingPointError) as exc:  # a plan without P_c is still a plan
                message = f"collision probability failed: {exc}"
        if plan.collision_probability is not None and not np.isfinite(plan.collision_probability):
            plan.collision_probability = None
        self._post(PlanEvent(job, "risk", plan, message, final=True))
