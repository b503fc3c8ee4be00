"""The node's planning loop: when to plan, what to plan, and what to do with the results.

The :class:`~rcs_planner.ros.scheduler.ReplanScheduler` says when a plan is due; the loop then
builds the scene of the newest data (the most relevant ``max_obstacles`` obstacles,
propagated to now) and hands it, with the previous plan as a warm start, to the
:class:`~rcs_planner.ros.worker.PlanningWorker`. The worker publishes each solved path itself;
its other results come back as events through a guard condition to the executor, where they
update the last plan, the markers and the diagnostics. Nothing here waits on a solve.
"""

from __future__ import annotations

import math
import queue

import rclpy

from msg_adapters import markers_from_plan, path_from_plan, trajectory_from_plan
from rcs_planner.planning.budget import budget_spec
from rcs_planner.planning.obstacles import (
    ObstacleArrays,
    drift,
    inside_safe_distance,
    reference_path,
    select_relevant_index,
)
from rcs_planner.planning.plan import Plan
from rcs_planner.planning.scene import Agent, MonteCarloConfig, Scene, validate_scene
from rcs_planner.ros.parameters import NodeSettings
from rcs_planner.ros.reporting import ERROR, OK, WARN, NodeStatus, budget_label
from rcs_planner.ros.scheduler import Ticket
from rcs_planner.ros.worker import PlanEvent, PlanJob

__all__ = ["BUSY_HOUSEKEEPING_S", "MIN_WAKE_S", "PlanningLoop"]

#: the shortest wake-up of the scheduling timer, s
MIN_WAKE_S = 1e-4
#: while a plan runs, housekeeping runs at most this often, s: it can start no plan then, and each
#: wake-up of the executor takes the GIL from the planning worker (at replan_rate_hz 200 the executor
#: thread used 15% to 30% of a core, and a budget search made fewer solves)
BUSY_HOUSEKEEPING_S = 0.1


class PlanningLoop:
    """Scheduling and results of :class:`~rcs_planner.ros.node.RcsPlannerNode` (a mixin: it uses the
    node's ``report``, ``_scheduler``, ``_worker``, ``_wake`` timer, ``_events``, ``_guard``, ``_configured``,
    publishers, settings and stored inputs)."""

    def _report_state(self, level: bytes, key: str, message: str, now: float, s: NodeSettings | None = None) -> None:
        """Report an idle state once when it begins (the heartbeat repeats it)."""
        s = s or self._settings()
        count = len(self._tracks) + (len(self._cloud) if self._cloud else 0)
        self.report.state(level, key, message, now, count, s.mode, s.weight)

    def _template_scene(self) -> Scene:
        """A scene of the node's problem structure (model, risk settings), for the start-up build."""
        s = self._settings()
        start = (0.0, 0.0)
        return Scene(name=self.status_name, agent=Agent(model=self.agent_model, start=start, goal=(1.0, 0.0),
                                                        max_speed=s.max_speed),
                     safe_distance=s.safe_distance, obstacles=(),
                     risk=s.risk())

    # ------------------------------------------------------------------ scheduling
    def _pace_housekeeping(self) -> None:
        """Run housekeeping every 1 / ``replan_rate_hz``, or every :data:`BUSY_HOUSEKEEPING_S` at the
        most often while a plan runs (the period restarts when it changes)."""
        period = self._scheduler.period
        if self._scheduler.busy:
            period = max(period, BUSY_HOUSEKEEPING_S)
        period_ns = int(1e9 * period)
        if self._housekeeping.timer_period_ns != period_ns:
            self._housekeeping.timer_period_ns = period_ns
            self._housekeeping.reset()

    def _kick(self) -> None:
        """Start the due plan, or arm the wake-up timer for when it is due (only while active), and pace
        housekeeping to whether a plan runs."""
        try:
            self._start_due()
        finally:
            self._pace_housekeeping()

    def _start_due(self) -> None:
        """Start the due plan, or arm the wake-up timer for when it is due (only while active)."""
        while self._active:
            due = self._scheduler.due()
            if due is None:
                return
            now = self._now()
            if due > now:
                self._wake.timer_period_ns = int(1e9 * max(due - now, MIN_WAKE_S))
                self._wake.reset()
                return
            ticket = self._scheduler.start()
            if ticket is None:
                return
            job = self._job(ticket, now)
            if job is not None:
                self._worker.submit(job)
                what = "planning the first plan" if self.last_plan is None else "cold multi-start"
                if self.last_plan is None or job.warm is None:
                    self._report_state(OK, NodeStatus.PLANNING.value, f"{what} ({ticket.trigger})", now)
                return
            # without a goal there was nothing to plan: the goal, when it comes, is planned at once
            self._scheduler.finish(ticket, "idle" if self._goal is None else "skipped")

    def _on_wake(self) -> None:
        self._wake.cancel()
        self._kick()

    def _robot_position(self, s: NodeSettings) -> tuple[float, float]:
        return self._robot if self._robot is not None else s.start

    def _on_housekeeping(self) -> None:
        """Expire tracks, notice the drift from the plan, and plan when something is due."""
        now = self._now()
        s = self._settings()
        if self._tracks.expire(now, s.timeout):
            self._scheduler.changed("obstacles timed out", complete=True)
        if self._cloud is not None and self._cloud.expired(now, s.timeout):
            self._cloud = None
            self._scheduler.changed("obstacles timed out", complete=True)
        if self._robot is not None and self.last_plan is not None and self._plan_goal == self._goal \
                and not self._scheduler.pending and not self._scheduler.busy:
            off = drift(self.last_plan, self.last_plan_start, now, self._robot)
            if off > s.drift_tolerance:
                self._scheduler.changed(f"drift {off:.2f} m", complete=True)
        self._kick()

    def _warm_start(self, now: float) -> tuple[Plan | None, float]:
        candidates = []
        if self._seed is not None and self._seed[2] == self._goal:
            candidates.append(self._seed[:2])
        if self.last_plan is not None and self._plan_goal == self._goal:
            candidates.append((self.last_plan, self.last_plan_start))
        for plan, start in candidates:
            shift = now - start if self._robot is not None else 0.0
            if shift < plan.travel_time:
                return plan, max(shift, 0.0)
        return None, 0.0

    def _job(self, ticket: Ticket, now: float) -> PlanJob | None:
        """The job of ``ticket``: the scene of the newest data; None (reported) when there is nothing to plan."""
        s = self._settings()
        if self._goal is None:
            self._report_state(OK, NodeStatus.WAITING_FOR_GOAL.value, "waiting for a goal on goal_pose", now, s)
            return None
        robot = self._robot_position(s)
        goal = self._goal
        if s.goal_tolerance > 0.0 and math.dist(robot, goal) <= s.goal_tolerance:
            self._report_state(OK, NodeStatus.GOAL_REACHED.value, f"goal {goal} reached", now, s)
            return None
        warm, shift = self._warm_start(now)
        scene, info, problem = self._scene(robot, goal, self._goal_yaw, now, s, ticket.trigger, warm, shift)
        if scene is None:
            level, key, text = problem
            self.report.problem(level, key, text, now, info)
            return None
        keep_shift = now - self.last_plan_start if self._robot is not None else 0.0
        keep = self.last_plan if self._plan_goal == goal else None
        return PlanJob(ticket=ticket, scene=scene, warm=warm, shift=shift, keep=keep, keep_shift=keep_shift,
                       samples=s.samples, stamp=now, info=info, max_travel_time=s.max_travel_time,
                       time_budget=s.time_budget if s.time_budget >= 1.0 else None,
                       risk_budget=s.risk_budget if 0.0 < s.risk_budget < 1.0 else None,
                       max_solves=s.max_solves, max_search_time=s.max_search_time or None,
                       progress=s.publish_progress,
                       superseded=lambda aim=self._aim: self._aim != aim)

    def _scene(self, robot: tuple[float, float], goal: tuple[float, float], yaw: float | None, now: float,
               s: NodeSettings, trigger: str, warm: Plan | None = None, shift: float = 0.0):
        """The scene to plan from ``robot`` to ``goal`` with the newest obstacle estimates (the most
        relevant ``max_obstacles`` of them): (scene, info, None), or (None, info, (level, key, reason))."""
        parts = [ObstacleArrays.of([e.at(now) for e in self._tracks.estimates()])]
        if self._cloud is not None:
            parts.append(self._cloud.at(now))
        candidates = ObstacleArrays.concat(parts)
        ref_t, ref_xy = reference_path(robot, goal, s.max_speed, warm, shift)
        kept_index, dropped = select_relevant_index(candidates, s.safe_distance, s.max_obstacles, ref_t, ref_xy)
        kept = candidates.take(kept_index).obstacles()
        self.report.dropped_obstacles = len(dropped)
        if len(dropped):
            self.report.warn("dropped_obstacles",
                             f"{len(candidates)} obstacles exceed max_obstacles = {s.max_obstacles}: dropped the "
                             f"{len(dropped)} least relevant ({', '.join(candidates.ids[dropped[:10]].tolist())})")
        respect = s.goal_heading == "respect" and yaw is not None
        info = {"obstacles": len(kept), "mode": s.mode, "weight": s.weight, "trigger": trigger,
                "goal_yaw": yaw if respect else None}
        blocker = inside_safe_distance(robot, kept, s.safe_distance)
        if blocker is not None:
            return None, info, (ERROR, NodeStatus.ROBOT_IN_OBSTACLE.value,
                                f"robot at ({robot[0]:.2f}, {robot[1]:.2f}) is inside the safe distance of "
                                f"obstacle {blocker.id!r}; no plan")
        blocker = inside_safe_distance(goal, kept, s.safe_distance)
        if blocker is not None:
            return None, info, (WARN, NodeStatus.GOAL_IN_OBSTACLE.value,
                                f"goal ({goal[0]:.2f}, {goal[1]:.2f}) is inside the safe distance of obstacle "
                                f"{blocker.id!r} now; no plan until it moves away")
        scene = Scene(
            name=self.status_name,
            agent=Agent(model=self.agent_model, start=robot, goal=goal, max_speed=s.max_speed,
                        goal_heading=yaw if respect else None, goal_heading_tolerance=s.goal_heading_tolerance),
            safe_distance=s.safe_distance,
            obstacles=tuple(kept),
            risk=s.risk(),
            monte_carlo=MonteCarloConfig(samples=max(s.samples, 1), seed=s.seed),
        )
        try:
            validate_scene(scene)
        except ValueError as exc:
            return None, info, (ERROR, NodeStatus.ERROR.value, f"planning failed: {exc}")
        return scene, info, None

    # ------------------------------------------------------------------ results (from the worker)
    def _publish_plan(self, job: PlanJob, plan: Plan) -> bool:
        """Called by the worker thread with a solved plan: publish it at once (rclpy publishers are
        thread-safe), unless it is a background cold plan that newer data superseded."""
        if not self._active or not self._scheduler.publishable(job.ticket):
            return False
        self._plan_pub.publish(path_from_plan(plan, self.frame_id, job.stamp, goal=job.scene.agent.goal,
                                              goal_yaw=job.info.get("goal_yaw")))
        self._trajectory_pub.publish(trajectory_from_plan(plan, self.frame_id, job.stamp, goal=job.scene.agent.goal,
                                                          goal_yaw=job.info.get("goal_yaw")))
        return True

    def _show(self, plan: Plan, scene: Scene, now: float) -> None:
        """Publish the markers of a published ``plan`` (started at ``now``) among ``scene``'s obstacles."""
        self._markers_pub.publish(markers_from_plan(plan, scene.obstacles,
                                                    [scene.safe_distance_of(o) for o in scene.obstacles],
                                                    self.frame_id, now, namespace=self.status_name))

    def _post(self, event) -> None:
        """Called by the worker thread: queue ``event`` and wake the executor."""
        self._events.put(event)
        try:
            self._guard.trigger()
        except RuntimeError:  # the guard is gone while the node shuts down: nothing to wake
            pass

    def _on_heartbeat(self) -> None:
        """Take the worker's results whose wake-up was lost, then republish the status. The guard
        condition's trigger can be missed by rmw_wait when it races the wait (ros2/rmw_fastrtps#895),
        and nothing would wake the executor for those results again: the node would wait forever."""
        if self._configured and not self._events.empty():
            self._on_events()
        self.report.heartbeat()

    def _on_events(self) -> None:
        while True:
            try:
                event = self._events.get_nowait()
            except queue.Empty:
                break
            if not rclpy.ok(context=self.context):
                return
            try:
                if isinstance(event, tuple) and event[0] == "request":
                    future = self._requests.pop(event[1], None)
                    if future is not None and not future.done():
                        future.set_result((event[2], event[3]))
                elif isinstance(event, tuple):
                    self._on_built(event[1])
                else:
                    self._on_plan_event(event)
            except Exception as exc:  # one bad event must not lose the others or leave the plan running
                if self.report.shutting_down(exc):
                    return
                self.report.internal_errors += 1
                self.report.warn("internal_error", f"plan results: {type(exc).__name__}: {exc}; keeping the last plan")
                if isinstance(event, PlanEvent) and event.final:
                    self._scheduler.finish(event.job.ticket, "failed")
        self._kick()

    def _on_built(self, error: str | None) -> None:
        now = self._now()
        if error is not None:
            self._report_state(ERROR, NodeStatus.BUILD_FAILED.value, f"building the problem failed: {error}", now)
            return
        self._scheduler.ready()
        self._report_state(OK, NodeStatus.READY.value, f"problem built ({self._slots} obstacle slots)", now)

    def _on_plan_event(self, event: PlanEvent) -> None:
        job, plan = event.job, event.plan
        ticket = job.ticket
        now = job.stamp
        info = job.info
        if event.kind == "path":
            if not event.published:
                # newer data arrived while the cold plan ran: it seeds the next plan instead
                self._seed = (plan, job.stamp, job.scene.agent.goal)
                return
            self._seed = None
            if self._plan_goal != job.scene.agent.goal:
                goal = job.scene.agent.goal
                self.get_logger().info(f"first plan to goal ({goal[0]:.2f}, {goal[1]:.2f}): "
                                       f"{plan.travel_time:.2f} s, {len(job.scene.obstacles)} obstacles, "
                                       f"solved in {plan.solve_time * 1e3:.0f} ms")
            self.last_plan, self.last_plan_start, self.last_scene = plan, now, job.scene
            self.history.append((now, plan, job.scene))
            self._plan_goal = job.scene.agent.goal
            self.published_plans += 1
            if event.searching:  # a budget search's better plan: shown and reported while it runs
                self._show(plan, job.scene, now)
                budget = budget_spec(job.time_budget, job.risk_budget)
                self.report.plan(plan, OK, f"budget search ({budget_label(budget)}) running: a better plan of "
                                           f"{plan.travel_time:.2f} s with {info['obstacles']} obstacles", now, info,
                                 status=NodeStatus.SEARCHING.value, searching=budget)
            return
        if event.kind == "risk":
            if event.message:
                self.report.warn("risk_failed", event.message)
            published = self.last_plan is plan
            if published:
                self._show(plan, job.scene, now)
                self.report.plan(plan, OK, f"plan {plan.travel_time:.2f} s with {info['obstacles']} obstacles",
                                  now, info)
            self._scheduler.finish(ticket, "solved")
            return
        if event.kind == "kept":
            self.report.plan(plan, WARN, f"warm re-solve {plan.status.value} after {plan.solve_time * 1e3:.0f} ms; "
                                           f"the last plan still keeps the safe distance, a cold plan follows",
                              now, info, status=NodeStatus.WARM_FAILED.value)
            self.report.warn("solve_failed",
                             f"warm re-solve {plan.status.value} ({ticket.trigger}); keeping the last plan")
            self._scheduler.finish(ticket, "kept")
            return
        if event.kind == "failed":
            keep = "keeping the last good plan" if self.last_plan is not None else "no plan yet"
            self.report.plan(plan, None, f"solve {plan.status.value} after {plan.solve_time * 1e3:.0f} ms; {keep}",
                              now, info)
            self.report.warn("solve_failed", f"solve {plan.status.value} ({ticket.trigger}); {keep}")
            self._scheduler.finish(ticket, "failed")
            return
        if event.kind == "interrupted":
            # what the search planned for is gone: the next plan starts from the newest data at once
            self.get_logger().info(f"{event.message} ({ticket.trigger})")
            self._scheduler.finish(ticket, "idle")
            return
        if event.kind == "refused":
            keep = "keeping the last good plan" if self.last_plan is not None else "no plan yet"
            self.report.plan(plan, WARN, f"{event.message}; {keep}", now, info, status=NodeStatus.REFUSED.value)
            self.report.warn("plan_refused", f"{event.message} ({ticket.trigger}); {keep}")
            self._scheduler.finish(ticket, "failed")
            return
        self.report.problem(ERROR, NodeStatus.ERROR.value, event.message, now, info)
        self._scheduler.finish(ticket, "failed")
