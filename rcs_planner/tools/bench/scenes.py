"""The benchmark's reference multi-obstacle scenes (``multi_n{N}``) and their scenario-file form."""

from __future__ import annotations

from rcs_planner.planning.scene import Agent, MonteCarloConfig, Obstacle, RiskConfig, Scene, validate_scene


def multi_scene(n: int, weight: float = 0.33, *, length: float = 30.0, offset: float = 5.0, speed: float = 0.25,
                variance: float = 0.1, safe_distance: float = 1.0, max_speed: float = 1.0,
                decimals: int | None = 4, samples: int = 1000, seed: int = 0) -> Scene:
    """The reference multi-obstacle scene with ``n`` obstacles (``multi_n{n}``).

    A unicycle goes from (0, 0) to (``length``, 0); obstacle i of n (from 1) starts at
    x = length i / (n + 1) (rounded to ``decimals`` like the reference files; None keeps it
    exact), ``offset`` off the x-axis on alternating sides (odd i above), and moves towards the
    axis at ``speed``, with variance ``variance`` on that velocity component only.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise ValueError(f"n: expected an integer >= 0, got {n!r}")
    obstacles = []
    for i in range(1, n + 1):
        x = length * i / (n + 1)
        if decimals is not None:
            x = round(x, decimals)
        side = 1.0 if i % 2 else -1.0
        obstacles.append(Obstacle(position=(x, side * offset), velocity=(0.0, -side * speed),
                                  velocity_variance=(0.0, variance), id=f"o{i}"))
    scene = Scene(
        name=f"multi_n{n}",
        agent=Agent(model="unicycle", start=(0.0, 0.0), goal=(length, 0.0), max_speed=max_speed),
        safe_distance=safe_distance,
        obstacles=tuple(obstacles),
        risk=RiskConfig(weight=weight, mode="rcs", relevance="logistic_derivative", constraint_power=1.0),
        monte_carlo=MonteCarloConfig(samples=samples, seed=seed),
    )
    validate_scene(scene)
    return scene


def scene_to_dict(scene: Scene) -> dict:
    """The scenario-file mapping of a (distance-constraint) scene."""
    ag = scene.agent
    return {
        "name": scene.name,
        "agent": {"model": ag.model, "start": list(ag.start), "goal": list(ag.goal), "max_speed": ag.max_speed},
        "safe_distance": scene.safe_distance,
        "obstacles": [{"id": o.id, "position": list(o.position), "velocity": list(o.velocity),
                       "velocity_variance": list(o.velocity_variance)} for o in scene.obstacles],
        "risk": {"weight": scene.risk.weight, "mode": scene.risk.mode, "relevance": scene.risk.relevance,
                 "constraint_power": scene.risk.constraint_power},
        "monte_carlo": {"samples": scene.monte_carlo.samples, "seed": scene.monte_carlo.seed},
    }
