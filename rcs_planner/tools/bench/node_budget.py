"""The node's time-budget search over DDS, for section 10 (``risk``): one ``rcs_planner.ros.node`` process
per obstacle count with ``risk.time_budget`` and ``risk.max_search_time_s`` set, timed from publishing the
reference scene's obstacles to the diagnostics that report the plan the search chose."""

from __future__ import annotations

import math
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rcs_planner.tools.bench.config import BenchConfig
from rcs_planner.tools.bench.dds import NodeProcess, node_rate, node_unavailable, private_domain
from rcs_planner.tools.bench.scenes import multi_scene
from rcs_planner.tools.bench.stats import log


@dataclass
class NodeBudgetRun:
    """One node's budget search for the reference scene of ``n`` obstacles."""

    n: int
    #: publishing the obstacles to the first plan (the search publishes the nominal plan at once), s
    first_plan_s: float = math.nan
    #: publishing the obstacles to the diagnostics that report the chosen plan, s
    chosen_s: float = math.nan
    #: plans received until then (the nominal plan, each better one, the chosen one)
    plans: int = 0
    #: the chosen plan's diagnostics: ``budget_solves``, ``budget_time_limited``, ``collision_probability``
    #: and ``collision_probability_method``
    solves: int = 0
    time_limited: str = ""
    collision_probability: float = math.nan
    method: str = ""
    error: str = ""


def node_budget_runs(cfg: BenchConfig, ns: tuple[int, ...], budget: float, max_search_time_s: float,
                     max_solves: int | None = None) -> dict[int, NodeBudgetRun]:
    """A node process per obstacle count in ``ns``, each with a time budget of ``budget`` times the nominal
    travel time, its search bounded to ``max_search_time_s`` (and ``max_solves``), with the node's other
    defaults (a quick run does not compile its functions); each run's error names why it was not
    measured."""
    reason = node_unavailable()
    if reason is not None:
        return {n: NodeBudgetRun(n, error=reason) for n in ns}
    rate = node_rate(cfg)
    extra = ("-p", f"risk.time_budget:={budget}", "-p", f"risk.max_search_time_s:={max_search_time_s}",
             *(("-p", f"risk.max_solves:={max_solves}") if max_solves else ()),
             *(("-p", "solver.codegen:=false") if cfg.quick else ()))
    folder = Path(tempfile.mkdtemp(prefix="rcs_bench_budget_"))
    out = {}
    try:
        with private_domain(folder, 29) as (env, context):
            for n in ns:
                log(f"risk: the node's budget search over DDS, N = {n}")
                out[n] = _budget_run(cfg, n, rate, context, env, folder, extra, max_search_time_s)
    except Exception as exc:  # report it and keep the rest of the section
        return {n: out.get(n, NodeBudgetRun(n, error=f"{type(exc).__name__}: {exc}")) for n in ns}
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return out


def _budget_run(cfg: BenchConfig, n: int, rate: float, context: Any, env: dict, folder: Path,
                extra: tuple[str, ...], max_search_time_s: float) -> NodeBudgetRun:
    scene = multi_scene(n)
    run = NodeBudgetRun(n)
    node = NodeProcess(cfg, f"node_budget_n{n}", rate, context, env, folder, scene.agent.start, extra)
    h = node.harness
    try:
        run.error = node.wait_up("cloud")
        if run.error:
            return run
        seen = len(h.statuses)
        t_pub = h.publish_obstacles(list(scene.obstacles), "cloud")
        h.spin_for(0.05)
        h.publish_goal(scene.agent.goal)

        def chosen() -> tuple[float, dict[str, str]] | None:
            """The arrival and values of the first status that reports the search's chosen plan."""
            return next(((t, v) for t, v in h.statuses[seen:] if v.get("budget_status", "searching") != "searching"),
                        None)

        # the bound stops the search within one solve, one path priced or one fit after it; the rest is generous
        h.spin_until(lambda: chosen() is not None or node.proc.poll() is not None, max_search_time_s + 120.0)
        found = chosen()
        if found is None:
            run.error = "no chosen plan reported"
            return run
        arrival, values = found
        run.chosen_s = arrival - t_pub
        run.first_plan_s = h.plans[0][0] - t_pub if h.plans else math.nan
        run.plans = sum(1 for t, _stamp in h.plans if t <= arrival)
        run.solves = int(values.get("budget_solves", "0"))
        run.time_limited = values.get("budget_time_limited", "")
        run.collision_probability = float(values.get("collision_probability", "nan"))
        run.method = values.get("collision_probability_method", "")
        return run
    finally:
        node.close()
