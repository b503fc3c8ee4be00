"""Section 8 (``cli``): the ``rcs-plan`` command as a subprocess: wall time and the planning time it reports."""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from rcs_planner.planning.scene import scenario_dir
from rcs_planner.tools.bench.config import LIMITS, SectionOutput
from rcs_planner.tools.bench.measure import Bench
from rcs_planner.tools.bench.scenes import multi_scene, scene_to_dict
from rcs_planner.tools.bench.stats import Timing, log, ms, table, target_row


def _rcs_plan_command() -> list[str]:
    script = Path(sys.executable).parent / "rcs-plan"
    if script.exists():
        return [str(script)]
    return [sys.executable, "-m", "rcs_planner.tools.cli"]


def _run_cli(path: Path, out: Path, extra: list[str]) -> tuple[float, float | None, str, float | None]:
    """(process wall time, reported solve_time_s or None, status text, reported build_time_s or None) of one
    rcs-plan run."""
    clock = time.perf_counter()
    proc = subprocess.run(_rcs_plan_command() + ["--scenario", str(path), "--json", str(out), *extra],
                          capture_output=True, text=True, timeout=1800, stdin=subprocess.DEVNULL)
    wall = time.perf_counter() - clock
    if proc.returncode not in (0, 1) or not out.exists():
        return wall, None, f"exit {proc.returncode}: {proc.stderr.strip()[-120:]}", None
    data = json.loads(out.read_text())
    out.unlink()
    build = data.get("build_time_s")
    return wall, float(data["solve_time_s"]), str(data["status"]), None if build is None else float(build)


def section_cli(bench: Bench) -> SectionOutput:
    """Section 8: the cold ``rcs-plan`` command as a subprocess."""
    cfg = bench.cfg
    variants = [("defaults", [])]
    if "sqp_compiled" in bench.variants:
        variants.append(("--codegen", ["--codegen"]))
    variants.append(("--solver ipopt", ["--solver", "ipopt"]))
    rows, summary = [], []
    with tempfile.TemporaryDirectory(prefix="rcs_bench_cli_") as tmp:
        for n in cfg.cli_obstacles:
            path = scenario_dir() / f"multi_n{n}.yaml"
            if not path.exists():
                path = Path(tmp) / f"multi_n{n}.yaml"
                path.write_text(yaml.safe_dump(scene_to_dict(multi_scene(n)), sort_keys=False))
            for label, extra in variants:
                if "ipopt" in extra and n not in cfg.ipopt_obstacles:
                    continue
                log(f"cli: N = {n}, {label}")
                first = ""
                if "--codegen" in extra:  # the first run compiles the functions into the cache
                    wall, _solve, status, _build = _run_cli(path, Path(tmp) / "first.json", extra)
                    first = f"first run {ms(wall, 0)} ms (compiles unless the cache holds the library)"
                walls, solves, builds, status = [], [], [], ""
                for _ in range(cfg.cli_repeats):
                    wall, solve, status, build = _run_cli(path, Path(tmp) / "plan.json", extra)
                    walls.append(wall)
                    if solve is None:
                        break
                    solves.append(solve)
                    if build is not None:
                        builds.append(build)
                wall_t, solve_t, build_t = Timing(walls), Timing(solves), Timing(builds)
                rows.append([n, label, status, len(walls), ms(wall_t.median, 0), ms(wall_t.p95, 0),
                             ms(solve_t.median, 0), ms(solve_t.p95, 0), ms(build_t.median, 0), first])
                if n == 2:
                    summary.append(target_row(f"rcs-plan solve_time_s, N = {n} ({label})", solve_t.median,
                                              solve_t.p95, LIMITS["cli_2"], "fresh process, reported by the "
                                              "command; includes the build", "cli"))
                    summary.append([f"rcs-plan process wall time, N = {n} ({label})", ms(wall_t.median),
                                    ms(wall_t.p95), "", "", "subprocess: interpreter, imports, plan, P_c, JSON",
                                    "cli"])
    lines = [
        f"`rcs-plan --scenario multi_n<N>.yaml --json OUT` ({cfg.cli_repeats} runs each, its defaults: "
        f"{bench.cli['intervals']} intervals, up to {bench.cli['max_starts']} starts, the SQP solver with "
        "interpreted functions, the starts in turn): the process wall time (interpreter start, imports, build, "
        "cold multi-start plan, 1000-sample P_c, JSON) and the planning time the command reports (`solve_time_s`: "
        "building the problem in this fresh process, and the cold multi-start plan; `build_time_s` of it is the "
        "build). With `--codegen` the compiled functions come from the on-disk cache filled by a first run (its "
        "compile is not counted): the solver kept across processes. `--solver ipopt` is Ipopt on the full NLP "
        "with its starts in 2 forked processes. Times in ms.",
        "",
        *table(["N", "options", "status", "runs", "wall median", "wall p95", "solve_time_s median",
                "solve_time_s p95", "of which build_time_s, median", "note"], rows),
    ]
    return SectionOutput(lines, summary)
