"""The budget study of the multi-obstacle trade-off: time-budget plans against the risk limit on the
sigma = 0.1 reading of the reference scenes, on the layouts the budget search was tuned on beyond the
reference ones (:func:`tuning_layouts`), on layouts held out from its design
(:func:`held_out_layouts`), and on layouts fixed after its last change (:func:`unseen_layouts`)."""

from __future__ import annotations

import math
from typing import Sequence

from rcs_planner.planning.budget import plan_within_budget
from rcs_planner.planning.limit import reduction_share, risk_limit
from rcs_planner.planning.planner import ScenePlanner, plan_risk
from rcs_planner.planning.scene import Agent, MonteCarloConfig, Obstacle, RiskConfig, Scene
from rcs_planner.tools.experiments.common import Context, Progress, scenario, write_table
from rcs_planner.tools.experiments.tasks import run_tasks


def nominal_reference(planner: ScenePlanner, scene: Scene) -> tuple[float, float]:
    """The exact P_c and the travel time of ``scene``'s nominal plan (no penalty): what its budget
    rows are measured against."""
    nominal = planner.plan(scene.with_risk(mode="none", weight=0.0))
    return plan_risk(scene, nominal), float(nominal.travel_time)


def budget_rows(planner: ScenePlanner, scene: Scene, factors: Sequence[float], label: str, group: str,
                reference: tuple[float, float]) -> list[dict]:
    """The time-budget plan and the limit of ``scene`` at each budget factor (exact P_c), measured
    against ``reference``, the scene's :func:`nominal_reference`; each row names its scene
    (``label``) and the set of layouts it belongs to (``group``)."""
    p0, t_nominal = reference
    out = []
    for factor in factors:
        found = plan_within_budget(planner, scene, time_budget=factor)
        p = plan_risk(scene, found.plan)
        # polished from the budget plan too, so that the limit is the best path known
        lim = risk_limit(scene, factor * t_nominal, seeds=[(found.plan.t, found.plan.positions)])
        red = 1.0 - p / p0 if p0 > 0 else math.nan
        lim_red = 1.0 - lim.collision_probability / p0 if p0 > 0 else math.nan
        out.append({"label": label, "group": group, "budget": factor, "nominal_P_c": p0, "rcs_P_c": p,
                    "rcs_reduction": red,
                    "limit_P_c": lim.collision_probability, "limit_reduction": lim_red,
                    "share": reduction_share(p0, p, lim.collision_probability),
                    "lower_bound": lim.lower_bound, "alpha": found.weight_used,
                    "weights": found.obstacle_weights, "track": found.track_relevance,
                    "spread": found.relevance_spread, "width": found.track_width,
                    "time_weights": found.time_weights is not None, "solves": found.solves})
    return out


def _layout(name: str, obstacles: Sequence[Obstacle], agent: Agent | None = None) -> Scene:
    """A study layout of these obstacles: the agent from (0, 0) to (30, 0) at 1 m/s unless given,
    safe distance 1 m, alpha 0.33."""
    agent = agent or Agent(model="unicycle", start=(0.0, 0.0), goal=(30.0, 0.0), max_speed=1.0)
    return Scene(name=name, agent=agent, safe_distance=1.0, obstacles=tuple(obstacles), risk=RiskConfig(weight=0.33),
                 monte_carlo=MonteCarloConfig(samples=1000, seed=0))


def tuning_layouts() -> list[Scene]:
    """Crossing layouts beyond the reference ones: diagonal motion, faster obstacles, later start
    times, static obstacles, another heading of the robot (one uncertain velocity component each, so
    the exact P_c applies). They were made as layouts the planner had never seen, but the budget
    search's constants (its track widths, its bound on solves) were since chosen with them in view:
    the :func:`held_out_layouts` and the :func:`unseen_layouts` are layouts it was not tuned on."""
    return [
        _layout("diagonal", [Obstacle((8.0 + 7.0 * i, 6.0 * (-1) ** i), (0.15 * (-1) ** i, -0.25 * (-1) ** i),
                                      (0.0, 0.1), id=str(i)) for i in range(3)]),
        _layout("fast", [Obstacle((10.0 * (i + 1) - 2.0, 12.0 * (-1) ** i), (0.0, -0.5 * (-1) ** i), (0.0, 0.1),
                                  id=str(i)) for i in range(3)]),
        _layout("late", [Obstacle((6.0 + 6.0 * i, 8.0 * (-1) ** i), (0.0, -0.25 * (-1) ** i), (0.0, 0.1), id=str(i))
                         for i in range(4)]),
        _layout("static", [Obstacle((10.0, 2.5), (0.0, 0.0), (0.0, 0.1), id="s0"),
                           Obstacle((20.0, -2.5), (0.0, 0.0), (0.0, 0.1), id="s1"),
                           Obstacle((15.0, 5.0), (0.0, -0.3), (0.0, 0.1), id="c0")]),
        _layout("heading", [Obstacle((8.0 + 7.0 * i, 8.0 + 5.0 * (-1) ** i), (0.25, 0.0), (0.1, 0.0), id=str(i))
                            for i in range(3)],
                agent=Agent(model="unicycle", start=(0.0, 0.0), goal=(21.0, 21.0), max_speed=1.0)),
    ]


def held_out_layouts() -> list[Scene]:
    """Crossing layouts held out from the budget search's design, one uncertain velocity component
    each. The first four were fixed before the search's latest changes, the time weights among them,
    and used once, to reject a candidate change: six obstacles 4 m apart; a safe distance and a speed variance of each
    obstacle's own; every obstacle from the same side; an oblique start-goal line with obstacles
    moving along x. The last four were fixed before the time weights fitted to a path
    (``risk.time_weights``) were tried on them: larger safe distances; speeds from 0.15 to 0.4 m/s;
    a longer way past seven obstacles; variances from 0.05 to 0.2. No setting of the search was chosen
    on any of them. The bound of 450 solves was chosen on the reference and tuned-on layouts alone,
    but after these layouts' results with 300 were known (``crowd`` at +10%: 89.7% of the limit's
    reduction, the one case below 90%). The factor search's finer last step
    (:data:`rcs_planner.planning.budget.FACTOR_STEP_MIN`) was chosen on the reference and tuned-on
    layouts too, but it was tried after a look at how ``crowd``'s search at +10% spent its solves
    (its factor search from the best plan stopped at its step with solves left, which the next one
    spent without a safer plan). The passes of the fit of time weights
    (:data:`rcs_planner.planning.budget.FIT_PASSES`) were chosen on the reference and tuned-on layouts
    alone, with no look at these. So were the rounds of fits and factor searches
    (:meth:`rcs_planner.planning.budget._Search.fit_rounds`), on how those layouts' searches spent
    their solves, but with the same look at ``crowd``'s search at +10% known from before, and the
    order of the factor search's passes after a kept change, and the halving of the chains from
    alpha = 10 on, both with no look at these."""
    oblique = Agent(model="unicycle", start=(0.0, 0.0), goal=(24.0, -12.0), max_speed=1.0)
    speeds = (0.15, 0.4, 0.2, 0.35)
    return [
        _layout("crowd", [Obstacle((5.0 + 4.0 * i, (7.0 + i % 3) * (-1) ** i),
                                   (0.0, -(0.25 + 0.05 * (i % 3)) * (-1) ** i), (0.0, 0.1), id=str(i))
                          for i in range(6)]),
        _layout("radii", [Obstacle((8.0, 8.0), (0.0, -0.3), (0.0, 0.05), id="a", radius=0.6),
                          Obstacle((15.0, -7.0), (0.0, 0.25), (0.0, 0.1), id="b", radius=1.5),
                          Obstacle((23.0, 9.0), (0.0, -0.3), (0.0, 0.2), id="c", radius=1.0)]),
        _layout("same_side", [Obstacle((8.0 + 7.0 * i, 8.0), (0.0, -(0.3 - 0.05 * i)), (0.0, 0.1), id=str(i))
                              for i in range(3)]),
        _layout("oblique", [Obstacle((4.0, -3.0), (0.3, 0.0), (0.1, 0.0), id="0"),
                            Obstacle((16.0, -6.0), (-0.3, 0.0), (0.1, 0.0), id="1"),
                            Obstacle((12.0, -9.0), (0.3, 0.0), (0.1, 0.0), id="2")], agent=oblique),
        _layout("wide", [Obstacle((7.0 + 5.0 * i, 9.0 * (-1) ** i), (0.0, -0.3 * (-1) ** i), (0.0, 0.1), id=str(i),
                                  radius=1.5) for i in range(4)]),
        _layout("speeds", [Obstacle((6.0 + 6.0 * i, v * (6.0 + 6.0 * i) * (-1) ** i), (0.0, -v * (-1) ** i),
                                    (0.0, 0.1), id=str(i)) for i, v in enumerate(speeds)]),
        _layout("long", [Obstacle((5.0 + 5.0 * i, (8.0 + i % 2) * (-1) ** i), (0.0, -0.3 * (-1) ** i), (0.0, 0.1),
                                  id=str(i)) for i in range(7)],
                agent=Agent(model="unicycle", start=(0.0, 0.0), goal=(40.0, 0.0), max_speed=1.0)),
        _layout("variances", [Obstacle((9.0 + 7.0 * i, 7.0 * (-1) ** i), (0.0, -0.25 * (-1) ** i), (0.0, var),
                                       id=str(i)) for i, var in enumerate((0.2, 0.05, 0.2))]),
    ]


def unseen_layouts() -> list[Scene]:
    """Crossing layouts fixed after every setting of the budget search was chosen and after the
    :func:`held_out_layouts` were spent (their results, ``crowd``'s below 90% among them, were known).
    Only their nominal plans had been computed when they were fixed: each was to be kept if its
    nominal plan's exact P_c lay between 0.1 and 0.9, and all four did. No setting of the search was
    chosen with their results in view. The search changed seven times since: four times in how its
    factor searches spend their solves (no trial solved twice from the same plan; the search from the
    best plan runs until its step is spent before the others share the solves left; a finer last
    step; each pass in the order of the plan it starts from), once in the passes of its fit of time
    weights, once in rounds of fits and factor searches, and once in the halving of its chains (from
    alpha = 10 on), all chosen on the reference and tuned-on layouts. Static obstacles among
    crossing ones; obstacles that come from ahead across the axis, moving against the robot; five
    crossings, before and after the straight run passes; obstacles moving along the axis, which the
    robot overtakes, between two crossing ones."""
    oncoming = [Obstacle((1.4 * t, 0.25 * t * s), (-0.4, -0.25 * s), (0.0, 0.1), id=str(i))
                for i, (t, s) in enumerate(((10.0, 1), (16.0, -1), (22.0, 1)))]
    # (x, speed, how much later than the straight run it reaches the axis, s)
    staggered = [(6.0, 0.3, 2.0), (11.0, 0.25, -2.0), (16.0, 0.35, 3.0), (21.0, 0.2, -1.0), (26.0, 0.3, 0.0)]
    return [
        _layout("mixed", [Obstacle((7.0, 2.0), (0.0, 0.0), (0.0, 0.1), id="s0"),
                          Obstacle((15.0, -6.0), (0.0, 0.4), (0.0, 0.1), id="c0"),
                          Obstacle((20.0, -2.0), (0.0, 0.0), (0.0, 0.1), id="s1"),
                          Obstacle((25.0, 7.5), (0.0, -0.3), (0.0, 0.1), id="c1")]),
        _layout("oncoming", oncoming),
        _layout("staggered", [Obstacle((x, v * (x + d) * (-1) ** i), (0.0, -v * (-1) ** i), (0.0, 0.1), id=str(i))
                              for i, (x, v, d) in enumerate(staggered)]),
        _layout("overtake", [Obstacle((5.0, 1.5), (0.3, 0.0), (0.1, 0.0), id="o0"),
                             Obstacle((10.0, -6.0), (0.0, 0.3), (0.0, 0.1), id="c0"),
                             Obstacle((12.0, -1.5), (0.2, 0.0), (0.1, 0.0), id="o1"),
                             Obstacle((22.0, 6.5), (0.0, -0.3), (0.0, 0.1), id="c1")]),
    ]


def _layout_sets(ctx: Context) -> list[tuple[str, str, list[Scene]]]:
    """(headline key, set name, layouts) of each set beyond the sigma = 0.1 reading; none in a quick run."""
    return [("tuned", "tuned on", [] if ctx.quick else tuning_layouts()),
            ("held_out", "held out", [] if ctx.quick else held_out_layouts()),
            ("unseen", "unseen", [] if ctx.quick else unseen_layouts())]


def steps(ctx: Context, counts: Sequence[int]) -> int:
    """The progress steps of :func:`sweep`: one per scene."""
    return len(counts) + sum(len(layouts) for _key, _group, layouts in _layout_sets(ctx))


def sweep(ctx: Context, planner: ScenePlanner, counts: Sequence[int], factors: Sequence[float],
          progress: Progress) -> dict:
    """The budget rows of the sigma = 0.1 reading of each multi_n<N> scene and (not in a quick run) of
    the :func:`tuning_layouts`, the :func:`held_out_layouts` and the :func:`unseen_layouts`, one list per
    scene, by set; each scene's nominal plan, then each of its budgets, is a task of its own (:mod:`.tasks`)."""
    scenes = [("sd01", scenario(f"multi_n{n}_sd01"), f"N = {n}, sigma = 0.1", "sigma = 0.1", f"sd01 N={n}")
              for n in counts]
    for key, group, layouts in _layout_sets(ctx):
        scenes += [(key, scene, scene.name, group, f"{key} {scene.name}") for scene in layouts]
    out: dict = {"sd01": [], **{key: [] for key, _group, _layouts in _layout_sets(ctx)}}
    rows: list[dict] = []

    def done(index: int, result: list[dict]) -> None:
        rows.extend(result)
        if (index + 1) % len(factors) == 0:  # the scene's last budget
            key, _scene, _label, _group, detail = scenes[index // len(factors)]
            out[key].append(list(rows))
            rows.clear()
            progress.step(detail)

    # each scene's nominal plan once, then its budgets, each a task of its own
    references = run_tasks(ctx.executor, nominal_reference, planner, [(scene,) for _key, scene, *_rest in scenes])
    items = [(scene, (factor,), label, group, reference)
             for (_key, scene, label, group, _detail), reference in zip(scenes, references) for factor in factors]
    run_tasks(ctx.executor, budget_rows, planner, items, done)
    return out


def write_budget_table(ctx: Context, studies: Sequence[Sequence[dict]]) -> str:
    """results/multi_obstacle_budgets from the budget rows of each scene; returns the markdown."""
    study_rows = [dict(r, layout=r["label"]) for rows_ in studies for r in rows_]
    return write_table(ctx, "multi_obstacle_budgets", study_rows,
                       ["layout", "group", "budget", "nominal_P_c", "rcs_P_c", "rcs_reduction", "limit_P_c",
                        "limit_reduction", "share", "lower_bound", "alpha", "weights", "track", "spread", "width",
                        "time_weights", "solves"],
                       {"group": "layouts", "budget": "t_f budget [x nominal]", "nominal_P_c": "nominal P_c",
                        "rcs_P_c": "RCS P_c (time budget)", "rcs_reduction": "RCS reduction",
                        "limit_P_c": "limit P_c", "limit_reduction": "limit reduction",
                        "share": "RCS / limit reduction", "lower_bound": "lower bound P_c",
                        "alpha": "alpha chosen", "weights": "obstacle weights", "track": "track relevance",
                        "spread": "spread relevance k", "width": "track width W",
                        "time_weights": "time weights", "solves": "solves"})
