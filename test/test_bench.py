"""The benchmark's scenes, the fairness of its peer comparison and its report (no timing assertions)."""

from __future__ import annotations

import ast
import importlib
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from rcs_planner.core.relevance import RELEVANCE, relevance_numpy
from rcs_planner.planning.guesses import initial_guesses
from rcs_planner.planning.planner import PlannerSettings, ScenePlanner, time_bounds
from rcs_planner.planning.scene import load_scene, scenario_dir, validate_scene
from rcs_planner.tools.bench import main as bench_main
from rcs_planner.tools.bench.config import TITLES, VARIANT_TITLES
from rcs_planner.tools.bench.levers import LEVER_VERDICTS, fatrop_solver, lever_figures, stage_ordered_nlp
from rcs_planner.tools.bench.peers import (
    _NUMPY_RELEVANCE,
    CasadiSingleShooting,
    PeerProblem,
    SingleShooting,
    simpson_weights,
    solve_peer,
)
from rcs_planner.tools.bench.scenes import multi_scene, scene_to_dict
from rcs_planner.tools.bench.stats import Timing, ms, power_law, ratio, repeat


@pytest.mark.parametrize("n", [2, 3, 5, 10])
def test_multi_scene_reproduces_the_reference_files(n):
    generated = multi_scene(n)
    reference = load_scene(scenario_dir() / f"multi_n{n}.yaml")
    validate_scene(generated)
    assert generated.name == reference.name
    assert generated.agent == reference.agent
    assert generated.safe_distance == reference.safe_distance
    assert generated.risk == reference.risk
    assert generated.monte_carlo == reference.monte_carlo
    assert len(generated.obstacles) == len(reference.obstacles) == n
    for g, r in zip(generated.obstacles, reference.obstacles):
        assert g.id == r.id
        assert np.allclose(g.position, r.position, atol=1e-4, rtol=0.0)
        assert g.velocity == r.velocity
        assert g.velocity_variance == r.velocity_variance
        assert g.radius == r.radius and g.track_half_width == r.track_half_width


@pytest.mark.parametrize("n", [0, 1, 20])
def test_multi_scene_extends_the_pattern(n):
    scene = multi_scene(n)
    validate_scene(scene)
    assert len(scene.obstacles) == n
    for i, ob in enumerate(scene.obstacles, start=1):
        side = 1.0 if i % 2 else -1.0
        assert ob.position == pytest.approx((30.0 * i / (n + 1), 5.0 * side), abs=1e-4)
        assert ob.velocity == (0.0, -0.25 * side)
        assert ob.velocity_variance == (0.0, 0.1)
    with pytest.raises(ValueError, match="n:"):
        multi_scene(-1)


def test_scene_to_dict_round_trips(tmp_path):
    scene = multi_scene(3)
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(scene_to_dict(scene)))
    assert load_scene(path) == scene


def test_statistics_helpers():
    t = Timing([0.001, 0.003, 0.002])
    assert t.n == 3 and t.median == pytest.approx(0.002)
    assert Timing([]).median != Timing([]).median  # nan
    assert power_law([1, 2, 4, 8], [3.0, 6.0, 12.0, 24.0]) == pytest.approx(1.0)
    assert power_law([1, 2, 4], [1.0, 4.0, 16.0]) == pytest.approx(2.0)
    assert np.isnan(power_law([2], [1.0]))
    assert ms(0.0123) == "12.3" and ms(float("nan")) == "-"
    assert ratio(3.0, 1.5) == "2.0x"
    calls = []
    assert len(repeat(lambda: calls.append(1), 2, 5, 0.0)) == 2
    assert np.allclose(simpson_weights(4) * 3, [1, 4, 2, 4, 1])


@pytest.fixture(scope="module")
def ours_n2():
    """Our best single start on multi_n2 and its result (the reference of the peers)."""
    scene = load_scene(scenario_dir() / "multi_n2.yaml")
    planner = ScenePlanner(PlannerSettings(intervals=40, substeps=4, monte_carlo=False))
    prob = planner.problem(scene)
    kwargs = prob.solve_kwargs(scene)
    bounds = time_bounds(scene)
    guesses = initial_guesses(scene, 40, planner.settings.max_starts)
    results = [prob.solver.solve(guess=g, time_bounds=bounds, **kwargs) for g in guesses]
    best = min((i for i, r in enumerate(results) if r.success), key=lambda i: results[i].cost)
    plan = planner.plan(scene)
    assert plan.solved and plan.travel_time == pytest.approx(results[best].T, rel=1e-6)
    return scene, guesses[best], results[best]


def test_peer_models_evaluate_our_objective_and_constraints(ours_n2):
    """At our optimum the peers' own models give our cost and a feasible point: the same NLP."""
    scene, _guess, result = ours_n2
    problem = PeerProblem.from_scene(scene, 40, 4)
    shooting = SingleShooting(problem)
    z = shooting.pack(result.T, result.u)
    cost, g, terminal = shooting.evaluate(z)
    assert cost == pytest.approx(result.cost, rel=1e-8)
    assert np.max(g) < 1e-6
    assert np.max(np.abs(terminal)) < 1e-6
    # the knots of the single-shooting simulation are our multiple-shooting states
    assert np.allclose(shooting.states(z)[::4], result.x, atol=1e-6)
    exact = CasadiSingleShooting(problem)
    assert exact.fun(z) == pytest.approx(cost, rel=1e-10)
    assert np.allclose(exact.ineq_fun(z), -g.reshape(-1), atol=1e-10)
    # the exact gradient agrees with a central difference of the numpy model
    grad = exact.grad(z)
    for i in (0, 5, 50):
        step = np.zeros_like(z)
        step[i] = 1e-6
        fd = (shooting.evaluate(z + step)[0] - shooting.evaluate(z - step)[0]) / 2e-6
        assert grad[i] == pytest.approx(fd, rel=1e-4, abs=1e-6)


@pytest.mark.parametrize("peer", ["opti", "slsqp_casadi", "slsqp_fd"])
def test_peers_reach_our_optimum(ours_n2, peer):
    scene, guess, result = ours_n2
    problem = PeerProblem.from_scene(scene, 40, 4, time_bounds(scene))
    res = solve_peer(peer, problem, guess, time_cap=120.0)
    assert res.success, res.message
    assert abs(res.T - result.T) / result.T < 1e-3
    assert res.max_violation < 1e-5
    assert res.iterations > 0 and res.build_time >= 0.0 and res.solve_time > 0.0


def test_peers_report_a_time_cap_instead_of_raising(ours_n2):
    scene, guess, _result = ours_n2
    problem = PeerProblem.from_scene(scene, 40, 4)
    res = solve_peer("slsqp_fd", problem, guess, time_cap=1e-6)
    assert res.status == "time_limit" and not res.success
    with pytest.raises(ValueError, match="peer"):
        solve_peer("nope", problem, guess)


@pytest.mark.parametrize("name", sorted(RELEVANCE))
def test_numpy_relevance_of_the_peers_is_the_planners(name):
    z = np.array([-800.0, -30.0, -2.0, -0.5, 0.0])
    assert np.allclose(_NUMPY_RELEVANCE[name](z), relevance_numpy(name, z), rtol=1e-12, atol=1e-300)


def test_peer_problem_refuses_what_it_does_not_model():
    scene = multi_scene(2)
    with pytest.raises(ValueError, match="substeps"):
        PeerProblem.from_scene(scene, 40, 3)
    with pytest.raises(ValueError, match="risk.mode"):
        PeerProblem.from_scene(scene.with_risk(mode="doc"), 40, 4)


EXPECTED_HEADERS = ["# Benchmarks", "## Summary"] + [f"## {title}" for title in TITLES.values()]


def test_quick_run_writes_the_report(tmp_path, capsys):
    out = tmp_path / "docs"
    code = bench_main(["--quick", "--only", "ours", "montecarlo", "--obstacles", "1", "--out", str(out)])
    assert code == 0
    text = (out / "BENCHMARKS.md").read_text()
    lines = text.splitlines()
    for header in EXPECTED_HEADERS:
        assert header in lines, header
    assert f"### {VARIANT_TITLES['sqp']}" in lines
    assert "| N | check times | P_c |" in text
    assert "Not run yet." in text  # the sections left out
    printed = capsys.readouterr().out
    assert printed.splitlines()[0].startswith("quantity")
    assert "warm re-solve" not in printed  # no N = 2 or 10 in this run: no target rows

    # a later run of another section keeps the earlier ones
    code = bench_main(["--quick", "--only", "scaling", "--obstacles", "1", "--intervals", "20", "--out", str(out)])
    assert code == 0
    merged = (out / "BENCHMARKS.md").read_text()
    assert "| N | check times | P_c |" in merged
    assert "### Against the number of intervals K (N = 1, sqp)" in merged
    assert merged.count("## 1. Our planner") == 1


@pytest.mark.slow  # a whole budget search
def test_quick_risk_section_prices_a_budget_plan_between_the_nominal_and_the_limit(tmp_path):
    """The risk section's row: the budget search kept to its bound on solves, its plan no riskier than
    the nominal one, the limit (seeded with that plan) no riskier than the plan, and the share their
    ratio of reductions; the same for the run bounded in wall time and for the node's search over DDS."""
    out = tmp_path / "docs"
    assert bench_main(["--quick", "--only", "risk", "--out", str(out)]) == 0
    text = (out / "BENCHMARKS.md").read_text()
    header = "| N | exact P_c median | p95 | nominal P_c | budget runs | budget search median | solves |"
    assert header in text
    row = next(line for line in text.splitlines() if line.startswith("| 2 |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    p0, solves, p, p_limit = float(cells[3]), int(cells[6]), float(cells[7]), float(cells[9])
    assert 0 < solves <= 30
    assert p_limit <= p <= p0 and p0 > 0
    assert abs(float(cells[10].rstrip("%")) / 100 - (p0 - p) / (p0 - p_limit)) < 0.02  # from 3-decimal P_c
    # the run bounded in wall time: within the bound on solves, no riskier than the nominal plan
    bounded_solves, p_bounded = int(cells[12].split()[0]), float(cells[13])
    assert 0 < bounded_solves <= 30 and p_bounded <= p0
    assert abs(float(cells[14].rstrip("%")) / 100 - (p0 - p_bounded) / (p0 - p_limit)) < 0.02
    # the node's search over DDS: a real node process, its chosen plan after its first (nominal) one,
    # within the bound on solves, priced exactly and no riskier than the nominal plan
    node_part = text[text.index("### The node's search over DDS"):]
    row = next(line for line in node_part.splitlines() if line.startswith("| 2 |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    first, chosen = float(cells[1].replace(",", "")), float(cells[2].replace(",", ""))
    assert 0 < first <= chosen and int(cells[3]) >= 1
    node_solves, p_node = int(cells[4].split()[0]), float(cells[5])
    assert 0 < node_solves <= 30 and p_node <= p0 + 1e-3 and cells[6] == "exact"
    assert abs(float(cells[7].rstrip("%")) / 100 - (p0 - p_node) / (p0 - p_limit)) < 0.02


def test_stage_ordered_nlp_is_the_same_problem_for_fatrop():
    """The stage-ordered NLP of the Fatrop lever has the optimum of the planner's Ipopt NLP, and Fatrop's
    structure detection accepts it."""
    scene = multi_scene(1)
    planner = ScenePlanner(PlannerSettings(intervals=12, substeps=2, max_starts=1, monte_carlo=False, method="ipopt"))
    plan = planner.plan(scene)
    assert plan.solved
    prob = planner.problem(scene)
    kwargs = prob.solve_kwargs(scene)
    P = np.asarray(prob.solver.parameters(kwargs["data"], None, None, kwargs["weight"], kwargs["members"])).ravel()
    stage = stage_ordered_nlp(prob.solver, time_bounds(scene))
    res = plan.result
    x0 = stage.pack(res.T, np.asarray(prob.solver.tp.outputs(res.w, P)[1]).T, res.u)
    fatrop = fatrop_solver(stage)
    sol = fatrop(x0=x0, p=P, lbx=stage.lbx, ubx=stage.ubx, lbg=stage.lbg, ubg=stage.ubg)
    assert fatrop.stats()["success"]
    assert stage.final_time(np.asarray(sol["x"])) == pytest.approx(plan.travel_time, rel=1e-6)
    assert float(sol["f"]) == pytest.approx(res.cost, rel=1e-6)


def test_bad_arguments_exit_2(tmp_path):
    assert bench_main(["--obstacles", "0", "--out", str(tmp_path)]) == 2
    with pytest.raises(SystemExit):
        bench_main(["--only", "nothing"])


def test_report_text_names_real_modules():
    """Every module path or dotted name the benchmark writes into its report (in backticks) exists."""
    root = Path(bench_main.__code__.co_filename).resolve().parents[3]
    named = set()
    for path in sorted((root / "rcs_planner" / "tools" / "bench").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                named.update(re.findall(r"`((?:rcs_planner|msg_adapters)[\w./]*\w)`", node.value))
    assert {"rcs_planner.tools.bench.levers.stage_ordered_nlp", "rcs_planner/tools/bench/peers.py",
            "rcs_planner.tools.bench.scenes.multi_scene"} <= named
    missing = []
    for name in sorted(named):
        if "/" in name:
            if not (root / name).exists():
                missing.append(name)
            continue
        parts = name.split(".")
        for cut in range(len(parts), 0, -1):
            try:
                obj = importlib.import_module(".".join(parts[:cut]))
                break
            except ModuleNotFoundError:
                continue
        else:
            missing.append(name)
            continue
        for attr in parts[cut:]:
            obj = getattr(obj, attr, None)
        if obj is None:
            missing.append(name)
    assert not missing, missing


@pytest.mark.slow
def test_module_runs_as_the_command(tmp_path):
    """``python -m rcs_planner.tools.bench`` is ``rcs-bench``: here its exit status 2 for bad arguments."""
    proc = subprocess.run([sys.executable, "-m", "rcs_planner.tools.bench", "--obstacles", "0", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert proc.returncode == 2, proc.stderr
    assert "--obstacles: counts must be >= 1" in proc.stderr


#: exits with 3 on SIGINT; it sets the handler itself, since a shell's background job starts with
#: SIGINT ignored, and Python then installs none
POLITE = """
import signal, time
signal.signal(signal.SIGINT, signal.default_int_handler)
try:
    print("ready", flush=True)
    time.sleep(300)
except KeyboardInterrupt:
    raise SystemExit(3)
"""
STUBBORN = """
import signal, subprocess, sys
signal.signal(signal.SIGINT, signal.SIG_IGN)
signal.signal(signal.SIGTERM, signal.SIG_IGN)
child = subprocess.Popen(["sleep", "300"])
print(child.pid, flush=True)
signal.pause()
"""


@pytest.mark.slow
def test_stopping_a_node_process_escalates_to_its_process_group():
    """The bench stops its node processes with :func:`stop_processes`: a process that exits on SIGINT gives
    its exit code; one that ignores SIGINT and SIGTERM is killed with its process group (its children too),
    within the bounded waits, and reported as forced (None)."""
    from rcs_planner.ros.processes import start_process, stop_processes

    polite = start_process([sys.executable, "-c", POLITE], os.environ, stdout=subprocess.PIPE)
    stubborn = start_process([sys.executable, "-c", STUBBORN], os.environ, stdout=subprocess.PIPE)
    assert polite.stdout.readline().strip() == b"ready"
    grandchild = int(stubborn.stdout.readline())
    clock = time.monotonic()
    codes = stop_processes([polite, stubborn], timeout=5.0, grace=1.0)
    assert time.monotonic() - clock < 5.0 + 1.0 + 1.0 + 1.0
    polite.stdout.close()
    stubborn.stdout.close()
    assert codes == [3, None]
    assert stubborn.returncode == -signal.SIGKILL
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        try:
            os.kill(grandchild, 0)
        except ProcessLookupError:
            break
        if Path(f"/proc/{grandchild}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z":
            break  # killed, waiting for its reaper
        time.sleep(0.05)
    else:
        pytest.fail("the stubborn process's child outlived stop_processes")


def test_the_machine_line_reports_the_measured_load_not_a_fixed_claim(monkeypatch):
    """The report's machine line gives the load average read when it is written, and nothing about the
    machine that the run did not measure."""
    from rcs_planner.tools.bench import report

    monkeypatch.setattr(os, "getloadavg", lambda: (1.25, 0.5, 0.25))
    line = report.environment()[0]
    assert f"{os.cpu_count()} logical cores" in line and "1-minute load average 1.25" in line
    assert "shared with other work" not in line

    def unknown():
        raise OSError("no load average here")

    monkeypatch.setattr(os, "getloadavg", unknown)
    assert "load average" not in report.environment()[0]


def test_the_levers_verdicts_state_the_runs_figures():
    """Section 2's verdicts give the ranges measured in the run (interpreted over compiled time,
    Fatrop's time per iteration over the SQP solver's, mu_strategy adaptive's changes in percent),
    and say so when the run did not measure them."""
    figures = lever_figures([(1.43, 1.9), (3.42, 3.25)], [1.33, 2.16], [(0.556, 0.754), (0.742, 1.117)])
    assert figures == {"compiled": "1.4-3.4x on warm re-solves and 1.9-3.2x on cold plans", "fatrop": "1.3-2.2x",
                       "adaptive": "iterations by -44 % to -26 % and its time by -25 % to +12 %"}
    assert lever_figures([(2.0, 2.04)], [3.0], [(0.5, 0.5)]) == {
        "compiled": "2.0x on warm re-solves and 2.0x on cold plans", "fatrop": "3.0x",
        "adaptive": "iterations by -50 % and its time by -50 %"}
    missing = lever_figures([], [], [])
    assert all("not measured in this run" in text for text in missing.values())
    verdicts = [verdict.format(**figures) for verdict in LEVER_VERDICTS]
    assert not any("{" in v or "}" in v for v in verdicts)
    assert any("1.4-3.4x on warm re-solves" in v for v in verdicts)
