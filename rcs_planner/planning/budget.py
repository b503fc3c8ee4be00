"""Plans that meet a budget: the lowest-risk plan within a travel time, or the fastest within a risk.

The cost stays the RCS regularizer; a budget only chooses its weights (alpha, and for a time budget
one factor per obstacle) and the homotopy class. :func:`plan_within_budget` first plans the
nominal path (alpha = 0). Then it runs chains of solves, each warm-started from the previous one
of its chain (continuation in alpha): the planner's multi-start, and one chain from each swing to
either side of the start-goal line at 2, 4 and 6 safe distances
(:func:`rcs_planner.planning.guesses.swing_guesses`, the shape of the best open-loop paths on
crossing-obstacle layouts: homotopy classes the multi-start's continuation does not reach). A time
budget adds a guided chain: from the safest open-loop path that a quick exact-P_c search finds
within the budget (:meth:`_Search.guide`), which may pass each obstacle on another side, and after
the ladder a second guide: the same search seeded with the best plan so far. Then the limit search
without its stochastic polish (:data:`FIT_SEARCH`) runs from the best plan, and for each relevance
one solve starts from its path with time-varying obstacle weights fitted to it
(``risk.time_weights``, :func:`rcs_planner.planning.penalty.fit_time_weights`: the weights that make
that path as near an RCS optimum as they can; :meth:`_Search.fitted`), and again, :data:`FIT_PASSES`
times in all, with weights fitted to that path moved against where the last solve landed; a factor
search from such a plan keeps its time weights, and a safer plan it finds seeds the next round of
both. There is one set of chains for each variant of the penalty (:func:`variants`: the scene's own
first), and a chain that reaches the path of another of its set is dropped. The variants are each
per-obstacle weighting (``risk.obstacle_weights``) with each of three relevances
(:data:`budget_variants.RELEVANCES`): the paper's; the track relevance (``risk.track_relevance``, which counts an
obstacle's sensitivity where the path is near the obstacle's track, the line its uncertain speed
moves it along: where a collision can happen); and a narrower track relevance
(``risk.track_width``) with the spread relevance (``risk.relevance_spread``, which lets the
relevance fade over a distance that grows with the spread sigma t of the obstacle's predicted
position, as its collision probability does).
Every solved plan is priced by its exact collision probability
(:func:`rcs_planner.planning.planner.plan_risk_estimate`). The number of solves is bounded
(``max_solves``, :data:`MAX_SOLVES` by default) and reported.

- ``time_budget`` F: the plan of lowest P_c with t_f <= F * T_nominal. The budget is a constraint of
  the problem (``risk.travel_time_bound``), so each chain climbs :data:`BOUNDED_LADDER` and spends the
  whole budget on risk; a chain that still leaves time unspent at the top rung climbs on by factors of
  10, up to :data:`MAX_WEIGHT`. From rung :data:`HALVE_FROM` on, only the better half of the unguided
  chains climbs each rung (successive halving), and the solves saved go to the searches that follow.
  (Halving from alpha = 10 on lost the best chain of the chains alone in 2 of 18 layouts and budgets
  tried, and from alpha = 100 on in none; but with the fit rounds and factor searches that follow,
  from alpha = 10 on gave a safer plan than from alpha = 100 on in 5 of the 15 reference and tuned-on
  searches that reach the bound on solves at +5% to +30%, by up to 1.6e-4 in P_c (N = 10 at +10%), and
  a riskier one in none; over the study's 148 budget rows, 22 safer, by up to 1.6e-4, and one riskier,
  by 2.2e-7, N = 3 at +24%.) From the best plan, a coordinate search on a log scale sets one weight
  factor per obstacle (``risk.obstacle_weight_factors``): each factor in turn is multiplied and
  divided by a step (first :data:`FACTOR_STEP`), a change is kept when the exact P_c falls, and the
  step shrinks to its square root after a pass that kept nothing (a trial already solved from the same
  plan is not solved again: the pass after a kept change would repeat those that followed it). It runs
  from the best plan until its step is spent (or the bound on solves). Then the fit runs again, from
  the limit search seeded with the new best plan, and the factor search from the best of its plans, in
  rounds while one finds a safer plan (:meth:`_Search.fit_rounds`). (The factor searches after the
  first had given the final plan in 1 of the 15 reference and tuned-on searches that reach the bound,
  at +5% to +30%; the rounds gave a safer plan in 6 of them, by up to 4.7e-4 in P_c (N = 5 at sigma =
  0.1 and +5%), and a riskier one in none.) Then it runs in the same way from the guided chains' best
  when that is another path; then, with the solves those leave, shared, from the best plan of each
  other relevance (the factors reshape the penalties differently, and the better start before the
  search need not be the better one after it). (Halving the solves left between the first two starts
  cut the search from the best plan short on N = 10: finishing it first gave a safer plan in 6 of the
  12 reference and tuned-on searches tried that reach the bound, at +5% to +30%, and a riskier one in
  none; over the study's 148 budget rows, 16 safer and one riskier, N = 10 at sigma = 0.1 and +5%.)
  Which obstacle deserves how much of the penalty depends on when and how near the path passes it,
  which no fixed weighting captures on every layout. Each pass visits the factors by each obstacle's
  own P_c along the plan it starts from, highest first, so that a search the bound on solves cuts
  short has tried the obstacles that carry the risk. (In the scene's order, the reference and tuned-on
  layouts at +10% and +20% lost 0.39 points of the limit's reduction on N = 10 at +20%, 0.06 on N = 3
  at +20% and 0.02 on N = 5 at +10%, and gained 0.02 on N = 10 at +10%. In the order along the
  search's start plan for all its passes, instead of along the plan of the last kept change, 3 of the
  15 reference and tuned-on searches that reach the bound at +5% to +30% were riskier, by up to 5.7e-5
  in P_c (N = 5 at sigma = 0.1 and +5%), and none safer; over the study's 148 budget rows, 5 were
  safer, by up to 2.5e-4 (``staggered`` at +30%), 7 riskier and 136 the same.)
- ``risk_budget`` P: the fastest plan with P_c <= P, or the status ``risk_unattainable`` with the
  safest plan found. Each chain climbs :data:`LADDER` with a free final time, and between the last
  rung below the budget and the first within it the weight is refined by bisection on a log scale.

An ``on_progress`` callable is called, in the search's thread, with each plan that meets the budget
and is better than every one before it (a time budget: lower P_c, the nominal plan first; a risk
budget: faster): a caller can use a plan before the search ends. Its last plan is the result of a
search that meets its budget.

An ``interrupt`` callable, asked before every solve after the nominal plan, before each path its
limit searches price and before each fit of time weights, ends a search early (a planner node's goal
changed, or it shuts down): the result is then the best plan found so far, with the status
``interrupted``. A bound on the search's wall time (``max_time_s``, checked at the same points) ends
it the same way, but its best plan so far is the result, ``time_limited``. Between two checks there
is at most one solve, one path's pricing or one fit, so a search overruns its bound by at most about
one of them.
"""

from __future__ import annotations

import math
import time
from typing import Callable, Sequence

import numpy as np

from rcs_planner.core.solver import Guess
from rcs_planner.planning import budget_variants
from rcs_planner.planning.budget_chains import (
    Chain,
    fastest,
    halve,
    lowest,
    lowest_meeting,
    obstacles_by_risk,
    other_paths,
    risk_first,
    same_path,
    time_first,
)
from rcs_planner.planning.budget_options import check_risk_budget, check_search_time, check_time_budget
from rcs_planner.planning.budget_result import BudgetResult, budget_spec
from rcs_planner.planning.budget_variants import (
    TIME_WEIGHT_KEYS,
    VARIANT_KEYS,
    relevance_of,
    variant,
    variant_of,
    variants,
)
from rcs_planner.planning.exact_risk import exactly_computable
from rcs_planner.planning.guesses import path_guess, swing_guesses
from rcs_planner.planning.limit import RiskLimit, risk_limit
from rcs_planner.planning.penalty import fit_time_weights, precompensated
from rcs_planner.planning.plan import Plan
from rcs_planner.planning.planner import ScenePlanner, attach_risk
from rcs_planner.planning.scene import Scene

__all__ = ["INTERRUPTED", "MAX_SOLVES", "RISK_UNATTAINABLE", "BudgetResult", "budget_spec", "check_risk_budget",
           "check_search_time", "check_time_budget", "plan_within_budget"]

#: the default bound on a search's solves: the chains of the six penalty variants take about 150 on
#: N = 10 and the factor searches the rest (with 200, the layout ``late`` at +10% lost its best plan:
#: P_c 0.225 against 0.218; on the reference and tuned-on layouts at +10% and +20%, 450 instead of
#: 300 found a safer plan in 5 of 18 cases, by 0.15 to 0.42 points of the limit's reduction, and a
#: riskier one in none)
MAX_SOLVES = 450
#: the weights tried in turn by a risk budget's chains, after the nominal plan
LADDER = (0.03, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0)
#: the weights tried in turn by a time budget's chains, whose travel time is bounded by the budget
BOUNDED_LADDER = (1.0, 10.0, 100.0, 1000.0)
#: the largest weight a time budget's chain climbs to, by factors of 10 after the ladder, while it
#: leaves more than the share UNSPENT of the budget unspent
MAX_WEIGHT, UNSPENT = 1e6, 1e-3
#: the first step of the per-obstacle factors' coordinate search, and the step below which it stops
#: (steps 3, 1.73, 1.32 and 1.15. Stopping below 1.2, before the last of them, was riskier in 10 of
#: the 15 reference and tuned-on searches that reach the bound on solves at +5% to +30%, by up to
#: 7e-4 in P_c (N = 10 at sigma = 0.1 and +10%), the same in 3, and safer in 2: ``late`` at +5%, by
#: 3e-4, where the guided start, which the finer step leaves fewer solves, found the better plan, and
#: N = 5 at sigma = 0.1 and +30%, by 7e-7. Over the study's 148 budget rows, the finer step gave 100
#: safer plans and 8 riskier ones, the most N = 5 at +26%, by 1.3e-3.)
FACTOR_STEP, FACTOR_STEP_MIN = 3.0, 1.1
#: how far under the budget the travel time is bounded, so that the solver's tolerance keeps it
BOUND_MARGIN = 1e-6
#: lateral offsets of the swing guesses, in safe distances
SWING_OFFSETS = (2.0, 4.0, 6.0)
#: bisection steps of the weight after the ladder
BISECTIONS = 4
#: the quick search for the safest open-loop path within a time budget that guides the guided
#: chains (:func:`rcs_planner.planning.limit.risk_limit` on a coarse grid, without its
#: strip-crossing search and stochastic polish: their safer paths guided no safer plan on N = 5 at
#: +10% nor on N = 10 at +20%, and cost time)
GUIDE_SEARCH = {"offsets": 21, "fractions": 5, "waypoints": (9, 17), "refine": 5, "crossings": None, "trials": 0}
#: the limit search whose path the time weights are fitted to (:meth:`_Search.fitted`), seeded with the
#: best plan: the limit search without its stochastic polish
FIT_SEARCH = {"trials": 0}
#: the fits of time weights to that path per relevance, each with one solve (:meth:`_Search.fitted`):
#: after the first, the fit's target is moved by the last solve's miss. (On the 15 reference and
#: tuned-on searches that reach the bound on solves at +5% to +30%, 4 passes instead of 1 gave a safer
#: plan in 10, by up to 0.093 in P_c (N = 10 at sigma = 0.1 and +5%), 4.1e-3 (N = 10 at +20%) and
#: 1.2e-3 (N = 10 at +30%), the same in 1 and a riskier one in 4, by up to 1.0e-3 (N = 10 at
#: sigma = 0.1 and +10%); 3 passes: 8 safer, 3 riskier; 2 passes: 6 safer, 5 riskier. On 4 of them,
#: the last pass's miss was below the first's for 9 of the 11 relevances fitted.)
FIT_PASSES = 4
#: from this rung of :data:`BOUNDED_LADDER` on (alpha = 10), only the better half of a time budget's
#: unguided chains still climbing, by exact P_c within the budget, climbs each rung (successive
#: halving): the solves saved go to the second guide, the fit rounds and the factor searches
HALVE_FROM = 1
#: the second guide's chains run when its path's P_c is below the best plan's by this share
REGUIDE_GAIN = 1e-3
#: the clock of a search's wall-time bound, s
_clock = time.monotonic


#: the status of a risk budget that no plan found meets (the safest plan is returned)
RISK_UNATTAINABLE = "risk_unattainable"
#: the status of a search its ``interrupt`` ended (the best plan found so far is returned)
INTERRUPTED = "interrupted"


class _Interrupted(Exception):
    """A search ended early: its ``interrupt`` asked it to (``time_limited`` False), or its time ran out."""

    def __init__(self, time_limited: bool) -> None:
        super().__init__("time limit" if time_limited else "interrupted")
        self.time_limited = time_limited


def plan_within_budget(planner: ScenePlanner, scene: Scene, *, time_budget: float | None = None,
                       risk_budget: float | None = None, max_solves: int = MAX_SOLVES,
                       max_time_s: float | None = None, interrupt: Callable[[], bool] | None = None,
                       on_progress: Callable[[Plan], None] | None = None) -> BudgetResult:
    """The plan of ``scene`` that meets one budget; see the module docstring."""
    if (time_budget is None) == (risk_budget is None):
        raise ValueError("budget: give exactly one of time_budget and risk_budget")
    if time_budget is not None:
        time_budget = check_time_budget(time_budget)
    else:
        risk_budget = check_risk_budget(risk_budget)
    budget = budget_spec(time_budget, risk_budget)
    if not isinstance(max_solves, int) or max_solves < 2:
        raise ValueError(f"max_solves: must be an integer >= 2, got {max_solves!r}")
    if max_time_s is not None:
        max_time_s = check_search_time(max_time_s)
    search = _Search(planner, scene.with_risk(obstacle_weight_factors=None, travel_time_bound=None, time_weights=None),
                     max_solves, interrupt, max_time_s)
    nominal = search.solve(search.scene.with_risk(weight=0.0), variants(search.scene)[0])
    if not nominal.solved:
        return BudgetResult(nominal, nominal.status.value, 0.0, math.nan, budget, search.solves, search.tried(),
                            **{k: getattr(scene.risk, k) for k in VARIANT_KEYS})
    t_nominal = float(nominal.travel_time)
    if time_budget is not None:
        def meets(plan: Plan) -> bool:
            return plan.travel_time <= time_budget * t_nominal
        choose, rank = lowest, risk_first
    else:
        def meets(plan: Plan) -> bool:
            return plan.collision_probability <= risk_budget
        choose, rank = fastest, time_first
    if on_progress is not None:
        search.follow(meets, rank, on_progress)
    status, time_limited = "solved", False
    try:
        if time_budget is not None:
            found = search.lowest_risk(nominal, time_budget * t_nominal * (1.0 - BOUND_MARGIN), meets)
        else:
            found = search.fastest(nominal, meets)
    except _Interrupted as stop:  # the best plan so far, chosen as the search would have
        time_limited = stop.time_limited
        status = "solved" if time_limited else INTERRUPTED
        found = choose([plan for plan in search.candidates if meets(plan)])
    if found is None:  # risk budget missed by every plan: the safest one
        found = lowest(search.candidates)
        status = RISK_UNATTAINABLE if status == "solved" else status
    r = found.settings["risk"]  # the risk settings the chosen plan was solved with
    return BudgetResult(found, status, float(r["weight"]), t_nominal, budget, search.solves, search.tried(),
                        obstacle_weight_factors=r["obstacle_weight_factors"],
                        **{k: r[k] for k in TIME_WEIGHT_KEYS},
                        obstacle_ids=tuple(o.id for o in scene.obstacles),
                        travel_time_bound=r["travel_time_bound"], time_limited=time_limited, **variant_of(found))


class _Search:
    """The solves of one budget search: their count, bound, and every solved plan priced exactly (each
    plan's ``settings["risk"]`` holds the risk settings it was solved with)."""

    def __init__(self, planner: ScenePlanner, scene: Scene, max_solves: int,
                 interrupt: Callable[[], bool] | None = None, max_time_s: float | None = None) -> None:
        self.planner, self.scene, self.max_solves = planner, scene, max_solves
        self.interrupt = interrupt
        self.deadline = math.inf if max_time_s is None else _clock() + max_time_s
        self.solves = 0
        self.candidates: list[Plan] = []
        #: the exact prices of the paths the quick limit searches have priced (the second guide
        #: repeats the first one's scan, and prices only its seed's paths anew)
        self._priced: dict = {}
        #: (meets, rank, on_progress) of :meth:`follow`, and the best plan reported to it
        self._follow: tuple | None = None
        self._leader: Plan | None = None

    @property
    def spent(self) -> bool:
        """Whether the bound on solves is reached."""
        return self.solves >= self.max_solves

    def tried(self) -> list[tuple[float, float, float]]:
        """(weight, t_f, P_c) of every solved plan, in order."""
        return [(float(p.settings["risk"]["weight"]), float(p.travel_time), float(p.collision_probability))
                for p in self.candidates]

    def solve(self, scene: Scene, variant: dict, start: Plan | None = None, guess: object = None) -> Plan:
        """One solve of ``scene`` with the penalty ``variant`` (risk settings), warm from ``start`` or
        cold from ``guess`` (the planner's multi-start when both are None), priced and recorded
        when it solves. Raises _Interrupted, before any solve but the first, when ``interrupt`` says so
        or the deadline has passed."""
        if self.solves:
            self.check()
        self.solves += 1
        scene = scene.with_risk(**variant)
        if start is not None:
            plan = self.planner.plan(scene, warm_start=start)
        else:
            plan = self.planner.plan(scene, guesses=None if guess is None else [guess])
        if plan.solved:
            attach_risk(self.scene, plan)
            self.candidates.append(plan)
            self._offer(plan)
        return plan

    def follow(self, meets: Callable[[Plan], bool], rank: Callable[[Plan], tuple],
               on_progress: Callable[[Plan], None]) -> None:
        """From now on (the plans so far first), call ``on_progress`` with each plan that ``meets`` the
        budget and comes before every earlier one by ``rank``."""
        self._follow = (meets, rank, on_progress)
        for plan in list(self.candidates):
            self._offer(plan)

    def _offer(self, plan: Plan) -> None:
        """Report ``plan`` to :meth:`follow`'s callable when it is the best that meets the budget so far."""
        if self._follow is None:
            return
        meets, rank, on_progress = self._follow
        if meets(plan) and (self._leader is None or rank(plan) < rank(self._leader)):
            self._leader = plan
            on_progress(plan)

    def check(self) -> None:
        """Raise _Interrupted when ``interrupt`` says so or the deadline has passed."""
        if self.interrupt is not None and self.interrupt():
            raise _Interrupted(time_limited=False)
        if _clock() >= self.deadline:
            raise _Interrupted(time_limited=True)

    def chains(self, nominal: Plan, guide: object = None) -> list["Chain"]:
        """For each penalty variant (:func:`variants`), the multi-start continued from ``nominal``,
        one chain from each swing guess and, given a ``guide`` guess, one chain from it (guided)."""
        scene = self.scene
        swings = [g for d in SWING_OFFSETS for g in swing_guesses(scene, self.planner.settings.intervals,
                                                                  d * scene.safe_distance)]
        out = [Chain(v, None if k == 0 else swings[k - 1], nominal if k == 0 else None)
               for v in variants(scene) for k in range(len(swings) + 1)]
        return out + ([] if guide is None else self.guided(guide))

    def guided(self, guide: object) -> list["Chain"]:
        """One guided chain from the ``guide`` guess for each penalty variant."""
        return [Chain(v, guide, None, guided=True) for v in variants(self.scene)]

    def safest_path(self, budget_s: float, seeds: Sequence[tuple[np.ndarray, np.ndarray]] = (),
                    **search) -> RiskLimit | None:
        """The safest open-loop path found quickly within ``budget_s`` (exact P_c, :data:`GUIDE_SEARCH`
        or the limit search's ``search`` settings; never worse than the straight line or the
        ``seeds``), or None when the exact P_c does not apply or the agent keeps to a line."""
        obstacles = self.scene.obstacles
        if not obstacles or not exactly_computable(obstacles) or self.scene.agent.model == "line":
            return None  # a line agent cannot leave its line
        return risk_limit(self.scene, budget_s, seeds=seeds, memo=self._priced, check=self.check,
                          **(search or GUIDE_SEARCH))

    def guide(self, budget_s: float) -> object:
        """The guess along :meth:`safest_path` within ``budget_s``, or None where it has none."""
        safest = self.safest_path(budget_s)
        return None if safest is None else path_guess(self.scene, self.planner.settings.intervals, safest.xy)

    def climb(self, chains: list["Chain"], ladder, scene: Scene, meets: Callable[[Plan], bool],
              done: Callable[["Chain"], bool], halve_from: int | None = None) -> None:
        """Each chain up ``ladder`` (weights of ``scene``), warm-started along it; a chain that is
        ``done`` stops, and one that joins another of its weighting is merged. From rung
        ``halve_from`` on, only the better half of the unguided chains still climbing climbs each
        rung (:func:`rcs_planner.planning.budget_chains.halve`)."""
        for k, weight in enumerate(ladder):
            if halve_from is not None and k >= halve_from:
                halve([chain for chain in chains if not chain.guided and not chain.merged
                        and not chain.stopped and chain.plan is not None and not done(chain)], meets)
            reached: list[tuple[dict, Plan]] = []
            for chain in chains:
                if self.spent or chain.merged or chain.stopped or done(chain):
                    continue
                plan = self.solve(scene.with_risk(weight=weight), chain.variant, chain.plan,
                                  chain.guess if chain.plan is None else None)
                if not plan.solved:
                    continue
                chain.plan = plan
                (chain.met if meets(plan) else chain.missed).append((weight, plan))
                # a chain that has joined another of its variant repeats it from here on
                if any(v == chain.variant and same_path(plan, other) for v, other in reached):
                    chain.merged = True
                else:
                    reached.append((chain.variant, plan))

    def lowest_risk(self, nominal: Plan, bound: float, meets: Callable[[Plan], bool]) -> Plan | None:
        """The time budget: chains with the travel time bounded by ``bound`` (halved from rung
        :data:`HALVE_FROM`), then a second guide, then rounds of fits and the per-obstacle factors'
        coordinate search (:meth:`fit_rounds`), and then that search from the guided chains' best when
        that is another path (each until its step is spent, or the bound), then from the best plan of each relevance
        (:data:`budget_variants.RELEVANCES`) that is another path still, sharing the solves those leave. The second
        guide is the quick limit search again, seeded with the best plan: when it finds a safer
        path, one more guided chain per variant climbs from that path."""
        def best(plans: list[Plan]) -> Plan | None:
            return lowest_meeting(plans, meets)

        if nominal.collision_probability <= 0.0:  # nothing to reduce
            return best(self.candidates)
        bounded = self.scene.with_risk(travel_time_bound=bound)
        chains = self.chains(nominal, self.guide(bound))
        self.ascend(chains, bounded, meets, bound)
        found = best(self.candidates)
        if found is None or found.settings["risk"]["weight"] <= 0.0 or not self.scene.obstacles:
            return found
        # (no solve is left for its chains once the bound is reached)
        safer = None if self.spent else self.safest_path(bound, seeds=[(found.t, found.positions)])
        if safer is not None and safer.collision_probability < found.collision_probability * (1.0 - REGUIDE_GAIN):
            again = self.guided(path_guess(self.scene, self.planner.settings.intervals, safer.xy))
            self.ascend(again, bounded, meets, bound)
            chains += again
            found = best(self.candidates)
        guided = best([plan for chain in chains if chain.guided for _w, plan in chain.met])  # alpha >= 1
        rounds = self.fit_rounds(found, bound, bounded, meets)
        guided_start = other_paths([guided], rounds)  # when it is another path
        # then, with the solves left, from the best plan of each relevance that is another path:
        # the factors reshape the penalties differently
        penalized = [plan for plan in self.candidates if plan.settings["risk"]["weight"] > 0.0]
        more = [best([plan for plan in penalized if relevance_of(plan) == relevance])
                for relevance in budget_variants.RELEVANCES]
        for start in guided_start:  # until its step is spent, or the bound
            self.factor_search(start, bounded, meets, self.max_solves)
        others = other_paths(more, [*rounds, *guided_start])
        for k, start in enumerate(others):  # the solves left, shared
            share = (self.max_solves - self.solves) // (len(others) - k)
            self.factor_search(start, bounded, meets, self.solves + share)
        return best(self.candidates)

    def fit_rounds(self, found: Plan, bound: float, bounded: Scene, meets: Callable[[Plan], bool]) -> list[Plan]:
        """Rounds of a fit and a factor search, from ``found``, the best plan of the chains: the limit
        search without its polish (:data:`FIT_SEARCH`) seeded with the best plan, time weights fitted to
        its path (:meth:`fitted`), and the factor search, until its step is spent (or the bound), from
        the best plan in the first round and from the best of the round's fitted plans in each later
        one. A round follows while the one before found a plan safer than the best before it, the
        bound on solves is not reached and the limit search finds another path than the round before
        (the same path would repeat its fits and factor search). The plans the factor searches started
        from, in order."""
        starts: list[Plan] = []
        last = None
        while not self.spent:
            path = self.safest_path(bound, seeds=[(found.t, found.positions)], **FIT_SEARCH)
            if starts and (path is None or np.array_equal(path.xy, last)):
                break
            last = None if path is None else path.xy
            plans = [] if path is None else self.fitted(path_guess(self.scene, self.planner.settings.intervals,
                                                                   path.xy), bounded)
            start = lowest_meeting(plans if starts else self.candidates, meets)
            if start is None:
                break
            starts.append(start)
            self.factor_search(start, bounded, meets, self.max_solves)
            safer = lowest_meeting(self.candidates, meets)
            if safer is found:
                break
            found = safer
        return starts

    def fitted(self, guide: Guess, bounded: Scene) -> list[Plan]:
        """For each relevance (:data:`budget_variants.RELEVANCES`), :data:`FIT_PASSES` times: time
        weights fitted to a target path (:func:`rcs_planner.planning.penalty.fit_time_weights`, which
        makes it as near an RCS optimum as they can), and one solve of ``bounded`` with them from the
        guide (uniform obstacle weighting, alpha 1: the weights hold the penalty's whole weight). The
        first target is the ``guide`` path, each next one that target pre-compensated by how far the
        solve's plan landed from the guide (:func:`rcs_planner.planning.penalty.precompensated`). The
        plans solved, in order."""
        plans: list[Plan] = []
        t = np.linspace(0.0, float(guide.T), self.planner.settings.intervals + 1)
        aim = np.asarray(guide.x)[:, :2]
        for track, spread, width in budget_variants.RELEVANCES:
            uniform = variant("uniform", track, spread, width)
            scene, target = bounded.with_risk(weight=1.0, **uniform), aim
            for _ in range(FIT_PASSES):
                if self.spent:
                    return plans
                self.check()  # a fit takes seconds on N = 10
                fit = fit_time_weights(scene, t, target)
                plan = None if fit is None else self.solve(scene.with_risk(**fit.settings()), uniform, guess=guide)
                if plan is None or not plan.solved:
                    break
                plans.append(plan)
                target = precompensated(target, aim, plan.position_at(t * (plan.travel_time / t[-1])))
        return plans

    def ascend(self, chains: list["Chain"], bounded: Scene, meets: Callable[[Plan], bool], bound: float) -> None:
        """A time budget's ``chains`` up :data:`BOUNDED_LADDER` (halved from rung :data:`HALVE_FROM`),
        and on by factors of 10 for a chain that leaves time unspent at the top: a penalty whose
        relevance fades fast off the obstacles' tracks needs a larger alpha to spend the budget."""
        self.climb(chains, BOUNDED_LADDER, bounded, meets, lambda chain: False, HALVE_FROM)
        weight = BOUNDED_LADDER[-1]
        while weight < MAX_WEIGHT and not self.spent:
            weight *= 10.0
            unspent = [chain for chain in chains if not chain.merged and not chain.stopped and chain.plan is not None
                       and chain.plan.settings["risk"]["weight"] == weight / 10.0
                       and chain.plan.travel_time < bound * (1.0 - UNSPENT)]
            if not unspent:
                break
            self.climb(unspent, (weight,), bounded, meets, lambda chain: False)

    def factor_search(self, found: Plan, bounded: Scene, meets: Callable[[Plan], bool], cap: int) -> Plan:
        """The per-obstacle factors' coordinate search from ``found`` (a solve of ``bounded``), within
        ``cap`` solves in all; the best plan it reaches. Each pass visits the obstacles by their own
        P_c along the plan it starts from (``found``, or the plan of the last kept change), highest first
        (:func:`rcs_planner.planning.budget_chains.obstacles_by_risk`), and skips the trials already solved
        from that plan."""
        r = found.settings["risk"]
        scene = bounded.with_risk(weight=r["weight"], **{k: r[k] for k in TIME_WEIGHT_KEYS})
        factors = np.ones(len(self.scene.obstacles))
        order = obstacles_by_risk(self.scene, found)
        step = FACTOR_STEP
        # the factors solved from ``found`` so far: the pass after a kept change would solve again the
        # trials that followed it, from the same plan to the same plan, which was not kept
        tried: set[tuple[float, ...]] = set()
        while step >= FACTOR_STEP_MIN and self.solves < cap and found.collision_probability > 0.0:
            kept = False
            for i in order:
                for change in (step, 1.0 / step):
                    if self.solves >= cap:
                        break
                    trial = factors.copy()
                    trial[i] *= change
                    key = tuple(float(f) for f in trial)
                    if key in tried:
                        continue
                    tried.add(key)
                    plan = self.solve(scene.with_risk(obstacle_weight_factors=key), variant_of(found), start=found)
                    if plan.solved and meets(plan) \
                            and plan.collision_probability < found.collision_probability * (1.0 - 1e-6):
                        found, factors, kept, tried = plan, trial, True, set()
                        break
            if kept:  # the next pass starts from the plan of the pass's last kept change
                order = obstacles_by_risk(self.scene, found)
            else:
                step = math.sqrt(step)
        return found

    def fastest(self, nominal: Plan, meets: Callable[[Plan], bool]) -> Plan | None:
        """The risk budget (a plan ``meets`` it): chains with a free final time up the ladder, then
        bisection of each chain's weight between the rungs where it came within the budget."""
        chains = self.chains(nominal)
        self.climb(chains, LADDER, self.scene, meets, lambda chain: bool(chain.met))
        for chain in chains:
            if chain.merged or not chain.met or not chain.missed:
                continue
            # the smallest weight that meets the risk budget
            (lo, start), hi = max(chain.missed, key=lambda wp: wp[0]), min(w for w, _p in chain.met)
            for _ in range(BISECTIONS):
                if self.spent or not 0.0 < lo < hi:
                    break
                mid = math.sqrt(lo * hi)
                plan = self.solve(self.scene.with_risk(weight=mid), chain.variant, start)
                if not plan.solved:
                    break
                lo, hi = (lo, mid) if meets(plan) else (mid, hi)
                start = plan
        return fastest([plan for plan in self.candidates if meets(plan)])
