"""Cross-process tests: rcs_planner_node and fake_obstacle_publisher as subprocesses over real DDS.

Both executables run as ``python -m ...`` (no entry points needed) on a private domain id with
discovery limited to this machine; a probe in the test process joins that domain. Every wait is
bounded; the processes are stopped with SIGINT or SIGTERM and must exit 0 without a traceback.
"""

from __future__ import annotations

import math
import signal
import subprocess
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from rcl_interfaces.srv import GetParameters
from rclpy.executors import SingleThreadedExecutor
from ros_helpers import (
    PARAMS_FILE,
    Probe,
    call_service,
    goal_message,
    path_xy,
    private_context,
    process_stderr,
    spin_until,
    start_ros_process,
    status_values,
    stop_ros_process,
)

from msg_adapters import DIAGNOSTIC_KEYS, pointcloud_from_obstacles
from rcs_planner.planning.scene import Obstacle

#: every test here starts the node as a subprocess
pytestmark = pytest.mark.slow

PLANNER_ARGS = ["--params-file", str(PARAMS_FILE), "-p", "intervals:=20", "-p", "substeps:=8",
                "-p", "multistart.max_starts:=2", "-p", "monte_carlo.samples:=200", "-p", "replan_rate_hz:=5.0",
                "-p", "solver.max_time_s:=10.0"]
FAKE_ARGS = ["-p", "scenario:=multi_n2.yaml", "-p", "seed:=1"]
FIRST_PLAN_S = 60.0  # process start-up, discovery and the NLP build
STOP_S = 20.0


@pytest.fixture
def probe_on(ros_env: dict[str, str]) -> Iterator[tuple[SingleThreadedExecutor, Probe]]:
    """A probe node in the subprocesses' domain, and its executor."""
    with private_context(domain_id=int(ros_env["ROS_DOMAIN_ID"]), discovery="LOCALHOST") as context:
        executor = SingleThreadedExecutor(context=context)
        probe = Probe(context)
        executor.add_node(probe)
        try:
            yield executor, probe
        finally:
            executor.shutdown()
            probe.destroy_node()


@pytest.mark.parametrize("planner_signal, fake_signal", [
    (signal.SIGINT, signal.SIGTERM),
    (signal.SIGTERM, signal.SIGINT),
], ids=["planner-SIGINT", "planner-SIGTERM"])
def test_planner_and_fake_publisher_over_dds(ros_env: dict[str, str], probe_on, tmp_path: Path,
                                             planner_signal: int, fake_signal: int):
    executor, probe = probe_on
    planner = start_ros_process("rcs_planner.ros.node", PLANNER_ARGS, ros_env, tmp_path, "planner")
    fake = start_ros_process("rcs_planner.ros.fake_obstacles", FAKE_ARGS, ros_env, tmp_path, "fake")
    codes: dict[str, int | None] = {}
    try:
        assert spin_until(executor, lambda: len(probe.plans) >= 2 or planner.poll() is not None
                          or fake.poll() is not None, FIRST_PLAN_S), "no plan over DDS in time"
        assert planner.poll() is None and fake.poll() is None, "a process died"
        # a plan of both tracks (the first one may come before the second track does)
        def both(s) -> bool:
            return status_values(s).get("status") == "solved" and status_values(s).get("obstacles") == "2"

        assert spin_until(executor, lambda: any(map(both, probe.statuses("rcs_planner"))), 10.0), \
            [status_values(s) for s in probe.statuses("rcs_planner")][-3:]
        path = probe.plans[-1]
        t, xy = path_xy(path)
        assert path.header.frame_id == "map"
        assert np.all(np.diff(t) > 0.0)
        np.testing.assert_allclose(xy[-1], (30.0, 0.0), atol=1e-3)  # the goal of multi_n2
        assert math.dist(xy[0], (0.0, 0.0)) < 3.0  # the fake robot, near its start
        values = status_values([s for s in probe.statuses("rcs_planner") if both(s)][-1])
        assert set(DIAGNOSTIC_KEYS) <= set(values)
        assert abs(float(values["travel_time_s"]) - 30.0) < 10.0
    finally:
        codes["planner"] = stop_ros_process(planner, planner_signal, STOP_S)
        codes["fake"] = stop_ros_process(fake, fake_signal, STOP_S)
    assert codes == {"planner": 0, "fake": 0}, {name: process_stderr(p)[-2000:] for name, p in
                                                 (("planner", planner), ("fake", fake))}
    for proc in (planner, fake):
        assert "Traceback" not in process_stderr(proc)
    assert "first plan to goal (30.00, 0.00)" in process_stderr(planner)


def test_bad_params_file_leaves_the_node_unconfigured_not_crashed(ros_env: dict[str, str], probe_on,
                                                                  tmp_path: Path):
    """A bad parameter at start-up never crashes the process: the node logs the reason, reports it on
    /diagnostics and stays unconfigured, and still stops cleanly."""
    executor, probe = probe_on
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    risk:\n      mode: fast\n")
    proc = start_ros_process("rcs_planner.ros.node", ["--params-file", str(bad)], ros_env, tmp_path, "bad")
    try:
        assert spin_until(executor, lambda: any(status_values(s).get("status") == "unconfigured"
                                                and "risk.mode" in s.message for s in probe.statuses("rcs_planner"))
                          or proc.poll() is not None, FIRST_PLAN_S)
        assert proc.poll() is None, "the process ended"
    finally:
        rc = stop_ros_process(proc, signal.SIGINT, STOP_S)
    err = process_stderr(proc)
    assert rc == 0
    assert "risk.mode" in err and "Traceback" not in err


def seen(probe: Probe, proc: subprocess.Popen) -> str:
    """What a failed wait saw: the statuses the probe received (status and message, counted) and the
    end of the process's log."""
    counts = Counter((s.name, status_values(s).get("status"), s.message) for s in probe.diagnostics)
    alive = "running" if proc.poll() is None else f"exited with {proc.returncode}"
    return (f"{len(probe.diagnostics)} statuses: {dict(counts)}; process {alive}; "
            f"log:\n{process_stderr(proc)[-3000:]}")


def test_parameters_are_answered_while_a_long_solve_runs(ros_env: dict[str, str], probe_on, tmp_path: Path):
    """A parameter request sent while the planner works on a long first plan (20 obstacles, 8 cold
    starts, interpreted functions) is answered before that plan arrives: the executor never waits
    on the solver. Checked by the order of events, not by time."""
    executor, probe = probe_on
    args = ["--params-file", str(PARAMS_FILE), "-p", "intervals:=60", "-p", "multistart.max_starts:=8",
            "-p", "solver.codegen:=false", "-p", "monte_carlo.samples:=0", "-p", "solver.max_time_s:=30.0"]
    planner = start_ros_process("rcs_planner.ros.node", args, ros_env, tmp_path, "planner")
    try:
        client = probe.create_client(GetParameters, "/rcs_planner/get_parameters")
        assert spin_until(executor, lambda: client.service_is_ready() or planner.poll() is not None, FIRST_PLAN_S)
        # built: "ready", then at once "waiting_for_goal", which is all that a late subscriber may see
        assert spin_until(executor, lambda: any(status_values(s).get("status") in ("ready", "waiting_for_goal")
                                                for s in probe.statuses("rcs_planner")), FIRST_PLAN_S), \
            seen(probe, planner)
        assert spin_until(executor, lambda: probe.cloud_pub.get_subscription_count() > 0
                          and probe.goal_pub.get_subscription_count() > 0, FIRST_PLAN_S)
        crossing = [Obstacle((1.5 * (i + 1), 6.0 if i % 2 else -6.0), (0.0, -0.4 if i % 2 else 0.4), (0.0, 0.05),
                             id=f"c{i}") for i in range(20)]
        probe.repeat_cloud(lambda now: pointcloud_from_obstacles(crossing, now, "map"))  # as a tracker would
        probe.goal_pub.publish(goal_message(32.0, 0.0))
        assert spin_until(executor, lambda: any(status_values(s).get("status") == "planning"
                                                for s in probe.statuses("rcs_planner")), FIRST_PLAN_S)
        assert not probe.plans
        reply = call_service(executor, client, GetParameters.Request(names=["max_speed", "max_obstacles"]), 10.0)
        assert reply is not None, "no parameter answer while the planner solves"
        plans_when_answered = len(probe.plans)
        assert [v.double_value for v in reply.values[:1]] == [1.0]
        assert spin_until(executor, lambda: len(probe.plans) > 0 or planner.poll() is not None, FIRST_PLAN_S)
        assert probe.plans, "the long plan never came"
        assert plans_when_answered == 0  # the answer came while the solve was still running

        def solved() -> list:
            return [s for s in probe.statuses("rcs_planner") if status_values(s).get("status") == "solved"]

        assert spin_until(executor, lambda: bool(solved()), 10.0)
        assert status_values(solved()[-1])["obstacles"] == "20"
    finally:
        code = stop_ros_process(planner, signal.SIGINT, STOP_S)
    assert code == 0, process_stderr(planner)[-2000:]
