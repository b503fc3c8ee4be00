"""Running the experiments: the registry by name, the headline numbers of each run as
results/NAME.json, and the command line of ``rcs-experiments``."""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from rcs_planner.tools.experiments import (
    car_vs_train,
    constraint_forms,
    multi_obstacle,
    relevance,
    sensitivity_map,
    single_obstacle,
    turns,
)
from rcs_planner.tools.experiments.common import Context
from rcs_planner.tools.experiments.results import write_results

#: The experiments by name, in the order of RESULTS.md.
EXPERIMENTS: dict[str, Callable[[Context], dict]] = {
    "sensitivity_map": sensitivity_map.run,
    "single_obstacle": single_obstacle.run,
    "relevance": relevance.run,
    "constraint_forms": constraint_forms.run,
    "car_vs_train": car_vs_train.run,
    "multi_obstacle": multi_obstacle.run,
    "turns": turns.run,
}


def jsonable(value: Any) -> Any:
    """``value`` with NumPy scalars as Python numbers and tuples as lists, keys as strings."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return float(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def run(name: str, ctx: Context) -> dict:
    """Run one experiment, save its headline numbers as results/NAME.json and return them."""
    start = time.perf_counter()
    headline = EXPERIMENTS[name](ctx)
    headline["elapsed_s"] = time.perf_counter() - start
    headline["quick"] = ctx.quick
    headline["codegen"] = ctx.codegen
    headline["cpu_count"] = os.cpu_count()
    headline["jobs"] = ctx.jobs
    headline["plans"] = len(headline.get("rows", []))
    text = json.dumps(jsonable(headline), indent=1, allow_nan=True)
    (ctx.results / f"{name}.json").write_text(text)
    return headline


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``rcs-experiments``."""
    parser = argparse.ArgumentParser(
        prog="rcs-experiments",
        description="Rerun the paper's experiments on the reference scenarios and write figures, tables and "
                    "RESULTS.md.",
    )
    parser.add_argument("--out", type=Path, default=Path("docs"), help="output folder (default: docs)")
    parser.add_argument("--only", nargs="+", choices=list(EXPERIMENTS), metavar="NAME",
                        help=f"run only these experiments: {', '.join(EXPERIMENTS)}")
    parser.add_argument("--quick", action="store_true", help="reduced sweeps for a smoke test")
    parser.add_argument("--codegen", action="store_true",
                        help="solve with compiled functions (needs a C compiler; built in the background once per "
                             "problem structure and cached on disk; interpreted until then)")
    parser.add_argument("--jobs", type=_jobs, default=1, metavar="J",
                        help="run the independent budget searches (and the turn test's cases) in J worker "
                             "processes (default 1: in this process; the same results, sooner with up to one job "
                             "per core)")
    return parser


def _jobs(text: str) -> int:
    """The ``--jobs`` count: an integer >= 1."""
    try:
        jobs = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--jobs must be an integer >= 1, got {text!r}") from None
    if jobs < 1:
        raise argparse.ArgumentTypeError(f"--jobs must be an integer >= 1, got {jobs}")
    return jobs


def main(argv: Sequence[str] | None = None) -> int:
    """Run the experiments named on the command line and write RESULTS.md; returns the exit status."""
    args = build_parser().parse_args(argv)
    ctx = Context(out=args.out, quick=args.quick, codegen=args.codegen, jobs=args.jobs)
    names = args.only or list(EXPERIMENTS)
    start = time.perf_counter()
    try:
        for name in names:
            headline = run(name, ctx)
            print(f"{name}: done in {headline['elapsed_s']:.1f} s, figures {', '.join(headline['figures'])}",
                  flush=True)
    finally:
        ctx.close()
    results = write_results(args.out)
    print(f"wrote {results} ({time.perf_counter() - start:.1f} s)", flush=True)
    return 0
