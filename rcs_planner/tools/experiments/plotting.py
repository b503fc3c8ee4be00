"""Plot helpers the experiments' figures share (matplotlib is imported on first use, with the Agg
backend)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable

import numpy as np

from rcs_planner.core.solver import squared_norms
from rcs_planner.planning.scene import Scene


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig: Any, path: Path) -> str:
    """Save ``fig`` to ``path``, close it and return the file name."""
    fig.savefig(path, dpi=110, bbox_inches="tight")
    pyplot().close(fig)
    return path.name


def colors(n: int, cmap: str = "viridis") -> list:
    """``n`` colours spread over the colour map ``cmap``."""
    import matplotlib

    colormap = matplotlib.colormaps[cmap]
    return [colormap(0.9 * i / max(n - 1, 1)) for i in range(n)]


def sq_history(values: np.ndarray) -> np.ndarray:
    """Sum of squares over (constraints, parameters) at each knot of a (K, ng, np) history."""
    return squared_norms(values)


def draw_obstacle(ax: Any, scene: Scene, t: float, *, alpha: float = 0.25, label: str | None = None) -> None:
    """The safe-distance discs of the nominal obstacles at time ``t``."""
    import matplotlib.patches as mpatches

    for i, ob in enumerate(scene.obstacles):
        c = ob.position_at(t)
        ax.add_patch(mpatches.Circle(tuple(c), scene.safe_distance_of(ob), color="tab:red", alpha=alpha, lw=0,
                                     label=label if i == 0 else None))


def obstacle_paths(ax: Any, scene: Scene, t_end: float) -> None:
    """Arrows along the nominal obstacle motion from t = 0 to ``t_end``."""
    for ob in scene.obstacles:
        a, b = ob.position_at(0.0), ob.position_at(t_end)
        ax.annotate("", xy=tuple(b), xytext=tuple(a),
                    arrowprops={"arrowstyle": "->", "color": "tab:red", "alpha": 0.5, "ls": "--"})


def same_limits(axes: Iterable[Any]) -> None:
    """Give all ``axes`` the union of their data limits (equal-aspect panels then match in size)."""
    axes = list(axes)
    xs = [ax.get_xlim() for ax in axes]
    ys = [ax.get_ylim() for ax in axes]
    for ax in axes:
        ax.set_xlim(min(x[0] for x in xs), max(x[1] for x in xs))
        ax.set_ylim(min(y[0] for y in ys), max(y[1] for y in ys))
