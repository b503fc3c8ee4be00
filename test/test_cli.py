"""``rcs-plan`` round trips: JSON keys, exit codes and messages."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from rcs_planner.planning.budget import MAX_SOLVES
from rcs_planner.planning.exact_risk import exact_collision_probability
from rcs_planner.planning.risk import collision_probability
from rcs_planner.planning.scene import load_scene, scenario_dir
from rcs_planner.tools.cli import main

KEYS = {"scenario", "status", "travel_time", "t", "x", "y", "heading", "speed", "collision_probability",
        "collision_probability_method", "collision_probability_se", "min_clearance", "solve_time_s",
        "build_time_s", "iterations", "starts", "risk_cost", "nominal_cost", "settings"}


def test_json_round_trip(tmp_path, capsys):
    out = tmp_path / "plan.json"
    png = tmp_path / "plan.png"
    code = main(["--scenario", str(scenario_dir() / "multi_n2.yaml"), "--weight", "0.5", "--samples", "300",
                 "--seed", "3", "--track-relevance", "--relevance-spread", "0.25", "--json", str(out),
                 "--plot", str(png)])
    assert code == 0
    printed = capsys.readouterr().out
    for word in ("solved", "travel time", "collision prob.", "solve time", "starts"):
        assert word in printed
    data = json.loads(out.read_text())
    assert set(data) == KEYS
    assert data["scenario"] == "multi_n2" and data["status"] == "solved"
    assert len(data["t"]) == len(data["x"]) == len(data["y"]) == len(data["heading"]) == len(data["speed"]) == 41
    assert data["t"][0] == 0.0 and data["t"][-1] == pytest.approx(data["travel_time"])
    assert data["settings"]["risk"]["weight"] == 0.5 and data["settings"]["risk"]["track_relevance"] is True
    assert data["settings"]["risk"]["relevance_spread"] == 0.25 and data["settings"]["risk"]["track_width"] == 2.0
    assert data["settings"]["monte_carlo"] == {"samples": 300, "seed": 3}
    assert data["settings"]["intervals"] == 40 and "solver" in data["settings"]
    assert data["starts"] >= 1 and data["iterations"] >= 1 and data["solve_time_s"] > 0
    assert 0.0 < data["build_time_s"] < data["solve_time_s"]  # a fresh planner builds its NLP
    # the reported probability is reproduced from the JSON knots alone: exactly (one uncertain
    # component per obstacle), and the Monte Carlo estimate agrees with it within its error
    scene = load_scene(scenario_dir() / "multi_n2.yaml")
    t, xy = np.array(data["t"]), np.column_stack([data["x"], data["y"]])
    assert data["collision_probability_method"] == "exact" and data["collision_probability_se"] == 0.0
    assert exact_collision_probability(t, xy, list(scene.obstacles), [1.0, 1.0]) == data["collision_probability"]
    mc = collision_probability(t, xy, list(scene.obstacles), [1.0, 1.0], samples=20_000, seed=3)
    assert abs(mc - data["collision_probability"]) < 4.0 * np.sqrt(mc * (1 - mc) / 20_000) + 1e-3
    assert png.stat().st_size > 10_000


def test_line_model_has_speed_but_no_heading(tmp_path):
    out = tmp_path / "car.json"
    assert main(["--scenario", "car_vs_train", "--samples", "100", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert "speed" in data and "heading" not in data
    assert all(abs(v) < 1e-12 for v in data["y"])


def test_not_solved_exits_1(tmp_path):
    # a goal that cannot be reached: a static wall of obstacles around it
    data = yaml.safe_load((scenario_dir() / "multi_n2.yaml").read_text())
    data["agent"]["goal"] = [10.0, 0.0]
    data["obstacles"] = [{"position": [float(10.0 + 1.5 * np.cos(a)), float(1.5 * np.sin(a))], "velocity": [0.0, 0.0]}
                         for a in np.linspace(0, 2 * np.pi, 12, endpoint=False)]
    path = tmp_path / "trapped.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["--scenario", str(path), "--max-starts", "2", "--samples", "10"]) == 1


@pytest.mark.slow
@pytest.mark.parametrize("mutate,key", [
    (lambda d: d.update(colour="red"), "colour"),
    (lambda d: d["agent"].update(model="hovercraft"), "agent.model"),
    (lambda d: d["agent"].update(max_speed="fast"), "agent.max_speed"),
    (lambda d: d["obstacles"][0].update(velocity_variance=[0.0, -1.0]), "obstacles[0].velocity_variance"),
    (lambda d: d.update(safe_distance=-2.0), "safe_distance"),
    (lambda d: d["obstacles"][0].update(position=[float("nan"), 1.0]), "obstacles[0].position"),
    (lambda d: d["obstacles"][0].update(position=[0.2, 0.2]), "agent.start"),
])
def test_bad_scenario_exits_2_naming_the_key(tmp_path, mutate, key):
    data = yaml.safe_load((scenario_dir() / "multi_n2.yaml").read_text())
    mutate(data)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    proc = subprocess.run([sys.executable, "-m", "rcs_planner.tools.cli", "--scenario", str(path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert key in proc.stderr and str(path) in proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.slow
def test_bad_arguments_exit_2():
    for args in (["--scenario", "multi_n2", "--weight", "-1"], ["--scenario", "multi_n2", "--mode", "fancy"],
                 ["--weight", "1"]):
        proc = subprocess.run([sys.executable, "-m", "rcs_planner.tools.cli", *args], capture_output=True, text=True,
                              timeout=120)
        assert proc.returncode == 2, args
        assert "usage" in proc.stderr or "error" in proc.stderr


@pytest.mark.slow  # a whole budget search
def test_time_budget_gives_the_lowest_risk_plan_within_it(tmp_path):
    out = tmp_path / "budget.json"
    assert main(["--scenario", "multi_n2", "--time-budget", "1.1", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert set(data) == KEYS | {"weight_used", "nominal_travel_time", "budget"}
    assert data["budget"]["kind"] == "time" and data["budget"]["value"] == 1.1
    assert 1 <= data["budget"]["solves"] <= MAX_SOLVES
    assert data["travel_time"] <= 1.1 * data["nominal_travel_time"] * (1 + 1e-9)
    assert data["weight_used"] > 0.0 and data["settings"]["risk"]["weight"] == data["weight_used"]
    # the budget is the plan's travel time bound; weight factors, if any, in the obstacles' order
    assert data["budget"]["travel_time_bound"] == data["settings"]["risk"]["travel_time_bound"]
    assert data["budget"]["travel_time_bound"] == pytest.approx(1.1 * data["nominal_travel_time"], rel=1e-5)
    factors = data["budget"]["obstacle_weight_factors"]
    assert factors == data["settings"]["risk"]["obstacle_weight_factors"]
    assert data["budget"]["track_relevance"] == data["settings"]["risk"]["track_relevance"]
    assert data["budget"]["relevance_spread"] == data["settings"]["risk"]["relevance_spread"]
    assert data["budget"]["track_width"] == data["settings"]["risk"]["track_width"]
    assert factors is None or (len(factors) == 2 and min(factors) > 0.0)
    # time weights fitted to a path, if the chosen plan has them: the plan's own, one row per obstacle
    rows = data["budget"]["time_weights"]
    assert rows == data["settings"]["risk"]["time_weights"]
    assert rows is None or (len(rows) == 2 and min(min(row) for row in rows) >= 0.0)
    # lower than the nominal plan's exact P_c
    scene = load_scene(scenario_dir() / "multi_n2.yaml")
    t = np.linspace(0.0, data["nominal_travel_time"], 41)
    straight = np.column_stack([t * 30.0 / t[-1], np.zeros_like(t)])
    assert data["collision_probability"] < exact_collision_probability(t, straight, list(scene.obstacles), [1.0, 1.0])


@pytest.mark.slow  # a whole budget search
def test_risk_budget_is_met_or_reported_unattainable(tmp_path):
    out = tmp_path / "risk.json"
    assert main(["--scenario", "multi_n2", "--risk-budget", "0.2", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["budget"] == {"kind": "risk", "value": 0.2, "solves": data["budget"]["solves"], "time_limited": False,
                              "obstacle_weights": data["settings"]["risk"]["obstacle_weights"],
                              "obstacle_weight_factors": None, "travel_time_bound": None,
                              "time_weights": None, "time_weight_start": 0.0, "time_weight_step": 1.0,
                              "track_relevance": data["settings"]["risk"]["track_relevance"],
                              "relevance_spread": data["settings"]["risk"]["relevance_spread"],
                              "track_width": data["settings"]["risk"]["track_width"]}
    assert data["budget"]["obstacle_weights"] in ("uniform", "crossing_time")
    assert data["collision_probability"] <= 0.2 and data["status"] == "solved"
    assert main(["--scenario", "multi_n2", "--risk-budget", "1e-6", "--json", str(out)]) == 1
    data = json.loads(out.read_text())
    assert data["status"] == "risk_unattainable" and data["collision_probability"] > 1e-6


@pytest.mark.parametrize("args, name", [(["--time-budget", "0.9"], "--time-budget"),
                                        (["--time-budget", "nan"], "--time-budget"),
                                        (["--risk-budget", "1.5"], "--risk-budget"),
                                        (["--risk-budget", "0"], "--risk-budget")])
def test_bad_budgets_are_refused_with_the_option(args, name, capsys):
    assert main(["--scenario", "multi_n2", *args]) == 2
    assert name in capsys.readouterr().err


def test_max_solves_bounds_the_budget_search(tmp_path):
    """--max-solves N bounds the search's solves, which the JSON reports; the plan still meets the budget."""
    out = tmp_path / "bounded.json"
    assert main(["--scenario", "multi_n2", "--time-budget", "1.1", "--max-solves", "6", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert 2 <= data["budget"]["solves"] <= 6
    assert data["travel_time"] <= 1.1 * data["nominal_travel_time"] * (1 + 1e-9)


@pytest.mark.parametrize("value", ["1", "0", "-3", "2.5", "many"])
def test_a_bad_max_solves_is_refused_with_the_option(value, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--scenario", "multi_n2", "--time-budget", "1.1", "--max-solves", value])
    assert exc.value.code == 2 and "--max-solves" in capsys.readouterr().err


def test_max_solves_without_a_budget_is_refused(capsys):
    assert main(["--scenario", "multi_n2", "--max-solves", "10"]) == 2
    assert "--max-solves" in capsys.readouterr().err


def test_max_search_time_ends_the_search_with_its_best_plan(tmp_path):
    """--max-search-time S: past the bound the search stops before its next solve, and the JSON says
    time_limited (a bound shorter than any solve leaves the nominal plan, which meets the budget)."""
    out = tmp_path / "timed.json"
    assert main(["--scenario", "multi_n2", "--time-budget", "1.1", "--max-search-time", "1e-9",
                 "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["budget"]["time_limited"] is True and data["budget"]["solves"] == 1
    assert data["weight_used"] == 0.0 and data["travel_time"] == data["nominal_travel_time"]


@pytest.mark.parametrize("args", [["--time-budget", "1.1", "--max-search-time", "0"],
                                  ["--time-budget", "1.1", "--max-search-time", "inf"],
                                  ["--max-search-time", "5"]])
def test_a_bad_or_lone_max_search_time_is_refused_with_the_option(args, capsys):
    try:
        code = main(["--scenario", "multi_n2", *args])
    except SystemExit as exc:  # argparse refuses a bad value
        code = exc.code
    assert code == 2 and "--max-search-time" in capsys.readouterr().err
