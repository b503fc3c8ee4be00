"""The ``rcs-bench`` command: arguments, the sections in order, the summary table and the report."""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Callable, Iterator

from rcs_planner.tools.bench.command_line import section_cli
from rcs_planner.tools.bench.config import SECTIONS, SUMMARY_HEADER, VARIANTS, BenchConfig, SectionOutput
from rcs_planner.tools.bench.hostile import section_hostile
from rcs_planner.tools.bench.levers import section_levers
from rcs_planner.tools.bench.measure import Bench
from rcs_planner.tools.bench.montecarlo import section_montecarlo
from rcs_planner.tools.bench.node import section_node
from rcs_planner.tools.bench.ours import section_ours
from rcs_planner.tools.bench.peer_comparison import section_peers
from rcs_planner.tools.bench.profiling import section_profile
from rcs_planner.tools.bench.report import read_previous, render
from rcs_planner.tools.bench.risk_searches import section_risk
from rcs_planner.tools.bench.scaling import section_scaling
from rcs_planner.tools.bench.stats import log


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``rcs-bench``."""
    p = argparse.ArgumentParser(prog="rcs-bench", description="Benchmark the planner and write BENCHMARKS.md.")
    p.add_argument("--quick", action="store_true",
                   help="smoke run: fewer repeats, N in {1, 2, 5}, intervals {20, 40}, the interpreted SQP only")
    p.add_argument("--out", type=Path, default=Path("docs"), help="folder of BENCHMARKS.md (default docs)")
    p.add_argument("--only", nargs="+", choices=SECTIONS, metavar="SECTION",
                   help=f"run only these sections ({', '.join(SECTIONS)}); the others are kept from the file")
    p.add_argument("--profile", action="store_true",
                   help="cProfile a cold plan and a warm re-solve (N = 10) and print the top entries and Ipopt's "
                        "timing split (runs only the profile section unless --only names others)")
    p.add_argument("--obstacles", type=int, nargs="+", metavar="N", help="obstacle counts (replaces every N list)")
    p.add_argument("--intervals", type=int, nargs="+", metavar="K", help="interval counts of the scaling sweep")
    p.add_argument("--variants", nargs="+", choices=VARIANTS, metavar="VARIANT",
                   help="solver variants to measure (sqp, sqp_compiled, ipopt)")
    return p


@contextlib.contextmanager
def _codegen_cache(active: bool) -> Iterator[None]:
    """A temporary cache folder for compiled functions while ``active`` (unless RCS_PLANNER_CACHE is set)."""
    if not active or os.environ.get("RCS_PLANNER_CACHE"):
        yield
        return
    saved = os.environ.get("RCS_PLANNER_CACHE")
    folder = tempfile.mkdtemp(prefix="rcs_bench_codegen_")
    os.environ["RCS_PLANNER_CACHE"] = folder
    try:
        yield
    finally:
        if saved is None:
            os.environ.pop("RCS_PLANNER_CACHE", None)
        else:
            os.environ["RCS_PLANNER_CACHE"] = saved
        shutil.rmtree(folder, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``rcs-bench``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    cfg = BenchConfig.quick_config() if args.quick else BenchConfig()
    if args.obstacles:
        if any(n < 1 for n in args.obstacles):
            print("rcs-bench: error: --obstacles: counts must be >= 1", file=sys.stderr)
            return 2
        cfg = cfg.with_obstacles(tuple(sorted(set(args.obstacles))))
    if args.intervals:
        if any(k < 2 for k in args.intervals):
            print("rcs-bench: error: --intervals: counts must be >= 2", file=sys.stderr)
            return 2
        cfg = replace(cfg, intervals=tuple(sorted(set(args.intervals))))
    if args.variants:
        cfg = replace(cfg, variants=tuple(v for v in VARIANTS if v in args.variants))
    sections = list(args.only or ([] if args.profile else SECTIONS))
    if args.profile and "profile" not in sections:
        sections.append("profile")
    bench = Bench(cfg)
    runners: dict[str, Callable[[], SectionOutput]] = {
        "ours": lambda: section_ours(bench),
        "levers": lambda: section_levers(bench),
        "peers": lambda: section_peers(bench),
        "scaling": lambda: section_scaling(bench),
        "montecarlo": lambda: section_montecarlo(bench),
        "node": lambda: section_node(bench),
        "hostile": lambda: section_hostile(bench),
        "cli": lambda: section_cli(bench),
        "profile": lambda: section_profile(bench, echo=args.profile),
        "risk": lambda: section_risk(bench),
    }
    clock = time.perf_counter()
    parts: dict[str, SectionOutput] = {}
    with _codegen_cache(True):
        try:
            for key in SECTIONS:
                if key in sections:
                    parts[key] = runners[key]()
        finally:
            bench.close()
    rows = [r for key in SECTIONS if key in parts for r in parts[key].summary]
    widths = [max(len(str(r[i])) for r in [SUMMARY_HEADER, *rows]) for i in range(len(SUMMARY_HEADER))]
    for row in [SUMMARY_HEADER, ["-" * w for w in widths], *rows]:
        print("  ".join(str(c).ljust(w) for c, w in zip(row, widths)).rstrip())
    args.out.mkdir(parents=True, exist_ok=True)
    target = args.out / "BENCHMARKS.md"
    shown = [a for i, a in enumerate(argv) if a != "--out" and (i == 0 or argv[i - 1] != "--out")
             and not a.startswith("--out=")]
    command = " ".join(["rcs-bench", *shown])
    target.write_text(render(parts, read_previous(target), command))
    log(f"wrote {target} in {time.perf_counter() - clock:.0f} s")
    return 0
