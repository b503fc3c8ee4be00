"""The text of RESULTS.md for the multi-obstacle trade-off: the reductions within the time budget, the
comparison with the paper, and what the risk limit, the budget plans and the budget study show."""

from __future__ import annotations

import math

from rcs_planner.planning.budget import BOUNDED_LADDER, FIT_PASSES, HALVE_FROM
from rcs_planner.planning.budget_variants import SEARCH_SPREAD, SEARCH_TRACK_WIDTH
from rcs_planner.planning.limit import polish_stages
from rcs_planner.planning.scene import TRACK_WIDTH
from rcs_planner.tools.experiments.common import (
    FRONT_FACTORS,
    PAPER_REDUCTION,
    TIME_BUDGET,
    TOUCHING_M,
    metres,
    pct,
    same_as_nominal,
    span,
)


def _track(budget: dict) -> str:
    """How a budget plan's track relevance is named in the prose: none, the default, or its width."""
    if not budget["track"]:
        return ""
    width = budget.get("width", TRACK_WIDTH)
    return ", track relevance" + (f" (W = {width:g})" if width != TRACK_WIDTH else "")


def _polish_stages() -> str:
    """The stages of the limit search's stochastic polish, in words."""
    return ", then ".join(f"{trials} trials on {count} free waypoints" for count, _share, trials in polish_stages())


def prose(h: dict) -> str:
    """The RESULTS.md text of the multi-obstacle trade-off, from its headline numbers."""
    head = h["headline"]
    parts, beyond = [], []
    for n, v in head.items():
        m = v["methods"]
        parts.append(f"N = {n}: RCS {pct(m['rcs']['reduction'])}, inflation {pct(m['inflation']['reduction'])}, "
                     f"naive {pct(m['constraint_sensitivity']['reduction'])}, DOC {pct(m['doc']['reduction'])}")
        u = m["rcs"].get("unbounded")
        if u and not math.isnan(u["T"]):
            beyond.append(f"{pct(u['reduction'])} at +{100 * (u['T'] / v['nominal']['T'] - 1):.1f}% t_f "
                          f"for N = {n}")
    small = {n: v["methods"]["rcs"]["reduction"] for n, v in head.items() if n in ("2", "3")}
    verdict = ""
    if small:
        verdict = (f"For N = 2 and 3 the paper reports a {pct(PAPER_REDUCTION)} reduction; we measure "
                   + " and ".join(f"{pct(x)} (N = {n})" for n, x in small.items())
                   + (", well short of it. " if max(small.values()) < PAPER_REDUCTION - 0.05 else ". "))
    if beyond:
        verdict += ("Without the time budget the largest RCS reductions in the sweep are " + "; ".join(beyond)
                    + ". ")
    wins = [n for n, v in head.items() if v["methods"]["rcs"]["reduction"] > v["methods"]["inflation"]["reduction"]]
    losses = [n for n in head if n not in wins]
    if wins and losses:
        compare = (f"Within the budget RCS does better than the constant inflation of the safe distance for "
                   f"N = {', '.join(wins)} and not for N = {', '.join(losses)}. ")
    elif wins:
        compare = "Within the budget RCS does better than the constant inflation of the safe distance for every N. "
    else:
        compare = "Within the budget RCS does not do better than the constant inflation of the safe distance. "
    naive = [r for r in h["rows"] if r["method"] == "constraint_sensitivity" and r["status"] == "solved"]
    naive_text = ""
    if naive:
        above = sum(r["P_c"] > head[str(r["N"])]["nominal"]["P_c"] for r in naive)
        clearance = max(r["min_clearance"] for r in naive)
        naive_text = (
            ("The naive S_g penalty saturates as on the single obstacle: all its plans touch the constraint "
             if clearance < TOUCHING_M else "The naive S_g penalty's plans ")
            + f"(largest clearance {metres(clearance)} m), and {above} of its "
            f"{len(naive)} plans have a higher P_c than the nominal one. "
        )
    doc = [r for r in h["rows"] if r["method"] == "doc" and r["status"] == "solved"]
    nominal_doc = all(same_as_nominal(r, head[str(r["N"])]["nominal"]) for r in doc)
    doc_note = (f"DOC penalises S, the state's sensitivity (largest |S| found {h['doc_S_max']:.1g}; the agent's "
                "dynamics do not involve the obstacle speeds), "
                + ("so it returns the nominal plan for every weight and reduces nothing." if nominal_doc else
                   "and its plans differ from the nominal ones; see the table."))
    return (
        "P_c exact (obstacle speed variance 0.1, see below); plans "
        f"with max_starts = {h['max_starts']}; RCS alpha in {{{', '.join(f'{w:g}' for w in h['weights'])}}}, "
        f"naive alpha in {{{', '.join(f'{w:g}' for w in h.get('naive_weights', h['weights']))}}}, inflation delta in "
        f"{{{', '.join(f'{d:g}' for d in h['deltas'])}}} m. Best P_c reduction relative to the nominal plan "
        f"(alpha = 0) among the plans with t_f at most {pct(TIME_BUDGET)} above nominal: "
        + "; ".join(parts) + ". " + verdict + compare + prose_limits(h)
        + "The paper's multi-obstacle layout is not available; the reference files are a reconstruction "
        "(obstacle i of N at x = 30 i / (N + 1), 5 m off the axis on alternating sides, moving towards it at "
        "0.25 m/s), so the two set-ups need not be the same. "
        + naive_text + doc_note
    )


#: the sets of layouts of the budget study beyond the reference scenes, by their key in the headline
LAYOUT_SETS = {
    "tuned": "layouts the budget search was tuned on beyond the reference ones ({names}; made as layouts it had "
             "never seen, but the search's settings were since chosen with them in view)",
    "held_out": "layouts held out from the budget search's design ({names}: used to choose none of its "
                "settings, though some settings were tried after a look at their results; "
                "`budget_study.held_out_layouts` says when each was fixed, and what was seen of them before a "
                "change)",
    "unseen": "layouts fixed after every setting of the budget search was chosen ({names}: no search had run on "
              "them before; `budget_study.unseen_layouts` names the seven changes since, chosen on the reference and "
              "tuned-on layouts)",
}


def _short_of(share: float, decimals: int, target: float = 0.9) -> str:
    """A share below ``target`` as a percentage with at least ``decimals`` decimals, and as many more
    (up to 4) as it takes to read below the target: 0.8997 is 89.97, not 90.0."""
    for d in range(decimals, 5):
        text = f"{100 * share:.{d}f}"
        if float(text) < 100 * target:
            return text
    return text


def _layout_set(layouts: list[list[dict]], what: str) -> str:
    """The sentence on one set of layouts: the share of the limit's reduction at +10% and +20%, the
    cases below 90%, and the count over all the budgets of the table; empty without rows."""
    rows = [r for scene_rows in layouts for r in scene_rows if r["share"] == r["share"]]
    ok = [r for r in rows if r["budget"] in (1.1, 1.2)]
    if not ok:
        return ""
    names = ", ".join(dict.fromkeys(r["label"] for r in rows))
    low = "; ".join(f"{r['label']} at +{(r['budget'] - 1) * 100:.0f}%: {_short_of(r['share'], 1)}%" for r in ok
                    if r["share"] < 0.9)
    shares = [r["share"] for r in ok]
    reach = span([100 * s for s in shares], 0)
    if min(shares) < 0.9:  # the low end as it is, not rounded up to the target
        reach = f"{_short_of(min(shares), 0)}-{100 * max(shares):.0f}"
    return (f"On {len(layouts)} {what.format(names=names)}, the time-budget plans reach "
            f"{reach}% of the limit's reduction at +10% and +20% "
            f"({sum(r['share'] >= 0.9 for r in ok)} of {len(ok)} cases at 90% or more"
            + (f"; below it: {low}" if low else "") + f"; {sum(r['share'] >= 0.9 for r in rows)} of {len(rows)} "
            "over all the budgets of the table).")


def prose_limits(h: dict) -> str:
    """What the risk limit, the time-budget plans, the sigma = 0.1 reading and the other layouts (tuned on,
    held out and unseen) show."""
    head = h["headline"]
    if not all("limit" in v for v in head.values()):
        return ""
    out = [
        "Method: the collision probability is exact (`rcs_planner.planning.exact_risk`): an obstacle with one "
        "uncertain "
        "velocity component u ~ N(0, sigma^2) collides with the plan, during a stay of the agent in the strip "
        "across the obstacle's uncertain direction, for one interval of u; the intervals of all stays are merged "
        "and their Gaussian mass taken, and obstacles are independent. The Monte Carlo check agrees with it within "
        "3 standard errors on random paths (a test). The *limit* is the lowest exact P_c found among full-speed "
        "paths within the time budget: a scan of one-swing paths (lateral offset, where the swing starts and ends) "
        "then a coordinate search on 9 free lateral waypoints, always scaled to use the whole budget, and another on "
        "17, started from that path and from the time-budget plan of that budget (itself a candidate). Where every "
        "obstacle keeps to a track across the start-goal axis, as here, a search over the strip crossings adds a "
        "path: each obstacle's strip is then a band of the axis and its P_c depends only on how the path crosses "
        "that band, so dynamic programming over the lateral offset (0.25 m grid) and the time spent at each band's "
        "ends gives the safest polyline with straight crossings, optionally a detour between bands to cross later; "
        "it is polished with its corners and a corner on each track as free waypoints. Last, a seeded (1+1) "
        f"evolution strategy ({_polish_stages()}) starts from the best path; its fine stage lets the path cross "
        "each strip level and move sideways between the strips. The limit is the best "
        "path these searches find, so it is an upper estimate of the true limit, never above the budget plan's "
        "P_c. "
        "The *lower bound* holds for every path within the "
        "budget: every path crosses the track of each obstacle that moves only along its uncertain direction, and "
        "at the crossing (q, t) the obstacle collides for every u in an interval of width 2 r / t; the smallest "
        "Gaussian mass of that interval over the crossings the agent can reach in time bounds the obstacle's "
        "P_c from below. The time-budget plans (`rcs_planner.planning.budget`) keep the RCS regularizer as the "
        "cost and make the budget a constraint, t_f <= F T_nominal. They search alpha (1, 10, 100 and 1000, then "
        "on by factors of 10 for a chain that still leaves time unspent) and the homotopy class for "
        "two weightings of the obstacles in Q (the variant `risk.obstacle_weights`): `uniform`, Q = alpha I as in "
        "the paper, and `crossing_time`, obstacle i weighted by (T/2 / t_i)^3 where t_i is when the straight run "
        "passes it (the penalty of a passage grows like t^2, its collision probability falls like 1 / t). The "
        "chains start from the planner's multi-start, from swings to either side, and from a guide: the safest "
        "open-loop path of a quick limit search within the budget (the search above on a coarse grid, without "
        "the strip crossings and the evolution strategy, `GUIDE_SEARCH`), which puts a chain in the homotopy "
        f"class the exact P_c favours. From alpha = {BOUNDED_LADDER[HALVE_FROM]:g} on, "
        "only the better half of the unguided chains (by exact P_c) climbs each rung. The quick search then runs "
        "again, seeded with the best plan, and when it finds a safer path one more guided chain per weighting "
        "starts from it. Then the limit search above without its evolution strategy runs, seeded with the best "
        "plan, and for each relevance (below) the search fits time-varying obstacle weights to its path (the "
        "variant `risk.time_weights`: the penalty of obstacle i at time t times m_i(t)^2, m_i linear between "
        "the plan's knot times; `rcs_planner.planning.penalty.fit_time_weights`). The fit is inverse optimal "
        "control: the least-squares solution of the KKT equations of the problem at that path, in nonnegative "
        "weights and in multipliers of the speed bound bounded below; one solve from the path then finds the "
        "RCS optimum of those weights near it (section 7 tests which paths such weights can make). The fit is "
        f"inexact, so that optimum misses the path; the search fits and solves {FIT_PASSES - 1} times more, "
        "each time to the last target moved by the last miss (`FIT_PASSES`, a step of iterative learning control: were "
        "the miss the same for the moved target, its optimum would be the path). From the best plan, "
        "a coordinate search then sets a weight factor per obstacle (the variant `risk.obstacle_weight_factors`, Q = "
        "alpha diag(w_i f_i)), each pass visiting the obstacles by their own exact P_c along the plan it starts from, "
        "highest first, keeping a change when the exact P_c falls, and running until its step is spent or the bound on "
        "solves is reached. Then the limit search and the fits run again, seeded with the new best plan, and the "
        "coordinate search runs from the best of their plans; such rounds go on while one finds a safer plan "
        "(`fit_rounds`). The same search runs from the best plan of the guided chains when that is another path, and "
        "with the solves those searches leave, shared, "
        "from the best plan of each other relevance "
        "(below), since the better start before the search is not always the better one after it. Each "
        "weighting is searched with three relevances. The paper's; the track relevance (the variant "
        "`risk.track_relevance`), "
        f"S_r = diag(w rho(g)) S_g, where w = exp(-(d / (W r))^4), W = {TRACK_WIDTH:g}, falls off with the "
        "distance d of the path from the obstacle's track, the line its uncertain speed moves it along, so that "
        "an obstacle's sensitivity counts where a collision can happen and not where the path is merely near "
        f"the obstacle's nominal position; and a narrower track relevance (the variant `risk.track_width` W = "
        f"{SEARCH_TRACK_WIDTH:g}, which counts the sensitivity mostly while the path is in the obstacle's strip, "
        "where its collision probability grows with the time spent) with the spread relevance (the variant "
        f"`risk.relevance_spread` k = {SEARCH_SPREAD:g}), S_r = diag(w rho(g / s)) S_g with "
        "s = sqrt(1 + (k sigma t)^2), where sigma t is the spread of the obstacle's predicted position, so that "
        "the relevance fades over a distance that grows with the spread, as the obstacle's collision "
        "probability does.",
    ]
    for key in ("1.1", "1.2"):
        items = []
        for n, v in head.items():
            lim, bud = v["limit"].get(key), v["rcs_budget"].get(key)
            if lim is None or bud is None:
                continue
            share = bud["reduction"] / lim["reduction"] if lim["reduction"] > 0 else math.nan
            items.append(f"N = {n}: RCS {pct(bud['reduction'])} against the limit's {pct(lim['reduction'])} "
                         f"({pct(share)} of it; no path beats {pct(lim['lb_reduction'])}; "
                         f"{bud['weights']} weights{_track(bud)}"
                         f"{', spread relevance' if bud['spread'] else ''})")
        if items:
            out.append(f"Within +{(float(key) - 1) * 100:.0f}% t_f, the time-budget plans (`--time-budget`) "
                       "reach: " + "; ".join(items) + ".")
    shares = [v["rcs_budget"][k]["reduction"] / v["limit"][k]["reduction"] for v in head.values()
              for k in ("1.1", "1.2") if k in v["limit"] and v["limit"][k]["reduction"] > 0]
    if shares:
        met = sum(x >= 0.9 for x in shares)
        out.append(f"The target of 90% of the limit's reduction is met in {met} of these {len(shares)} cases.")
    dom = [n for n, v in head.items() if v.get("dominates_inflation")]
    rest = [n for n in head if n not in dom]
    gaps = "; ".join(f"N = {n} at +" + ", +".join(f"{(f - 1) * 100:.0f}" for f in head[n].get("front_gaps", []))
                     + "%" for n in rest if head[n].get("front_gaps"))
    steps = [round((f - 1.0) * 100) for f in FRONT_FACTORS]
    budgets = (f"within every budget from +0% to +{steps[-1]}% in steps of {steps[1] - steps[0]}% (a time-budget "
               f"plan at each from +{steps[0]}% on)")
    if dom:
        out.append("The RCS front (the weight sweep and the budget plans) reaches a P_c at most that of the radius "
                   f"inflation {budgets} for N = {', '.join(dom)}"
                   + (f", and not for N = {', '.join(rest)}" + (f" (inflation is lower: {gaps})" if gaps else "")
                      + "." if rest else "."))
    else:
        out.append("The RCS front (the weight sweep and the budget plans) does not reach the radius inflation's P_c "
                   f"{budgets} for any N" + (f" (inflation is lower: {gaps})." if gaps else "."))
    sd = [r for rows in h.get("sd01", []) for r in rows if r["budget"] == 1.1]
    if sd:
        out.append("With the sigma = 0.1 reading (`multi_n*_sd01.yaml`), within +10%: " + "; ".join(
            f"{r['label']}: RCS {pct(r['rcs_reduction'])} (limit {pct(r['limit_reduction'])})" for r in sd)
            + ". " + ("The paper's 95% is reached for " + ", ".join(
                r["label"] for r in sd if r["rcs_reduction"] >= PAPER_REDUCTION) if any(
                r["rcs_reduction"] >= PAPER_REDUCTION for r in sd) else "The paper's 95% is not reached") + ".")
    searches = [b for v in head.values() for b in v["rcs_budget"].values()] + [
        r for key in ("sd01", *LAYOUT_SETS) for rows in h.get(key, []) for r in rows]
    if searches:
        crossing = sum(b["weights"] == "crossing_time" for b in searches)
        out.append(f"The crossing-time weights give the chosen plan in {crossing} of the "
                   f"{len(searches)} budget searches of the tables of this section, the uniform weights in the "
                   f"others; the track relevance is on in {sum(b['track'] for b in searches)} of them, and the "
                   f"spread relevance in {sum(bool(b['spread']) for b in searches)}; the track width is "
                   f"{SEARCH_TRACK_WIDTH:g} in {sum(b.get('width') == SEARCH_TRACK_WIDTH for b in searches)}; "
                   f"time weights fitted to a path are in {sum(bool(b.get('time_weights')) for b in searches)}.")
    for key, what in LAYOUT_SETS.items():
        sentence = _layout_set(h.get(key, []), what)
        if sentence:
            out.append(sentence)
    return " ".join(out) + " "
