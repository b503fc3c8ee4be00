"""Scenes: an agent, its start and goal, and constant-velocity disc obstacles.

A :class:`Scene` is read from the scenario schema (``config/scenarios/*.yaml``) by
:func:`load_scene` or built directly. Every check raises :class:`SceneError` (a
ValueError) naming the offending key and, when read from a file, the file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from rcs_planner.core.relevance import check_relevance
from rcs_planner.core.sensitivity import check_mode

AGENT_MODELS = ("unicycle", "constant_speed", "line")
#: per-obstacle weights of the penalty: ``uniform`` (Q = alpha I, the paper's), or
#: ``crossing_time`` (obstacle i weighted by (T/2 / t_i)^3, see :func:`crossing_weights`)
OBSTACLE_WEIGHTS = ("uniform", "crossing_time")
#: the default width of the track relevance (``risk.track_width``), in safe distances
TRACK_WIDTH = 2.0


class SceneError(ValueError):
    """A scene or scenario file is not valid; the message names the key (and file)."""


@dataclass(frozen=True)
class Obstacle:
    """A disc moving with constant velocity; position is at time 0 of the scene."""

    position: tuple[float, float]
    velocity: tuple[float, float]
    velocity_variance: tuple[float, float] = (0.0, 0.0)
    id: str = ""
    #: half width of the obstacle's track (line model, car vs train), None elsewhere
    track_half_width: float | None = None
    #: safe distance of this obstacle; None uses the scene's safe_distance
    radius: float | None = None

    def position_at(self, t) -> np.ndarray:
        """Nominal centre at time(s) ``t``, shape (..., 2)."""
        t = np.asarray(t, dtype=float)[..., None]
        return np.asarray(self.position) + t * np.asarray(self.velocity)

    def propagated(self, dt: float) -> "Obstacle":
        """The same obstacle with its position moved ``dt`` seconds along its velocity."""
        pos = self.position_at(dt)
        return replace(self, position=(float(pos[0]), float(pos[1])))

    @property
    def uncertain(self) -> tuple[bool, bool]:
        """Which velocity components are uncertain parameters (non-zero variance)."""
        return (self.velocity_variance[0] > 0.0, self.velocity_variance[1] > 0.0)


@dataclass(frozen=True)
class Agent:
    """The planning agent: its model, start, goal and speed limit."""

    model: str = "unicycle"
    start: tuple[float, float] = (0.0, 0.0)
    goal: tuple[float, float] = (30.0, 0.0)
    max_speed: float = 1.0
    #: heading (rad) the plan must end with, within ``goal_heading_tolerance``; None: any
    goal_heading: float | None = None
    goal_heading_tolerance: float = 0.05


@dataclass(frozen=True)
class RiskConfig:
    """Risk settings of a scene (the ``risk`` block)."""

    weight: float = 0.33
    mode: str = "rcs"
    relevance: str = "logistic_derivative"
    constraint_power: float = 1.0
    super_gaussian_order: float = 20.0
    #: per-obstacle weights of the penalty, one of :data:`OBSTACLE_WEIGHTS`
    obstacle_weights: str = "uniform"
    #: factors of each obstacle's weight, in the scene's obstacle order (the time-budget search
    #: chooses them, :mod:`rcs_planner.planning.budget`); None: all 1
    obstacle_weight_factors: tuple[float, ...] | None = None
    #: upper bound (s) of the travel time, a constraint of the problem (the time budget's
    #: F * T_nominal); None: only the planner's own bounds
    travel_time_bound: float | None = None
    #: weight each obstacle's relevance by the agent's nearness to the obstacle's track, the line
    #: its one uncertain velocity component moves it along (an RCS variant; False: the paper's)
    track_relevance: bool = False
    #: k: take each obstacle's relevance of g / s, s = sqrt(1 + (k sigma t)^2) with sigma t the
    #: spread of its predicted position, so that it fades over a distance that grows with the
    #: spread (an RCS variant, for the distance form; 0: the paper's)
    relevance_spread: float = 0.0
    #: W: the track relevance's width in safe distances r, its weight exp(-(d / (W r))^4) at a
    #: distance d from the track (the shape of an RCS variant)
    track_width: float = TRACK_WIDTH
    #: time-varying factors m_i(t) of each obstacle's relevance weight, one row per obstacle in the
    #: scene's order (the time-budget search fits them: :func:`rcs_planner.planning.penalty.fit_time_weights`):
    #: the factors at the times ``time_weight_start + j time_weight_step``, linear between them and
    #: constant beyond; the penalty of obstacle i at time t is times m_i(t)^2 (an RCS variant). None: 1
    time_weights: tuple[tuple[float, ...], ...] | None = None
    #: the time (s) of the first of the ``time_weights`` and the time between two of them
    time_weight_start: float = 0.0
    time_weight_step: float = 1.0

    def __post_init__(self) -> None:
        if self.obstacle_weight_factors is not None:
            object.__setattr__(self, "obstacle_weight_factors", tuple(self.obstacle_weight_factors))
        if self.time_weights is not None:
            object.__setattr__(self, "time_weights", tuple(tuple(row) for row in self.time_weights))


@dataclass(frozen=True)
class MonteCarloConfig:
    """Monte Carlo collision check settings (the ``monte_carlo`` block)."""

    samples: int = 1000
    seed: int = 0


@dataclass(frozen=True)
class Scene:
    """One planning problem."""

    name: str = "scene"
    agent: Agent = field(default_factory=Agent)
    safe_distance: float = 1.0
    obstacles: tuple[Obstacle, ...] = ()
    risk: RiskConfig = field(default_factory=RiskConfig)
    monte_carlo: MonteCarloConfig = field(default_factory=MonteCarloConfig)

    def __post_init__(self) -> None:
        object.__setattr__(self, "obstacles", tuple(self.obstacles))

    def safe_distance_of(self, obstacle: Obstacle) -> float:
        """The safe distance that applies to ``obstacle``."""
        return self.safe_distance if obstacle.radius is None else obstacle.radius

    def with_(self, **changes) -> "Scene":
        """A copy with top-level fields replaced, validated."""
        scene = replace(self, **changes)
        validate_scene(scene)
        return scene

    def with_risk(self, **changes) -> "Scene":
        """A copy with risk settings replaced, validated."""
        return self.with_(risk=replace(self.risk, **changes))


# ----------------------------------------------------------------------------- parsing
_TOP_KEYS = {"name", "agent", "safe_distance", "obstacles", "risk", "monte_carlo"}
_AGENT_KEYS = {"model", "start", "goal", "max_speed"}
_OBSTACLE_KEYS = {"id", "position", "velocity", "velocity_variance", "track_half_width", "radius"}
_RISK_KEYS = {"weight", "mode", "relevance", "constraint_power", "super_gaussian_order", "obstacle_weights",
              "track_relevance", "relevance_spread", "track_width"}
_MC_KEYS = {"samples", "seed"}


def _err(key: str, message: str, source: str | None) -> SceneError:
    where = f"{source}: " if source else ""
    return SceneError(f"{where}{key}: {message}")


def _mapping(value: Any, key: str, allowed: set[str], source: str | None) -> dict:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise _err(key, f"expected a mapping, got {type(value).__name__}", source)
    for k in value:
        if k not in allowed:
            raise _err(f"{key}.{k}" if key else str(k), f"unknown key; expected one of {sorted(allowed)}", source)
    return value


def _number(value: Any, key: str, source: str | None, *, minimum: float | None = None,
            positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _err(key, f"expected a number, got {value!r}", source)
    value = float(value)
    if not math.isfinite(value):
        raise _err(key, f"must be finite, got {value}", source)
    if positive and value <= 0.0:
        raise _err(key, f"must be positive, got {value}", source)
    if minimum is not None and value < minimum:
        raise _err(key, f"must be >= {minimum}, got {value}", source)
    return value


def _pair(value: Any, key: str, source: str | None, *, non_negative: bool = False) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise _err(key, f"expected a list of two numbers, got {value!r}", source)
    a, b = (_number(v, f"{key}[{i}]", source, minimum=0.0 if non_negative else None) for i, v in enumerate(value))
    return (a, b)


def _integer(value: Any, key: str, source: str | None, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _err(key, f"expected an integer, got {value!r}", source)
    if value < minimum:
        raise _err(key, f"must be >= {minimum}, got {value}", source)
    return int(value)


def _choice(value: Any, key: str, choices, source: str | None) -> str:
    if not isinstance(value, str) or value not in choices:
        raise _err(key, f"unknown value {value!r}; expected one of {list(choices)}", source)
    return value


def scene_from_dict(data: Any, source: str | None = None) -> Scene:
    """Build and validate a Scene from a parsed scenario mapping: the keys and the value types are read
    here, every rule on the values is checked once, by :func:`validate_scene`."""
    top = _mapping(data, "", _TOP_KEYS, source)
    if not isinstance(data, dict):
        raise _err("scenario", "expected a mapping at the top level", source)
    defaults = Scene()
    name = top.get("name", defaults.name)
    if not isinstance(name, str):
        raise _err("name", f"expected text, got {name!r}", source)
    a = _mapping(top.get("agent"), "agent", _AGENT_KEYS, source)
    da = Agent()
    agent = Agent(
        model=a.get("model", da.model),
        start=_pair(a.get("start", list(da.start)), "agent.start", source),
        goal=_pair(a.get("goal", list(da.goal)), "agent.goal", source),
        max_speed=_number(a.get("max_speed", da.max_speed), "agent.max_speed", source),
    )
    safe = _number(top.get("safe_distance", defaults.safe_distance), "safe_distance", source)
    obs_raw = top.get("obstacles", [])
    if obs_raw is None:
        obs_raw = []
    if not isinstance(obs_raw, list):
        raise _err("obstacles", f"expected a list, got {type(obs_raw).__name__}", source)
    obstacles = []
    for i, item in enumerate(obs_raw):
        key = f"obstacles[{i}]"
        o = _mapping(item, key, _OBSTACLE_KEYS, source)
        if not isinstance(item, dict):
            raise _err(key, "expected a mapping", source)
        for required in ("position", "velocity"):
            if required not in o:
                raise _err(f"{key}.{required}", "missing", source)
        oid = o.get("id", f"o{i + 1}")
        if not isinstance(oid, (str, int)) or isinstance(oid, bool):
            raise _err(f"{key}.id", f"expected text, got {oid!r}", source)
        thw = o.get("track_half_width")
        radius = o.get("radius")
        obstacles.append(
            Obstacle(
                position=_pair(o["position"], f"{key}.position", source),
                velocity=_pair(o["velocity"], f"{key}.velocity", source),
                velocity_variance=_pair(o.get("velocity_variance", [0.0, 0.0]), f"{key}.velocity_variance", source),
                id=str(oid),
                track_half_width=None if thw is None else _number(thw, f"{key}.track_half_width", source),
                radius=None if radius is None else _number(radius, f"{key}.radius", source),
            )
        )
    r = _mapping(top.get("risk"), "risk", _RISK_KEYS, source)
    dr = RiskConfig()
    risk = RiskConfig(
        weight=_number(r.get("weight", dr.weight), "risk.weight", source),
        mode=r.get("mode", dr.mode),
        relevance=r.get("relevance", dr.relevance),
        constraint_power=_number(r.get("constraint_power", dr.constraint_power), "risk.constraint_power", source),
        super_gaussian_order=_number(r.get("super_gaussian_order", dr.super_gaussian_order),
                                     "risk.super_gaussian_order", source),
        obstacle_weights=r.get("obstacle_weights", dr.obstacle_weights),
        track_relevance=r.get("track_relevance", dr.track_relevance),
        relevance_spread=_number(r.get("relevance_spread", dr.relevance_spread), "risk.relevance_spread", source),
        track_width=_number(r.get("track_width", dr.track_width), "risk.track_width", source),
    )
    m = _mapping(top.get("monte_carlo"), "monte_carlo", _MC_KEYS, source)
    dm = MonteCarloConfig()
    mc = MonteCarloConfig(
        samples=m.get("samples", dm.samples),
        seed=m.get("seed", dm.seed),
    )
    scene = Scene(name=name, agent=agent, safe_distance=safe, obstacles=tuple(obstacles), risk=risk,
                  monte_carlo=mc)
    validate_scene(scene, source)
    return scene


def _time_weights(scene: Scene, source: str | None) -> None:
    """Check ``risk.time_weights`` and its grid; raises SceneError naming the key."""
    r = scene.risk
    _number(r.time_weight_start, "risk.time_weight_start", source)
    _number(r.time_weight_step, "risk.time_weight_step", source, positive=True)
    if r.time_weights is None:
        return
    if len(r.time_weights) != len(scene.obstacles):
        raise _err("risk.time_weights", f"needs one row per obstacle ({len(scene.obstacles)}), "
                   f"got {len(r.time_weights)}", source)
    lengths = sorted({len(row) for row in r.time_weights})
    if lengths and (len(lengths) > 1 or lengths[0] < 2):
        raise _err("risk.time_weights", f"every row needs the same number (>= 2) of factors, got {lengths}", source)
    for i, row in enumerate(r.time_weights):
        for j, f in enumerate(row):
            _number(f, f"risk.time_weights[{i}][{j}]", source, minimum=0.0)


def validate_scene(scene: Scene, source: str | None = None) -> None:
    """Check a Scene built in code the way a file is checked; raises SceneError naming the key."""
    ag = scene.agent
    _choice(ag.model, "agent.model", AGENT_MODELS, source)
    for key, value in (("agent.start", ag.start), ("agent.goal", ag.goal)):
        _pair(list(value), key, source)
    _number(ag.max_speed, "agent.max_speed", source, positive=True)
    if ag.goal_heading is not None:
        _number(ag.goal_heading, "agent.goal_heading", source)
        _number(ag.goal_heading_tolerance, "agent.goal_heading_tolerance", source, positive=True)
        if ag.model == "line":
            raise _err("agent.goal_heading", "the line model has no heading", source)
    _number(scene.safe_distance, "safe_distance", source, positive=True)
    for check, value, key in ((check_mode, scene.risk.mode, "risk.mode"),
                              (check_relevance, scene.risk.relevance, "risk.relevance")):
        try:  # the core's own rule, so that each set of names is checked in one place
            check(value, key)
        except (TypeError, ValueError) as exc:
            raise SceneError(f"{source}: {exc}" if source else str(exc)) from None
    _choice(scene.risk.obstacle_weights, "risk.obstacle_weights", OBSTACLE_WEIGHTS, source)
    if not isinstance(scene.risk.track_relevance, bool):
        raise _err("risk.track_relevance", f"expected true or false, got {scene.risk.track_relevance!r}", source)
    _number(scene.risk.weight, "risk.weight", source, minimum=0.0)
    _number(scene.risk.relevance_spread, "risk.relevance_spread", source, minimum=0.0)
    _number(scene.risk.track_width, "risk.track_width", source, positive=True)
    _number(scene.risk.constraint_power, "risk.constraint_power", source, positive=True)
    _number(scene.risk.super_gaussian_order, "risk.super_gaussian_order", source, positive=True)
    if scene.risk.travel_time_bound is not None:
        _number(scene.risk.travel_time_bound, "risk.travel_time_bound", source, positive=True)
    factors = scene.risk.obstacle_weight_factors
    if factors is not None:
        if len(factors) != len(scene.obstacles):
            raise _err("risk.obstacle_weight_factors",
                       f"needs one factor per obstacle ({len(scene.obstacles)}), got {len(factors)}", source)
        for i, f in enumerate(factors):
            _number(f, f"risk.obstacle_weight_factors[{i}]", source, positive=True)
    _time_weights(scene, source)
    _integer(scene.monte_carlo.samples, "monte_carlo.samples", source, 1)
    _integer(scene.monte_carlo.seed, "monte_carlo.seed", source, 0)
    if ag.model == "line" and (ag.start[1] != 0.0 or ag.goal[1] != 0.0):
        raise _err("agent.goal" if ag.goal[1] != 0.0 else "agent.start",
                   "the line model moves on the x-axis: y must be 0", source)
    for i, ob in enumerate(scene.obstacles):
        key = f"obstacles[{i}]"
        _pair(list(ob.position), f"{key}.position", source)
        _pair(list(ob.velocity), f"{key}.velocity", source)
        _pair(list(ob.velocity_variance), f"{key}.velocity_variance", source, non_negative=True)
        if ob.radius is not None:
            _number(ob.radius, f"{key}.radius", source, positive=True)
        if ob.track_half_width is not None:
            _number(ob.track_half_width, f"{key}.track_half_width", source, positive=True)
        if ag.model == "line" and ob.track_half_width is None:
            raise _err(f"{key}.track_half_width", "required by the line model", source)
        r = scene.safe_distance_of(ob)
        p0 = np.asarray(ob.position)
        if np.hypot(*(np.asarray(ag.start) - p0)) < r:
            raise _err("agent.start", f"inside the safe distance {r} of obstacle {ob.id!r} at t = 0", source)
        if np.hypot(*(np.asarray(ag.goal) - p0)) < r:
            raise _err("agent.goal", f"inside the safe distance {r} of obstacle {ob.id!r} at t = 0", source)


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scenario file; raises SceneError naming the key and the file."""
    path = Path(path)
    source = str(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise SceneError(f"{source}: cannot read: {exc.strerror or exc}") from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise SceneError(f"{source}: not valid YAML: {exc}") from exc
    return scene_from_dict(data, source)


def scenario_dir() -> Path:
    """The folder of the reference scenarios: the installed share folder, else the source tree."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:  # no ROS index available: use the source tree
        pass
    else:
        try:
            share = Path(get_package_share_directory("rcs_planner")) / "config" / "scenarios"
            if share.is_dir():
                return share
        except (PackageNotFoundError, ValueError, OSError):  # not installed in an ament prefix
            pass
    return Path(__file__).resolve().parents[2] / "config" / "scenarios"  # rcs_planner/planning/scene.py


def resolve_scenario(name_or_path: str | Path) -> Path:
    """A path as given if it exists, else the reference scenario of that name."""
    path = Path(name_or_path)
    if path.exists():
        return path
    candidate = scenario_dir() / (path.name if path.suffix else f"{path.name}.yaml")
    return candidate if candidate.exists() else path
