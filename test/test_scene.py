"""Scenario files: the reference set loads, and every class of bad file names its key and file."""

from __future__ import annotations

import pytest
import yaml

from rcs_planner.planning.scene import SceneError, load_scene, scenario_dir

REFERENCE = ["single_obstacle", "car_vs_train", "multi_n2", "multi_n3", "multi_n5", "multi_n10"]


@pytest.mark.parametrize("name", REFERENCE)
def test_reference_scenarios_load(name):
    scene = load_scene(scenario_dir() / f"{name}.yaml")
    assert scene.name == name
    assert scene.obstacles


def test_defaults_fill_missing_keys(tmp_path):
    path = tmp_path / "minimal.yaml"
    path.write_text(yaml.safe_dump({"obstacles": [{"position": [10.0, 5.0], "velocity": [0.0, -0.25]}]}))
    scene = load_scene(path)
    assert scene.agent.model == "unicycle" and scene.agent.goal == (30.0, 0.0)
    assert scene.risk.mode == "rcs" and scene.risk.relevance == "logistic_derivative"
    assert scene.monte_carlo.samples == 1000 and scene.obstacles[0].velocity_variance == (0.0, 0.0)
    assert scene.obstacles[0].id == "o1"


def _base() -> dict:
    return yaml.safe_load((scenario_dir() / "multi_n2.yaml").read_text())


BAD = [
    ("unknown top key", lambda d: d.update(colour="red"), "colour"),
    ("unknown agent key", lambda d: d["agent"].update(wheels=4), "agent.wheels"),
    ("unknown model", lambda d: d["agent"].update(model="hovercraft"), "agent.model"),
    ("unknown obstacle key", lambda d: d["obstacles"][0].update(mass=3), "obstacles[0].mass"),
    ("unknown mode", lambda d: d["risk"].update(mode="fancy"), "risk.mode"),
    ("unknown relevance", lambda d: d["risk"].update(relevance="sigmoid"), "risk.relevance"),
    ("unknown obstacle weights", lambda d: d["risk"].update(obstacle_weights="heaviest"), "risk.obstacle_weights"),
    ("track relevance not a bool", lambda d: d["risk"].update(track_relevance="yes"), "risk.track_relevance"),
    ("negative spread relevance", lambda d: d["risk"].update(relevance_spread=-0.5), "risk.relevance_spread"),
    ("NaN spread relevance", lambda d: d["risk"].update(relevance_spread=float("nan")), "risk.relevance_spread"),
    ("zero track width", lambda d: d["risk"].update(track_width=0.0), "risk.track_width"),
    ("text track width", lambda d: d["risk"].update(track_width="wide"), "risk.track_width"),
    ("wrong type", lambda d: d["agent"].update(max_speed="fast"), "agent.max_speed"),
    ("wrong type list", lambda d: d["obstacles"][0].update(position=[1.0]), "obstacles[0].position"),
    ("wrong type samples", lambda d: d["monte_carlo"].update(samples=10.5), "monte_carlo.samples"),
    ("negative variance", lambda d: d["obstacles"][1].update(velocity_variance=[0.0, -0.1]),
     "obstacles[1].velocity_variance[1]"),
    ("negative distance", lambda d: d.update(safe_distance=-1.0), "safe_distance"),
    ("negative weight", lambda d: d["risk"].update(weight=-0.5), "risk.weight"),
    ("nan", lambda d: d["obstacles"][0].update(velocity=[float("nan"), 0.0]), "obstacles[0].velocity[0]"),
    ("infinity", lambda d: d["agent"].update(goal=[float("inf"), 0.0]), "agent.goal[0]"),
    ("start inside", lambda d: d["obstacles"][0].update(position=[0.5, 0.0]), "agent.start"),
    ("goal inside", lambda d: d["obstacles"][0].update(position=[29.5, 0.3]), "agent.goal"),
    ("missing velocity", lambda d: d["obstacles"][0].pop("velocity"), "obstacles[0].velocity"),
]


@pytest.mark.parametrize("label,mutate,key", BAD, ids=[b[0] for b in BAD])
def test_bad_scenarios_name_key_and_file(tmp_path, label, mutate, key):
    data = _base()
    mutate(data)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(SceneError) as info:
        load_scene(path)
    message = str(info.value)
    assert key in message and str(path) in message, message


def test_unreadable_and_invalid_yaml(tmp_path):
    with pytest.raises(SceneError, match="cannot read"):
        load_scene(tmp_path / "absent.yaml")
    path = tmp_path / "broken.yaml"
    path.write_text("agent: [unclosed\n")
    with pytest.raises(SceneError, match="not valid YAML"):
        load_scene(path)
