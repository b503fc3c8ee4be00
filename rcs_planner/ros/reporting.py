"""What rcs_planner_node reports: ``/diagnostics``, throttled warnings and the counters behind them.

:class:`Reporter` owns the diagnostics publisher and every counter of rejected, stale and
refused input. Each status carries the plan's figures (:data:`msg_adapters.DIAGNOSTIC_KEYS`)
and the node's counters (:data:`EXTRA_DIAGNOSTIC_KEYS`), current when it is sent; the
heartbeat republishes the last status every :data:`DIAGNOSTICS_PERIOD_S` when nothing else
was sent, so a status never goes stale.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from enum import Enum

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.impl.rcutils_logger import RcutilsLogger
from rclpy.node import Node

from msg_adapters import DIAGNOSTIC_KEYS, diagnostics_from_plan, diagnostics_status
from rcs_planner.planning.budget import RISK_UNATTAINABLE
from rcs_planner.planning.plan import Plan
from rcs_planner.ros.qos import DIAGNOSTICS_QOS

__all__ = ["DIAGNOSTICS_PERIOD_S", "EXTRA_DIAGNOSTIC_KEYS", "ERROR", "OK", "WARN", "NodeStatus", "Reporter",
           "budget_label"]

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR

#: seconds between two warnings of one kind
WARN_THROTTLE_S = 2.0
#: the last diagnostic status is republished (with current counters) at this period, s
DIAGNOSTICS_PERIOD_S = 0.25

#: extra diagnostic keys after DIAGNOSTIC_KEYS, in this order
EXTRA_DIAGNOSTIC_KEYS = ("dropped_obstacles", "rejected_messages", "published_plans", "plan_start_s",
                         "min_clearance_m", "trigger", "codegen", "builds", "stale_messages", "internal_errors",
                         "last_rejection", "goal", "lifecycle")

#: what a rejection text names, for throttling its warnings per kind (the rest are bad values)
_REJECTION_KINDS = ("frame_id", "max_obstacle_speed", "max_velocity_variance", "max_cloud_points",
                    "workspace_radius_m", "max_travel_time_s", "pointcloud:")


class NodeStatus(str, Enum):
    """The ``status`` value of the node's diagnostics besides a plan's own solver status."""

    UNCONFIGURED = "unconfigured"
    BUILDING = "building"
    BUILD_FAILED = "build_failed"
    READY = "ready"
    INACTIVE = "inactive"
    PLANNING = "planning"
    SEARCHING = "searching"
    WAITING_FOR_GOAL = "waiting_for_goal"
    GOAL_REACHED = "goal_reached"
    ROBOT_IN_OBSTACLE = "robot_in_obstacle"
    GOAL_IN_OBSTACLE = "goal_in_obstacle"
    WARM_FAILED = "warm_failed"
    REFUSED = "refused"
    RISK_UNATTAINABLE = RISK_UNATTAINABLE
    ERROR = "error"


def budget_label(budget: dict) -> str:
    """The ``budget`` value of the diagnostics: ``time F`` or ``risk P`` (``budget``: its ``kind`` and
    ``value``)."""
    return f"{budget['kind']} {budget['value']:g}"


def _nan_values() -> dict[str, str]:
    return dict.fromkeys(DIAGNOSTIC_KEYS, "nan")


class Reporter:
    """The diagnostics and warnings of one node; ``state()`` gives the node's part of the counters
    (published_plans, codegen, builds, goal, lifecycle) and ``clock()`` its time, s."""

    def __init__(self, node: Node, status_name: str, state: Callable[[], dict[str, str]],
                 clock: Callable[[], float]) -> None:
        self._node = node
        self.status_name = status_name
        self._state = state
        self._clock = clock
        self._pub = node.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        self._loggers: dict[str, RcutilsLogger] = {}
        self.reset()

    def reset(self) -> None:
        """Counters and the last status as after start-up."""
        self.rejected_messages = 0
        #: obstacle estimates rejected for a stamp older than obstacle_timeout_s or too far ahead
        self.stale_messages = 0
        #: exceptions caught in a callback (a bug, never an input's fault): reported, never fatal
        self.internal_errors = 0
        self.last_rejection = ""
        #: the latest rejection texts, newest last
        self.rejections: deque[str] = deque(maxlen=32)
        self.dropped_obstacles = 0
        #: ~/make_plan requests answered with an empty path
        self.refused_requests = 0
        #: the last diagnostic status (level, status key, message) and its values
        self.last_status: tuple[bytes, str, str] = (OK, NodeStatus.UNCONFIGURED.value, "")
        self.last_values: dict[str, str] = {}
        self.last_trigger = ""
        #: the published plan last reported (:meth:`plan` at OK): its clearance and start, s. They are the
        #: reporter's own, not the node's, so that a status republished before the next plan's report
        #: pairs the figures it carries with the start of the plan they are of
        self.last_clearance: float | None = None
        self.last_plan_start: float | None = None
        #: the idle state last reported (None: report the next one)
        self.last_state: str | None = None
        self._last_time = -math.inf

    # ------------------------------------------------------------------ warnings
    def warn(self, kind: str, text: str) -> None:
        """A warning throttled per kind (rejected frame, invalid value, dropped obstacles, ...).

        rclpy throttles per call site and logger object, so each kind logs through its own child
        logger (``rcs_planner.<kind>``).
        """
        if kind not in self._loggers:
            self._loggers[kind] = self._node.get_logger().get_child(kind)
        self._loggers[kind].warning(text, throttle_duration_sec=WARN_THROTTLE_S)

    def reject(self, text: str) -> None:
        """Count and warn about a rejected message (throttled per topic and kind of reason); the
        text names the topic, the track and the field or the parameter that refused it."""
        self.rejected_messages += 1
        self.last_rejection = text
        self.rejections.append(text)
        topic = text.split(":", 1)[0]
        kind = next((k for k in _REJECTION_KINDS if k in text), "value")
        self.warn(f"rejected_{topic}_{kind}", text)

    def stale(self, topic: str, who: str, stamp: float, now: float, timeout: float, max_future: float) -> bool:
        """True (counted, warned) when an estimate on ``topic`` (``who``: the message or track) is stamped
        more than ``timeout`` before or ``max_future`` after ``now``; an unstamped message (0) is seen now.
        The warnings are throttled per topic, so that a stale cloud hides no stale track; the reason is
        also the diagnostics' ``last_rejection``."""
        if stamp <= 0.0:
            return False
        age = now - stamp
        if age > timeout:
            why = f"stamped {age:.3f} s ago, more than obstacle_timeout_s = {timeout:g} s"
        elif -age > max_future:
            why = f"stamped {-age:.3f} s ahead of the node's clock, more than max_future_s = {max_future:g} s"
        else:
            return False
        self.stale_messages += 1
        # the diagnostics keep the reason: the warning may be throttled behind an earlier one
        self.last_rejection = f"{who}: {why}; rejected"
        self.warn(f"stale_stamp_{topic}", self.last_rejection)
        return True

    def shutting_down(self, exc: Exception) -> bool:
        """Whether ``exc`` is the context's shutdown (SIGINT, SIGTERM) and not an error: rclpy's signal
        handler shuts it down at any moment, also between a check that it is up and a publish, which
        then raises RCLError (a RuntimeError)."""
        return isinstance(exc, RuntimeError) and not rclpy.ok(context=self._node.context)

    def guarded(self, name: str, callback: Callable) -> Callable:
        """``callback`` that reports an exception (throttled warning, ERROR on /diagnostics, the
        ``internal_errors`` counter) instead of raising it into the executor, which would end the
        process; the last good plan stays. The shutdown is no error (:meth:`shutting_down`)."""

        def run(*args) -> None:
            try:
                callback(*args)
            except Exception as exc:  # the process must survive any input
                if self.shutting_down(exc):
                    return
                self.internal_errors += 1
                text = f"{name}: {type(exc).__name__}: {exc}"
                self.warn("internal_error", f"{text}; keeping the last plan")
                try:
                    values = dict(self.last_values) or _nan_values()
                    values["status"] = NodeStatus.ERROR.value
                    self.publish(ERROR, NodeStatus.ERROR.value, text, values, self._clock())
                except Exception:  # reporting must not raise either
                    pass

        return run

    # ------------------------------------------------------------------ diagnostics
    def extra_values(self) -> dict[str, str]:
        """The counters and the last plan's figures, current at each call."""
        values = self._state()
        values.update({
            "dropped_obstacles": str(self.dropped_obstacles),
            "rejected_messages": str(self.rejected_messages),
            "plan_start_s": f"{self.last_plan_start:.9f}" if self.last_plan_start is not None else "nan",
            "min_clearance_m": f"{self.last_clearance:.6g}" if self.last_clearance is not None else "nan",
            "trigger": self.last_trigger,
            "stale_messages": str(self.stale_messages),
            "internal_errors": str(self.internal_errors),
            "last_rejection": self.last_rejection[:300],
        })
        return {key: values[key] for key in EXTRA_DIAGNOSTIC_KEYS}

    def publish(self, level: bytes, key: str, message: str, values: dict[str, str], now: float) -> None:
        """Send one status with ``values`` and the current counters."""
        values = dict(values)
        values.update(self.extra_values())
        self.last_status = (level, key, message)
        self.last_values = values
        self._pub.publish(diagnostics_status(self.status_name, level, message, values, now,
                                             hardware_id=self._node.get_fully_qualified_name()))
        self._last_time = now

    def plan(self, plan: Plan, level: bytes | None, message: str, now: float, info: dict,
             status: str | None = None, searching: dict | None = None) -> None:
        """Report a plan's figures (and its budget); ``level`` None: the plan's own level.
        ``searching``: the budget (``{"kind": "time" | "risk", "value": F or P}``) of the search still
        running that published the plan, which has no budget report yet (``budget_status``
        ``searching``; ``weight`` the plan's own)."""
        msg = diagnostics_from_plan(plan, self.status_name, level=level, message=message,
                                    obstacles=info["obstacles"], mode=info["mode"], weight=info["weight"],
                                    stamp_s=now)
        first = msg.status[0]
        values = {kv.key: kv.value for kv in first.values}
        if status is not None:
            values["status"] = status
        level_out = first.level
        if searching is not None:  # the weight of this plan's penalty, not the parameter's
            weight = ((plan.settings or {}).get("risk") or {}).get("weight", info["weight"])
            values.update(budget=budget_label(searching), budget_status=NodeStatus.SEARCHING.value,
                          weight=f"{float(weight):.6g}")
        elif plan.budget:
            b = plan.budget
            values.update(weight=f"{b['weight_used']:.6g}", budget=budget_label(b),
                          budget_status=b["status"], nominal_travel_time_s=f"{b['nominal_travel_time']:.6g}",
                          budget_solves=str(b["solves"]), budget_time_limited=str(b["time_limited"]).lower(),
                          obstacle_weights=b["obstacle_weights"],
                          track_relevance=str(b["track_relevance"]).lower(),
                          relevance_spread=f"{b['relevance_spread']:g}", track_width=f"{b['track_width']:g}")
            if plan.travel_time_bound is not None:  # this plan's own: a warm re-solve keeps the arrival time
                values["travel_time_bound_s"] = f"{plan.travel_time_bound:.6g}"
            if b["obstacle_weight_factors"] is not None:
                values["obstacle_weight_factors"] = " ".join(
                    f"{oid or i}:{f:.3g}" for i, (oid, f) in enumerate(zip(b["obstacle_ids"],
                                                                          b["obstacle_weight_factors"])))
            if b.get("time_weights"):  # fitted to a path: their count and spacing
                step = b['time_weight_step']
                values["time_weights"] = f"{len(b['time_weights'][0])} per obstacle, every {step:.3g} s"
            if b["status"] == RISK_UNATTAINABLE and level == OK:
                values["status"] = NodeStatus.RISK_UNATTAINABLE.value
                level_out = WARN
                message = f"{message}; no plan reaches P_c <= {b['value']:g}: the safest found"
        self.last_trigger = info["trigger"]
        if level == OK:  # a published plan (``now`` is its start)
            self.last_clearance, self.last_plan_start = plan.min_clearance, now
        self.last_state = None
        self.publish(level_out, values.get("status", plan.status.value), message, values, now)

    def problem(self, level: bytes, key: str, message: str, now: float, info: dict) -> None:
        """Report why a plan could not be made (and warn)."""
        values = _nan_values()
        values.update(status=key, obstacles=str(info["obstacles"]), mode=info["mode"],
                      weight=f"{float(info['weight']):.6g}")
        self.last_trigger = info["trigger"]
        self.last_state = None
        self.publish(level, key, message, values, now)
        self.warn(key, message)

    def state(self, level: bytes, key: str, message: str, now: float, obstacles: int, mode: str,
              weight: float) -> None:
        """Report an idle state once when it begins (the heartbeat repeats it)."""
        if self.last_state == key:
            return
        self.last_state = key
        values = _nan_values()
        values.update(status=key, obstacles=str(obstacles), mode=mode, weight=f"{weight:.6g}")
        self.last_trigger = ""
        self.publish(level, key, message, values, now)

    def unconfigured(self, message: str, now: float) -> None:
        """Report a failed configuration (ERROR)."""
        self.publish(ERROR, NodeStatus.UNCONFIGURED.value, message,
                     _nan_values() | {"status": NodeStatus.UNCONFIGURED.value}, now)

    def refused_request(self, reason: str, now: float) -> None:
        """Count, warn and report (WARN) a ~/make_plan request answered with an empty path."""
        self.refused_requests += 1
        self.last_rejection = reason
        self.warn("make_plan", reason)
        values = dict(self.last_values) or _nan_values()
        self.publish(WARN, values.get("status", NodeStatus.READY.value), reason, values, now)

    def heartbeat(self) -> None:
        """Republish the last status, with current counters, when nothing was published for a period."""
        now = self._clock()
        if not self.last_values or now - self._last_time < 0.9 * DIAGNOSTICS_PERIOD_S:
            return
        level, key, message = self.last_status
        self.publish(level, key, message, self.last_values, now)
