"""Statistics and text of the benchmark: repeated timings, power-law fits, milliseconds, tables, progress."""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np


@dataclass
class Timing:
    """Repeated measurements in seconds."""

    values: list[float]

    @property
    def n(self) -> int:
        """Number of measurements."""
        return len(self.values)

    @property
    def median(self) -> float:
        """Median (nan without values)."""
        return float(np.median(self.values)) if self.values else math.nan

    @property
    def p95(self) -> float:
        """95th percentile, linear interpolation (nan without values)."""
        return float(np.percentile(self.values, 95)) if self.values else math.nan


def repeat(fn: Callable[[], Any], min_n: int, max_n: int, budget_s: float) -> list[Any]:
    """Call ``fn`` at least ``min_n`` and at most ``max_n`` times, stopping once ``budget_s`` is spent."""
    out: list[Any] = []
    start = time.perf_counter()
    while len(out) < max_n:
        out.append(fn())
        if len(out) >= min_n and time.perf_counter() - start > budget_s:
            break
    return out


def timed(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Callable[[], float]:
    """A function that calls ``fn(*args, **kwargs)`` and returns its wall time in seconds."""
    def run() -> float:
        clock = time.perf_counter()
        fn(*args, **kwargs)
        return time.perf_counter() - clock

    return run


def power_law(x: list[float], y: list[float]) -> float:
    """Exponent b of y ~ x^b by a least-squares line through (log x, log y); nan with < 2 points."""
    pts = [(a, b) for a, b in zip(x, y) if a > 0 and b > 0 and math.isfinite(b)]
    if len({a for a, _ in pts}) < 2:
        return math.nan
    lx, ly = np.log([a for a, _ in pts]), np.log([b for _, b in pts])
    return float(np.polyfit(lx, ly, 1)[0])


def ms(seconds: float | None, digits: int = 1) -> str:
    """Seconds as milliseconds text ('-' for None or nan)."""
    if seconds is None or not math.isfinite(seconds):
        return "-"
    value = seconds * 1e3
    if value >= 1000.0:
        return f"{value:,.0f}"
    return f"{value:.{digits}f}" if value >= 1.0 else f"{value:.{max(digits, 2)}f}"


def ratio(a: float, b: float) -> str:
    """a / b as 'x.yx' text ('-' when undefined)."""
    if not (math.isfinite(a) and math.isfinite(b)) or b <= 0:
        return "-"
    r = a / b
    return f"{r:.1f}x" if r >= 1.0 else f"{r:.2f}x"


def exponent(b: float) -> str:
    """A fitted exponent as text."""
    return f"{b:.2f}" if math.isfinite(b) else "?"


def cell(value: Any) -> str:
    """A table cell: text without pipes or line breaks."""
    return " ".join(str(value).replace("|", "/").split())


def table(header: list[str], rows: list[list[Any]]) -> list[str]:
    """A markdown table."""
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(cell(c) for c in row) + " |" for row in rows]
    return out


def log(text: str) -> None:
    """Progress line on stderr."""
    print(f"[rcs-bench {time.strftime('%H:%M:%S')}] {text}", file=sys.stderr, flush=True)


def target_row(label: str, median: float, p95: float, limit: float, how: str, section: str,
               met: bool | None = None) -> list[str]:
    """A summary row with a target in seconds (``met``: the verdict, when more than the median decides)."""
    if met is None:
        met = median <= limit if math.isfinite(median) else None
    verdict = "-" if met is None else ("met" if met else "not met")
    return [label, ms(median), ms(p95), f"<= {limit * 1e3:g}", verdict, how, section]
