"""Independent tasks of an experiment (the budget searches, the turn test's cases), run in this process or, with
``rcs-experiments --jobs J``, in J worker processes.

A task is a module-level function ``fn(planner, *args)`` with picklable arguments and result. In
this process it gets the experiment's planner; in a worker, a planner of the same settings that
the worker keeps for its later tasks (so it builds each NLP once). The workers are spawned, not
forked: the experiment's process may have CasADi code generation running in threads. They find
compiled functions in the same cache (``RCS_PLANNER_CACHE``). Results come back in the order of
the tasks, so a table is the same with any number of jobs.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from typing import Any

from rcs_planner.planning.planner import PlannerSettings, ScenePlanner

#: a worker process's planners, by the repr of their settings
_PLANNERS: dict[str, ScenePlanner] = {}


def pool(jobs: int) -> Executor:
    """A pool of ``jobs`` spawned worker processes for :func:`run_tasks`."""
    if jobs < 2:
        raise ValueError(f"jobs: a pool needs at least 2 worker processes, got {jobs}")
    return ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"))


def _call(fn: Callable[..., Any], settings: PlannerSettings, args: tuple) -> Any:
    """In a worker: ``fn`` with this worker's planner of ``settings``, and ``args``."""
    key = repr(settings)
    if key not in _PLANNERS:
        _PLANNERS[key] = ScenePlanner(settings)
    return fn(_PLANNERS[key], *args)


def run_tasks(executor: Executor | None, fn: Callable[..., Any], planner: ScenePlanner,
              items: Sequence[tuple], done: Callable[[int, Any], None] | None = None) -> list:
    """``fn(planner, *item)`` for each of ``items``: here, one after the other, without an
    ``executor``; else in its workers (with planners of ``planner``'s settings). Returns the results
    in the order of ``items`` and calls ``done(index, result)`` in that order as they come."""
    results: list = []
    if executor is None:
        for index, item in enumerate(items):
            results.append(fn(planner, *item))
            if done is not None:
                done(index, results[-1])
        return results
    futures = [executor.submit(_call, fn, planner.settings, tuple(item)) for item in items]
    try:
        for index, future in enumerate(futures):
            results.append(future.result())
            if done is not None:
                done(index, results[-1])
    except BaseException:
        for future in futures:
            future.cancel()
        raise
    return results
