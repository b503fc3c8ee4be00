"""``BENCHMARKS.md``: the machine, the summary table and the sections, merged with an earlier report."""

from __future__ import annotations

import contextlib
import os
import platform
import re
from datetime import datetime, timezone
from pathlib import Path

import casadi as ca
import numpy as np

from rcs_planner.tools.bench.config import SECTIONS, SUMMARY_HEADER, TITLES, SectionOutput
from rcs_planner.tools.bench.stats import table


def _load() -> str:
    """The machine's 1-minute load average, as a clause of the machine line ("" where it is unknown)."""
    try:
        return f"; 1-minute load average {os.getloadavg()[0]:.2f} when the report was written"
    except (AttributeError, OSError):
        return ""


def environment() -> list[str]:
    """Machine (with its load when the report was written) and library versions."""
    import scipy

    cpu = None
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    if cpu is None:  # platform.processor() may run a command: only when the CPU model is not known
        cpu = platform.processor() or platform.machine()
    return [
        f"- {cpu}, {os.cpu_count()} logical cores, {platform.system()}{_load()}; medians and p95 are reported (with "
        "few runs the p95 is close to the largest)",
        f"- Python {platform.python_version()}, CasADi {ca.__version__} (Ipopt with MUMPS), NumPy "
        f"{np.__version__}, SciPy {scipy.__version__}",
    ]


_BEGIN = "<!-- rcs-bench section: {} -->"
_END = "<!-- rcs-bench end: {} -->"


def read_previous(path: Path) -> tuple[dict[str, list[str]], list[list[str]]]:
    """The sections (between the markers) and summary rows of an existing BENCHMARKS.md."""
    if not path.exists():
        return {}, []
    text = path.read_text()
    sections = {}
    for key in SECTIONS:
        m = re.search(re.escape(_BEGIN.format(key)) + r"\n(.*?)\n" + re.escape(_END.format(key)), text, re.S)
        if m:
            sections[key] = m.group(1).split("\n")
    rows = []
    m = re.search(re.escape(_BEGIN.format("summary")) + r"\n(.*?)\n" + re.escape(_END.format("summary")), text, re.S)
    if m:
        for line in m.group(1).split("\n")[2:]:
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if len(cells) == len(SUMMARY_HEADER):
                rows.append(cells)
    return sections, rows


def render(parts: dict[str, SectionOutput], previous: tuple[dict[str, list[str]], list[list[str]]],
           command: str) -> str:
    """The markdown of BENCHMARKS.md: the sections run now, the others from ``previous``."""
    old_sections, old_rows = previous
    rows = [r for r in old_rows if r[-1] not in parts and r[-1] in SECTIONS]
    for key in SECTIONS:
        if key in parts:
            rows += parts[key].summary
    rows.sort(key=lambda r: SECTIONS.index(r[-1]))
    lines = [
        "# Benchmarks",
        "",
        "Written by `rcs-bench` (`make bench`), which prints the summary table; `rcs-bench --only SECTION` "
        "reruns some sections and keeps the others. Scenes: the reference multi-obstacle layout "
        "(`rcs_planner.tools.bench.scenes.multi_scene`, identical to `config/scenarios/multi_n{2,3,5,10}.yaml`): "
        "obstacle i of N at x = 30 i / (N + 1), 5 m off the x-axis on alternating sides, moving towards it at 0.25 m/s "
        "with speed variance 0.1; a unicycle from (0, 0) to (30, 0); `rcs` penalty, alpha = 0.33.",
        "",
        *environment(),
        "",
        "## Summary",
        "",
        _BEGIN.format("summary"),
        *table(SUMMARY_HEADER, rows),
        _END.format("summary"),
    ]
    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    for key in SECTIONS:
        lines += ["", f"## {TITLES[key]}", "", _BEGIN.format(key)]
        if key in parts:
            lines += [f"*Measured {stamp} by `{command}`.*", "", *parts[key].lines]
        elif key in old_sections:
            lines += old_sections[key]
        else:
            lines += ["Not run yet."]
        lines.append(_END.format(key))
    return "\n".join(lines).rstrip() + "\n"
