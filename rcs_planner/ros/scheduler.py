"""When the planner node plans: the replanning rules as a pure class on an injected clock.

:class:`ReplanScheduler` knows nothing of ROS. The node tells it what changed
(:meth:`~ReplanScheduler.changed`), asks it whether a plan is due
(:meth:`~ReplanScheduler.due`), starts one (:meth:`~ReplanScheduler.start`) when it is and the
planning worker is free, and reports the end (:meth:`~ReplanScheduler.finish`). The rules:

- **settle**: a message that may be part of a larger update (one track of a tracker's
  update) waits ``settle_s`` for the next one; every message restarts the wait, up to
  ``2 settle_s`` after the first. A complete input (a goal, a cloud snapshot, a parameter,
  a drift, an expiry) is due at once.
- **rate cap**: two plans start at least ``1 / rate_hz`` apart. A start that had nothing to plan
  (no goal yet: ``finish(ticket, "idle")``) does not count; one that could not plan (a problem
  reported: ``"skipped"``) does, so such reports stay rate-capped.
- **one at a time, newest data wins**: while a plan runs, changes only accumulate; the next
  plan starts from the newest data after it, and no request is ever queued. Every change
  advances a generation counter, so a running plan knows when newer data has superseded it.
- **start-up**: nothing is due before the problem is built (:meth:`~ReplanScheduler.ready`),
  and the first plan waits up to ``startup_wait_s`` for obstacle data (from its first
  trigger, and from start-up).
- **background cold plan**: after a warm re-solve fails, a cold multi-start is due at once
  (:meth:`~ReplanScheduler.request_cold`); it is dropped when a later plan succeeds.

Times are float seconds of the clock passed in (the node's clock, so sim time works).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Ticket:
    """One started plan: its kind, what triggered it and the data generation it starts from."""

    kind: str
    trigger: str
    generation: int
    started: float


@dataclass
class ReplanScheduler:
    """The replanning rules; see the module docstring."""

    clock: Callable[[], float]
    settle_s: float = 0.005
    rate_hz: float = 2.0
    startup_wait_s: float = 0.5
    #: data generation: advanced by every change
    generation: int = 0
    _reasons: set = field(default_factory=set)
    _dirty_since: float = math.inf
    _last_change: float = -math.inf
    _complete: bool = False
    #: the start of the last plan that counts against the rate cap (set when the plan ends)
    _last_start: float = -math.inf
    _running: Ticket | None = None
    _ready: bool = False
    _created: float = field(default=math.nan)
    _obstacles_seen: bool = False
    _cold: bool = False

    def __post_init__(self) -> None:
        self.configure(self.settle_s, self.rate_hz, self.startup_wait_s)
        if math.isnan(self._created):
            self._created = self.clock()

    # ---------------------------------------------------------------- inputs
    def configure(self, settle_s: float | None = None, rate_hz: float | None = None,
                  startup_wait_s: float | None = None) -> None:
        """Change the settle time, rate cap or start-up wait; raises ValueError for bad values."""
        if settle_s is not None:
            if not (math.isfinite(settle_s) and settle_s >= 0.0):
                raise ValueError(f"replan.settle_s: must be finite and >= 0, got {settle_s}")
            self.settle_s = float(settle_s)
        if rate_hz is not None:
            if not (math.isfinite(rate_hz) and rate_hz > 0.0):
                raise ValueError(f"replan_rate_hz: must be finite and > 0, got {rate_hz}")
            self.rate_hz = float(rate_hz)
        if startup_wait_s is not None:
            if not (math.isfinite(startup_wait_s) and startup_wait_s >= 0.0):
                raise ValueError(f"startup.wait_for_obstacles_s: must be finite and >= 0, got {startup_wait_s}")
            self.startup_wait_s = float(startup_wait_s)

    @property
    def period(self) -> float:
        """Shortest time between two plan starts, s."""
        return 1.0 / self.rate_hz

    def ready(self) -> None:
        """The problem is built: plans may start."""
        self._ready = True

    def changed(self, reason: str, complete: bool = False, obstacles: bool = False) -> None:
        """Record a change. ``complete``: the input is whole (a goal, a snapshot) and plans at once;
        otherwise it waits for the rest of its update. ``obstacles``: it carries obstacle data."""
        now = self.clock()
        self.generation += 1
        if not self._reasons:
            self._dirty_since = now
        self._reasons.add(reason)
        self._last_change = now
        self._complete = self._complete or complete
        self._obstacles_seen = self._obstacles_seen or obstacles

    def request_cold(self) -> None:
        """A warm re-solve failed: a cold multi-start is due as soon as the worker is free."""
        self._cold = True

    def clear(self) -> None:
        """Forget the pending changes (the goal was reached, say)."""
        self._reasons.clear()
        self._complete = False
        self._dirty_since = math.inf

    # ---------------------------------------------------------------- decisions
    @property
    def ready_flag(self) -> bool:
        """True once the problem is built (:meth:`ready`)."""
        return self._ready

    @property
    def busy(self) -> bool:
        """True while a plan runs."""
        return self._running is not None

    @property
    def pending(self) -> bool:
        """True when there are changes no plan has started from yet (or a cold plan is due)."""
        return bool(self._reasons) or self._cold

    def due(self) -> float | None:
        """The time at which the next plan may start, or None (nothing to do, not built, busy)."""
        if not self._ready or self.busy or not self.pending:
            return None
        if self._cold and not self._reasons:
            return self.clock()
        if self._complete:
            settled = self._last_change
        else:
            settled = min(self._last_change + self.settle_s, self._dirty_since + 2.0 * self.settle_s)
        if self._last_start == -math.inf and not self._obstacles_seen:
            # the first plan waits for obstacle data published together with the goal, or before
            settled = max(settled, max(self._created, self._dirty_since) + self.startup_wait_s)
        return max(settled, self._last_start + self.period)

    def start(self) -> Ticket | None:
        """Start the due plan (None when none is due now): a ``cold`` or a ``warm`` one."""
        due = self.due()
        now = self.clock()
        if due is None or due > now:
            return None
        kind = "cold" if self._cold else "warm"
        trigger = ", ".join(sorted(self._reasons)) if self._reasons else "warm re-solve failed"
        ticket = Ticket(kind, trigger, self.generation, now)
        self._running = ticket
        self._cold = False
        self.clear()
        return ticket

    def finish(self, ticket: Ticket, outcome: str) -> None:
        """The plan of ``ticket`` ended: ``solved``, ``failed`` (a cold plan follows when it was a
        warm one), ``kept`` (failed, but the last plan stays; a cold plan follows), ``skipped`` (not planned, a
        problem reported) or ``idle`` (nothing to plan: the start does not count against the rate cap)."""
        if self._running is ticket:
            self._running = None
        # while a plan runs nothing is due, so its start need count only from its end; a background
        # cold plan after a failed warm one does not count either
        if outcome != "idle" and (ticket.kind == "warm" or ticket.trigger != "warm re-solve failed"):
            self._last_start = max(self._last_start, ticket.started)
        if outcome == "solved":
            self._cold = False
        elif ticket.kind == "warm" and outcome in ("failed", "kept"):
            self._cold = True

    def superseded(self, ticket: Ticket) -> bool:
        """True when data newer than the start of ``ticket`` has arrived."""
        return self.generation > ticket.generation

    def publishable(self, ticket: Ticket) -> bool:
        """Whether the result of ``ticket`` is published: a warm plan always (it is the newest plan
        there is), a background cold plan only if no newer data arrived while it ran."""
        return ticket.kind != "cold" or not self.superseded(ticket)
