"""Scene planner: a Scene becomes a desensitized time-optimal control problem.

:class:`ScenePlanner` builds one :class:`~rcs_planner.core.solver.RcsSolver` per problem
structure (agent model, number of obstacles, which velocity components are uncertain,
penalty mode, relevance, whether the track and spread relevance are on, constraint form,
discretisation) and keeps it, so replanning only changes NLP parameters. Positions,
velocities, safe distances, start, goal, speed limit and weight are data.

The agent is one of

- ``unicycle``: x' = v_max s cos(theta), y' = v_max s sin(theta), controls theta and s in [0, 1];
- ``constant_speed``: the same with s = 1;
- ``line``: x' = v_max s on the x-axis (the car of car vs train).

Obstacle i is a disc moving with constant velocity: o_i(t) = o_i(0) + v_i t, where each
velocity component with non-zero variance is an uncertain parameter. Its constraint is
``r^lambda - d^lambda <= 0`` (distance power lambda), or for the line model with a track
the super-Gaussian track indicator ``exp(-((x_a - x_o)/w_o)^gamma) (r^2 - (y_a - y_o)^2) <= 0``.

Every plan is the best of several initial guesses, one per homotopy class that matters
(which side of each nearby obstacle the agent passes), bounded by ``max_starts``.
"""

from __future__ import annotations

import math
import multiprocessing
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields, is_dataclass

import casadi as ca
import numpy as np

from rcs_planner.core.ocp import FreeTime, MemberValues, OptimalControlProblem
from rcs_planner.core.solver import (
    Guess,
    RcsSolver,
    Result,
    RiskSettings,
    SolverOptions,
    check_weight,
    pick_best,
    squared_norms,
)
from rcs_planner.core.sqp import SqpOptions, SqpSolver
from rcs_planner.core.transcription import DirectCollocation, MultipleShooting
from rcs_planner.planning.exact_risk import RiskEstimate, plan_collision_risk
from rcs_planner.planning.guesses import initial_guesses, shifted_guess
from rcs_planner.planning.obstacles import spread_rates, track_normals
from rcs_planner.planning.penalty import distance_terms, obstacle_weights, time_weight
from rcs_planner.planning.plan import Plan
from rcs_planner.planning.risk import min_clearance
from rcs_planner.planning.scene import Scene, validate_scene

CONSTRAINT_FORMS = ("auto", "distance", "track")

#: tolerances of a real-time warm update (the node's ``warm_tol`` and ``warm_feasibility_tol``):
#: the re-solve stops at this step, relative to each variable's scale, and this constraint
#: violation (m for the distance constraint), far inside the 1e-3 of the safe distance that a
#: published plan may lose at a constraint point; the next update goes on from it
REAL_TIME_TOL = 1e-4
REAL_TIME_FEASIBILITY_TOL = 1e-5


@dataclass
class PlannerSettings:
    """Settings of the scene planner that are not part of a scene."""

    #: number of control intervals
    intervals: int = 40
    #: RK4 sub-steps per interval; path constraints are imposed at each
    substeps: int = 4
    #: ``multiple_shooting`` or ``collocation``
    transcription: str = "multiple_shooting"
    #: most initial guesses (homotopy classes) tried per cold plan
    max_starts: int = 4
    #: ``identity`` (Q = alpha I) or ``variance`` (Q = alpha diag(variances))
    q_scaling: str = "identity"
    #: ``auto`` (track for the line model when obstacles have a track, else distance),
    #: ``distance`` or ``track``
    constraint_form: str = "auto"
    #: compute the Monte Carlo collision probability of each plan
    monte_carlo: bool = True
    #: ``auto`` (SQP for multiple shooting, Ipopt for collocation), ``sqp`` or ``ipopt``
    method: str = "auto"
    #: obstacle slots of an SQP problem: scenes with up to this many obstacles share one
    #: problem (a scene with more gets a larger one); Ipopt problems are exact-size
    slots: int = 20
    #: Ipopt settings
    solver: SolverOptions = field(default_factory=SolverOptions)
    #: SQP settings
    sqp: SqpOptions = field(default_factory=SqpOptions)
    #: step and violation tolerances of warm re-solves with the SQP solver (a real-time update
    #: stops there and the next one goes on from it); None: those of ``sqp``
    warm_tol: float | None = None
    warm_feasibility_tol: float | None = None
    #: the starts of a cold plan with the SQP solver run to this step tolerance and at most
    #: ``start_max_iter`` iterations (enough to rank the homotopy classes); the best is then
    #: polished to the full tolerance. None: every start to the full tolerance
    start_tol: float | None = 1e-4
    start_max_iter: int = 60
    #: processes for the starts of a cold plan; above 1 the starts are solved in forked
    #: workers (POSIX only; not for processes with threads, such as a ROS node)
    workers: int = 1

    def __post_init__(self) -> None:
        if not isinstance(self.intervals, int) or self.intervals < 2:
            raise ValueError(f"intervals: must be an integer >= 2, got {self.intervals!r}")
        if not isinstance(self.substeps, int) or self.substeps < 1:
            raise ValueError(f"substeps: must be a positive integer, got {self.substeps!r}")
        if self.transcription not in ("multiple_shooting", "collocation"):
            raise ValueError(
                f"transcription: expected 'multiple_shooting' or 'collocation', got {self.transcription!r}"
            )
        if not isinstance(self.max_starts, int) or self.max_starts < 1:
            raise ValueError(f"max_starts: must be a positive integer, got {self.max_starts!r}")
        if self.q_scaling not in ("identity", "variance"):
            raise ValueError(f"q_scaling: expected 'identity' or 'variance', got {self.q_scaling!r}")
        if not isinstance(self.workers, int) or self.workers < 1:
            raise ValueError(f"workers: must be a positive integer, got {self.workers!r}")
        if self.method not in ("auto", "sqp", "ipopt"):
            raise ValueError(f"method: expected 'auto', 'sqp' or 'ipopt', got {self.method!r}")
        if self.method == "sqp" and self.transcription != "multiple_shooting":
            raise ValueError("method: 'sqp' needs transcription 'multiple_shooting'")
        if not isinstance(self.start_max_iter, int) or self.start_max_iter < 1:
            raise ValueError(f"start_max_iter: must be a positive integer, got {self.start_max_iter!r}")
        for name in ("warm_tol", "warm_feasibility_tol", "start_tol"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be a positive number or None, got {value!r}")
        if isinstance(self.slots, bool) or not isinstance(self.slots, int) or self.slots < 0:
            raise ValueError(f"slots: must be an integer >= 0, got {self.slots!r}")
        if self.constraint_form not in CONSTRAINT_FORMS:
            raise ValueError(f"constraint_form: expected one of {list(CONSTRAINT_FORMS)}, got {self.constraint_form!r}")


def constraint_form_of(scene: Scene, requested: str = "auto") -> str:
    """The constraint form used for ``scene``: ``distance`` or ``track``."""
    if requested == "track" and scene.agent.model != "line":
        raise ValueError("constraint_form: 'track' needs the line agent model")
    if requested != "auto":
        return requested
    if scene.agent.model == "line" and scene.obstacles and all(o.track_half_width for o in scene.obstacles):
        return "track"
    return "distance"


def _freeze(value):
    """A hashable copy of a settings value (dataclasses, dicts and lists become tuples)."""
    if is_dataclass(value):
        return tuple((f.name, _freeze(getattr(value, f.name))) for f in fields(value))
    if isinstance(value, dict):
        return tuple(sorted((k, _freeze(v)) for k, v in value.items()))
    if isinstance(value, (list, tuple)):
        return tuple(_freeze(v) for v in value)
    return value


#: risk settings that are data of a solve, not structure (whether the track and the spread relevance
#: are on is structure: :func:`_track_on`, :func:`_spread_on`)
_RISK_DATA = frozenset({"weight", "obstacle_weights", "obstacle_weight_factors", "travel_time_bound",
                        "track_relevance", "relevance_spread", "track_width", "time_weights", "time_weight_start",
                        "time_weight_step"})

#: settings that do not change the problem (only how plans are made or checked)
_RUN_SETTINGS = frozenset({"monte_carlo", "max_starts", "workers", "slots", "warm_tol", "warm_feasibility_tol",
                           "start_tol", "start_max_iter"})


def method_of(settings: PlannerSettings, form: str = "distance") -> str:
    """The solver for problems of constraint ``form``: ``sqp`` or ``ipopt``.

    ``auto`` takes the SQP solver for multiple shooting with the distance constraint and
    Ipopt otherwise: for collocation, and for the track form, whose super-Gaussian indicator
    (gamma = 20) the SQP solver's trust region crosses too slowly.
    """
    if settings.method == "auto":
        return "sqp" if settings.transcription == "multiple_shooting" and form == "distance" else "ipopt"
    return settings.method


def problem_key(scene: Scene, settings: PlannerSettings) -> tuple:
    """What fixes the problem structure of ``scene``: its model, constraint form and risk
    structure, the number of obstacle slots and every setting that shapes the NLP.

    Obstacle positions, velocities, variances (so which components are uncertain), safe
    distances, start, goal, speed limit, weight, per-obstacle weights, the travel time bound, the
    spread relevance's k and the time weights' values and times are data (their number per obstacle
    is structure). Whether the track and the spread relevance are on is
    structure, so that a problem without them does not pay for them. The SQP problem has
    ``settings.slots`` obstacle slots (more when a scene has more obstacles); an Ipopt problem has
    exactly the scene's obstacles.
    """
    r = scene.risk
    form = constraint_form_of(scene, settings.constraint_form)
    n = len(scene.obstacles)
    slots = max(settings.slots, n) if method_of(settings, form) == "sqp" else n
    shaping = tuple((f.name, _freeze(getattr(settings, f.name))) for f in fields(settings)
                    if f.name not in _RUN_SETTINGS)
    # every risk setting but the weight (data) shapes the problem; the track order only the track form
    risk = tuple((f.name, getattr(r, f.name)) for f in fields(r)
                 if f.name not in _RISK_DATA and (f.name != "super_gaussian_order" or form == "track"))
    return (scene.agent.model, form, slots, risk, _track_on(scene, form), _spread_on(scene, form), shaping,
            _time_knots(scene, form))


def _track_on(scene: Scene, form: str) -> bool:
    """Whether the problem of ``scene`` has the track relevance (``risk.track_relevance``)."""
    return form == "distance" and bool(scene.risk.track_relevance)


def _time_knots(scene: Scene, form: str) -> int:
    """The number of factors per obstacle of ``risk.time_weights`` in the problem of ``scene`` (0: none)."""
    rows = scene.risk.time_weights
    return len(rows[0]) if form == "distance" and rows else 0


def _spread_on(scene: Scene, form: str) -> bool:
    """Whether the problem of ``scene`` has the spread relevance (``risk.relevance_spread`` > 0)."""
    return form == "distance" and scene.risk.relevance_spread > 0.0


class _SceneProblem:
    """The core problem of one structure and the mapping from a Scene to its data.

    Obstacles are the members of the family ``obstacle``: data ``position``, ``radius``,
    ``track_normal`` (:func:`.track_normals`) and ``track_width`` (``risk.track_width``) when
    ``risk.track_relevance`` is on, ``spread_rate`` (``risk.relevance_spread`` times
    :func:`.spread_rates`, when it is on), or
    ``track_half_width`` for the last two in the track form; parameter ``velocity``. A velocity
    component with variance 0 is certain: its penalty weight is 0.
    """

    def __init__(self, scene: Scene, settings: PlannerSettings, slots: int) -> None:
        self.model = scene.agent.model
        self.form = constraint_form_of(scene, settings.constraint_form)
        self.slots = slots
        self.method = method_of(settings, self.form)
        self.track = _track_on(scene, self.form)
        self.spread = _spread_on(scene, self.form)
        self.time_knots = _time_knots(scene, self.form)
        risk = scene.risk
        ocp = OptimalControlProblem(FreeTime(guess=10.0, lower=1e-2, upper=1e4), name=f"scene_{self.model}")
        line = self.model == "line"
        pos_dim = 1 if line else 2
        x = ocp.state("x")
        y = None if line else ocp.state("y")
        start = ocp.data("start", pos_dim)
        goal = ocp.data("goal", pos_dim)
        vmax = ocp.data("vmax")
        if self.model == "unicycle":
            th = ocp.control("heading", lb=-2 * math.pi, ub=2 * math.pi)
            s = ocp.control("speed", lb=0.0, ub=1.0)
            ocp.set_der(x, vmax * s * ca.cos(th))
            ocp.set_der(y, vmax * s * ca.sin(th))
        elif self.model == "constant_speed":
            th = ocp.control("heading", lb=-2 * math.pi, ub=2 * math.pi)
            ocp.set_der(x, vmax * ca.cos(th))
            ocp.set_der(y, vmax * ca.sin(th))
        else:
            s = ocp.control("speed", lb=0.0, ub=1.0)
            ocp.set_der(x, vmax * s)
        ocp.set_initial(x, start[0])
        if y is not None:
            ocp.set_initial(y, start[1])
        agent = ca.vertcat(x, y) if y is not None else ca.vertcat(x, 0.0)
        ocp.add_terminal_cost(ocp.T)
        ocp.add_terminal_constraint((agent if y is not None else x) - goal)
        obstacle = ocp.family("obstacle", slots)
        pos = obstacle.data("position", 2)
        radius = obstacle.data("radius")
        width = obstacle.data("track_half_width") if self.form == "track" else None
        velocity = obstacle.parameter("velocity", 2)
        centre = pos + velocity * ocp.t
        if self.form == "track":
            gamma = float(risk.super_gaussian_order)
            ratio2 = ((x - centre[0]) / width) ** 2
            indicator = ca.exp(-(ratio2 ** (gamma / 2.0)))
            g = indicator * (radius**2 - (agent[1] - centre[1]) ** 2)
            weight = scale = None
        else:
            g, weight, scale = distance_terms(
                agent, centre, radius, float(risk.constraint_power), ocp.t,
                (obstacle.data("track_normal", 2), obstacle.data("track_width")) if self.track else None,
                obstacle.data("spread_rate") if self.spread else None)
            if self.time_knots:  # risk.time_weights: the relevance weight times m_i(t)
                grid = ocp.data("time_grid", 2)
                m = time_weight(ocp.t, grid[0], grid[1], obstacle.data("time_weights", self.time_knots),
                                self.time_knots)
                weight = m if weight is None else weight * m
        obstacle.add_path_constraint(g, name="obstacle", relevance_weight=weight, relevance_scale=scale)
        self.ocp = ocp
        risk_settings = RiskSettings(mode=risk.mode, weight=risk.weight, relevance=risk.relevance,
                                     q_scaling=settings.q_scaling)
        if self.method == "sqp":
            self.solver = SqpSolver(ocp, risk_settings, MultipleShooting(settings.intervals, settings.substeps),
                                    settings.sqp)
        else:
            transcription = (
                MultipleShooting(settings.intervals, settings.substeps)
                if settings.transcription == "multiple_shooting"
                else DirectCollocation(settings.intervals, 3)
            )
            self.solver = RcsSolver(ocp, risk_settings, transcription, settings.solver)

    def data(self, scene: Scene) -> tuple[dict, dict[str, MemberValues]]:
        """Data and obstacle members of ``scene`` for the solver."""
        ag = scene.agent
        line = self.model == "line"
        data = {
            "start": [ag.start[0]] if line else list(ag.start),
            "goal": [ag.goal[0]] if line else list(ag.goal),
            "vmax": ag.max_speed,
        }
        if self.time_knots:
            data["time_grid"] = [scene.risk.time_weight_start, scene.risk.time_weight_step]
        obs = scene.obstacles
        member_data = {
            "position": np.array([o.position for o in obs], float).reshape(-1, 2),
            "radius": np.array([scene.safe_distance_of(o) for o in obs], float).reshape(-1, 1),
        }
        if self.form == "track":
            member_data["track_half_width"] = np.array([o.track_half_width for o in obs], float).reshape(-1, 1)
        else:
            if self.track:
                member_data["track_normal"] = track_normals(obs)
                member_data["track_width"] = np.full((len(obs), 1), float(scene.risk.track_width))
            if self.time_knots:
                member_data["time_weights"] = np.array(scene.risk.time_weights, float).reshape(len(obs), -1)
            if self.spread:
                member_data["spread_rate"] = scene.risk.relevance_spread * spread_rates(obs).reshape(-1, 1)
        members = MemberValues(
            data=member_data,
            nominal={"velocity": np.array([o.velocity for o in obs], float).reshape(-1, 2)},
            variance={"velocity": np.array([o.velocity_variance for o in obs], float).reshape(-1, 2)},
            weight=obstacle_weights(scene),
        )
        return data, {"obstacle": members}

    def solve_kwargs(self, scene: Scene) -> dict:
        """The keyword arguments of the solver's ``solve`` for ``scene`` (data, members, weight)."""
        data, members = self.data(scene)
        return {"data": data, "members": members, "weight": check_weight(scene.risk.weight)}


class ScenePlanner:
    """Plans desensitized paths for scenes, reusing the NLP of each problem structure."""

    #: problems kept at once (the least recently used one is dropped)
    CACHE_SIZE = 4

    def __init__(self, settings: PlannerSettings | None = None) -> None:
        self.settings = settings or PlannerSettings()
        self._problems: OrderedDict[tuple, _SceneProblem] = OrderedDict()
        #: problems built so far (a cache miss builds one)
        self.builds = 0

    def problem(self, scene: Scene) -> _SceneProblem:
        """The (cached) core problem for the structure of ``scene``."""
        key = problem_key(scene, self.settings)
        prob = self._problems.get(key)
        if prob is None:
            prob = _SceneProblem(scene, self.settings, key[2])
            self.builds += 1
            self._problems[key] = prob
            while len(self._problems) > self.CACHE_SIZE:
                self._problems.popitem(last=False)
        self._problems.move_to_end(key)
        return prob

    @property
    def codegen_status(self) -> str:
        """The compiled functions' status of the most recent problem (``off`` without one)."""
        statuses = [getattr(p.solver, "codegen_status", "off") for p in self._problems.values()]
        return statuses[-1] if statuses else "off"

    def close(self) -> None:
        """Stop the background work of every problem's solver (compilers)."""
        for prob in list(self._problems.values()):
            close = getattr(prob.solver, "close", None)
            if close is not None:
                close()

    def has_problem(self, scene: Scene) -> bool:
        """True when the problem of ``scene``'s structure is built (planning builds nothing)."""
        return problem_key(scene, self.settings) in self._problems

    def plan(self, scene: Scene, warm_start: Plan | None = None, shift: float = 0.0,
             guesses: list[Guess] | None = None, cold_fallback: bool = True,
             interrupt: Callable[[], bool] | None = None) -> Plan:
        """Plan for ``scene``.

        Without ``warm_start`` this is a cold multi-start plan. With it, the previous plan
        shifted by ``shift`` seconds (the time since it started) seeds a single warm
        re-solve; if that fails, a cold multi-start follows unless ``cold_fallback`` is False
        (then the failed warm result is returned). ``interrupt`` is asked after each start of
        a cold plan: when it returns True and a start has solved, the remaining starts are
        skipped.
        """
        validate_scene(scene)
        start_clock = time.perf_counter()
        prob = self.problem(scene)
        kwargs = prob.solve_kwargs(scene)
        kwargs["time_bounds"] = time_bounds(scene)
        heading = final_heading_bounds(scene)
        if heading is not None:
            if prob.method != "sqp":
                raise ValueError("agent.goal_heading: a goal heading needs the SQP solver (method 'sqp')")
            kwargs["final_controls"] = {"heading": heading}
        solver = prob.solver
        result = None
        iterations = 0
        starts = 0
        N = self.settings.intervals
        if warm_start is not None and isinstance(warm_start.result, Result) and warm_start.solved \
                and np.shape(warm_start.result.u) == (N, solver.problem.nu):
            guess = shifted_guess(warm_start, shift, N, prob.model) if shift > 0.0 else None
            extra = {"tol": self.settings.warm_tol, "feasibility_tol": self.settings.warm_feasibility_tol} \
                if prob.method == "sqp" else {}
            result = solver.solve(guess=guess, warm_start=warm_start.result, **kwargs, **extra)
            iterations += result.iterations
            starts += 1
        if result is None or (not result.success and cold_fallback):
            candidates = guesses or initial_guesses(scene, N, self.settings.max_starts)
            loose = {}
            if prob.method == "sqp" and self.settings.start_tol is not None:
                loose = {"tol": self.settings.start_tol, "max_iter": self.settings.start_max_iter}
            cold = _solve_starts(solver, candidates, self.settings.workers, {**kwargs, **loose}, interrupt)
            starts += cold.starts
            iterations += cold.iterations
            if loose and cold.success:
                # polish the best start to the full tolerance, from its solution and multipliers
                polished = solver.solve(warm_start=cold, **kwargs)
                polished.starts = cold.starts
                iterations += polished.iterations
                cold = polished
            result = cold
        elapsed = time.perf_counter() - start_clock
        plan = self._to_plan(scene, prob, result, elapsed, iterations, starts)
        if self.settings.monte_carlo:
            attach_risk(scene, plan)
        return plan

    def _to_plan(self, scene: Scene, prob: _SceneProblem, result: Result, elapsed: float,
                 iterations: int, starts: int) -> Plan:
        line = prob.model == "line"
        x = result.state("x")
        y = np.zeros_like(x) if line else result.state("y")
        vmax = scene.agent.max_speed
        heading = None
        speed = None
        if prob.model in ("unicycle", "constant_speed"):
            h = result.control("heading")
            heading = np.append(h, h[-1])
        if prob.model in ("unicycle", "line"):
            s = result.control("speed") * vmax
            speed = np.append(s, s[-1])
        elif prob.model == "constant_speed":
            speed = np.full(x.size, vmax)
        sens = np.sqrt(squared_norms(result.S_r))
        obstacles = list(scene.obstacles)
        radii = [scene.safe_distance_of(o) for o in obstacles]
        xy = np.column_stack([x, y])
        clearance = min_clearance(result.t, xy, obstacles, radii) if obstacles else math.inf
        return Plan(
            status=result.status,
            t=result.t,
            x=x,
            y=y,
            heading=heading,
            speed=speed,
            travel_time=result.T,
            min_clearance=float(clearance),
            solve_time=elapsed,
            iterations=iterations,
            starts=starts,
            risk_cost=result.penalty_cost,
            nominal_cost=result.nominal_cost,
            sensitivity=sens,
            scene_name=scene.name,
            settings=self.settings_of(scene),
            result=result,
        )

    def settings_of(self, scene: Scene) -> dict:
        """Every setting a plan of ``scene`` used, with defaults filled in."""
        s = self.settings
        return {
            "risk": asdict(scene.risk),
            "monte_carlo": asdict(scene.monte_carlo),
            "agent_model": scene.agent.model,
            "max_speed": scene.agent.max_speed,
            "safe_distance": scene.safe_distance,
            "constraint_form": constraint_form_of(scene, s.constraint_form),
            "intervals": s.intervals,
            "substeps": s.substeps,
            "transcription": s.transcription,
            "max_starts": s.max_starts,
            "q_scaling": s.q_scaling,
            "obstacle_weights": scene.risk.obstacle_weights,
            "method": method_of(s, constraint_form_of(scene, s.constraint_form)),
            "solver": asdict(s.sqp) if method_of(s, constraint_form_of(scene, s.constraint_form)) == "sqp"
            else asdict(s.solver),
        }


_FORKED: tuple | None = None


def _forked_start(index: int) -> Result:
    solver, guesses, kwargs = _FORKED
    return solver.solve(guess=guesses[index], **kwargs)


def _solve_starts(solver, guesses: list[Guess], workers: int, kwargs: dict,
                  interrupt: Callable[[], bool] | None = None) -> Result:
    """The best of the starts, solved in ``workers`` forked processes when that is possible.

    CasADi holds the GIL while it solves, so threads do not run starts in parallel; forked
    workers inherit the built solver instead of rebuilding it. In this process the starts run
    one by one, and ``interrupt`` (when given) may end them early once one has solved.
    """
    global _FORKED
    if workers > 1 and len(guesses) > 1 and "fork" in multiprocessing.get_all_start_methods():
        _FORKED = (solver, guesses, kwargs)
        try:
            with multiprocessing.get_context("fork").Pool(min(workers, len(guesses))) as pool:
                results = pool.map(_forked_start, range(len(guesses)))
        finally:
            _FORKED = None
        best = pick_best(results)
        best.starts = len(results)
        return best
    if interrupt is None:
        return solver.solve(guess=guesses, **kwargs)
    results = []
    for guess in guesses:
        results.append(solver.solve(guess=guess, **kwargs))
        if interrupt() and any(r.success for r in results):
            break
    best = pick_best(results)
    best.starts = len(results)
    return best


def time_bounds(scene: Scene) -> tuple[float, float]:
    """Bounds of the final time of ``scene``: from just under the straight-line time to 20 times it,
    or to the scene's ``risk.travel_time_bound`` (never below the lower bound: a bound shorter than
    the straight line leaves no path, and the solve fails)."""
    ag = scene.agent
    straight = float(np.hypot(*(np.asarray(ag.goal) - np.asarray(ag.start)))) / ag.max_speed
    lo, hi = max(1e-2, 0.999 * straight), max(10.0, 20.0 * straight)
    if scene.risk.travel_time_bound is not None:
        hi = max(lo, min(hi, float(scene.risk.travel_time_bound)))
    return lo, hi


def final_heading_bounds(scene: Scene) -> tuple[float, float] | None:
    """Bounds of the last interval's heading control for ``scene``'s goal heading (None: no goal
    heading): the goal yaw's representative within [-2 pi, 2 pi] nearest the start-goal bearing,
    plus or minus the tolerance."""
    ag = scene.agent
    if ag.goal_heading is None:
        return None
    bearing = math.atan2(ag.goal[1] - ag.start[1], ag.goal[0] - ag.start[0])
    yaw = float(ag.goal_heading)
    yaw = yaw + 2.0 * math.pi * round((bearing - yaw) / (2.0 * math.pi))
    yaw = min(max(yaw, -2.0 * math.pi + ag.goal_heading_tolerance), 2.0 * math.pi - ag.goal_heading_tolerance)
    return yaw - ag.goal_heading_tolerance, yaw + ag.goal_heading_tolerance


def plan_risk_estimate(scene: Scene, plan: Plan, samples: int | None = None,
                       seed: int | None = None) -> RiskEstimate:
    """The collision probability of ``plan`` in ``scene``: exact (intervals of colliding speeds) when
    every obstacle has at most one uncertain velocity component, else the Monte Carlo estimate
    (:func:`~rcs_planner.planning.risk.collision_probability`) with its standard error
    (``samples``, ``seed``: the scene's when None)."""
    return plan_collision_risk(scene, plan.t, plan.positions, samples, seed)


def plan_risk(scene: Scene, plan: Plan, samples: int | None = None, seed: int | None = None) -> float:
    """The value of :func:`plan_risk_estimate`."""
    return plan_risk_estimate(scene, plan, samples, seed).value


def attach_risk(scene: Scene, plan: Plan, samples: int | None = None, seed: int | None = None) -> Plan:
    """Set ``plan``'s collision probability, its method and its standard error; returns ``plan``."""
    estimate = plan_risk_estimate(scene, plan, samples, seed)
    plan.collision_probability = estimate.value
    plan.collision_probability_method = estimate.method
    plan.collision_probability_se = estimate.standard_error
    return plan
