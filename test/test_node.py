"""In-process integration tests of rcs_planner_node and fake_obstacle_publisher over real DDS messages.

Every node lives in one private Context (discovery OFF: nothing outside this process) and is
spun by a SingleThreadedExecutor in bounded loops. Module-scoped fixtures share nodes (and so
their built NLPs) across tests:

* ``graph``: a planner, a fake obstacle publisher playing multi_n3 (tracks on ``obstacles``,
  goal, and a robot on ``odom`` that follows the plan) and a probe, all in the root namespace;
* ``static``: two planners in namespaces ``ns1`` and ``ns2``, each with a probe that gives it a
  goal and a static obstacle cloud; nothing moves, so these plan only when something changes.

The pure helpers of the node (rcs_planner.ros.tracks and the parameter checks) are tested first.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticStatus
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from ros_helpers import (
    PARAMS_FILE,
    Probe,
    goal_message,
    path_xy,
    private_context,
    spin_for,
    spin_until,
    status_values,
)
from sensor_msgs.msg import PointCloud2
from visualization_msgs.msg import Marker

from msg_adapters import (
    DIAGNOSTIC_KEYS,
    arrays_from_trajectory,
    obstacle_from_odometry,
    obstacles_from_pointcloud,
    odometry_from_obstacle,
    plan_arrays_from_path,
    pointcloud_from_obstacles,
    seconds_to_stamp,
    stamp_to_seconds,
)
from rcs_planner.core.solver import Status
from rcs_planner.planning.budget import MAX_SOLVES
from rcs_planner.planning.budget_variants import SEARCH_SPREAD, SEARCH_TRACK_WIDTH
from rcs_planner.planning.obstacles import (
    ObstacleArrays,
    drift,
    implausible,
    inside_safe_distance,
    reference_path,
    relevance_gaps,
    select_relevant,
    select_relevant_index,
)
from rcs_planner.planning.plan import Plan
from rcs_planner.planning.risk import min_clearance
from rcs_planner.planning.scene import TRACK_WIDTH, Obstacle, Scene, load_scene, resolve_scenario
from rcs_planner.ros.fake_obstacles import FakeObstaclePublisher, draw_true_velocities
from rcs_planner.ros.node import PARAMETERS, RcsPlannerNode, check_parameter
from rcs_planner.ros.planning_loop import BUSY_HOUSEKEEPING_S
from rcs_planner.ros.runtime import spin_until_shutdown
from rcs_planner.ros.scheduler import Ticket
from rcs_planner.ros.tracks import CloudSnapshot, TrackTable
from rcs_planner.ros.worker import PlanEvent, PlanJob

#: small and quick problems: 20 intervals, 8 RK4 sub-steps (collision constraints every ~0.2 s,
#: so the exact clearance between them dips by well under 1 % of the safe distance), 2 starts
FAST = [
    Parameter("intervals", value=20),
    Parameter("substeps", value=8),
    Parameter("multistart.max_starts", value=2),
    Parameter("monte_carlo.samples", value=200),
    Parameter("replan_rate_hz", value=5.0),
    Parameter("solver.max_time_s", value=10.0),  # a loaded test machine must not turn solves into time-outs
]
PARAMS_ARGS = ["--ros-args", "--params-file", str(PARAMS_FILE)]
FIRST_PLAN_S = 60.0  # the first plan of a structure includes building its NLP
WAIT_S = 30.0
CLEARANCE_TOL = 0.01  # of the safe distance


@contextlib.contextmanager
def restored(node, *names: str):
    """Run a block that changes parameters ``names`` of a shared node; they get their values back after
    it, also when it fails, so that the next test meets the node as the fixture made it."""
    before = [node.get_parameter(n).value for n in names]
    try:
        yield
    finally:
        results = node.set_parameters([Parameter(n, value=v) for n, v in zip(names, before)])
        assert all(r.successful for r in results), [r.reason for r in results]


def knots_plan(t, x, y) -> Plan:
    """A Plan with only knots, for the pure helpers."""
    t, x, y = (np.asarray(a, dtype=float) for a in (t, x, y))
    return Plan(status=Status.SOLVED, t=t, x=x, y=y, heading=None, speed=None, travel_time=float(t[-1]),
                min_clearance=math.inf, solve_time=0.0, iterations=0, starts=1, risk_cost=0.0, nominal_cost=0.0,
                sensitivity=np.zeros(t.size))


def published_entry(planner: RcsPlannerNode, values: dict[str, str]) -> tuple[float, Plan, Scene] | None:
    """The planner's history entry (start, plan, scene) of the published plan a status names by its
    ``plan_start_s``; None when it published none with that start."""
    start = float(values["plan_start_s"])
    hits = [entry for entry in planner.history if abs(entry[0] - start) < 1e-6]
    return hits[-1] if hits else None


def clearance_of(path, scene) -> float:
    """Exact minimum clearance of a received Path to the nominal obstacles of the scene it was planned for."""
    t, xy = path_xy(path)
    return min_clearance(t, xy, scene.obstacles, [scene.safe_distance_of(o) for o in scene.obstacles])


def cloud(obstacles: list[Obstacle], frame_id: str = "map"):
    """A factory of cloud snapshots of static obstacles, stamped when published."""
    return lambda now: pointcloud_from_obstacles(obstacles, now, frame_id)


# ============================================================================= pure helpers
def test_track_table_keeps_latest_estimate_and_expires_by_receive_time():
    table = TrackTable()
    a = Obstacle((0.0, 0.0), (1.0, 0.0), id="a")
    table.update(a, stamp=10.0, received=100.0)
    table.update(dataclasses.replace(a, position=(5.0, 0.0)), stamp=12.0, received=101.0)
    table.update(Obstacle((3.0, 3.0), (0.0, 0.0), id="b"), stamp=11.0, received=99.0)
    assert len(table) == 2 and "a" in table
    est = {e.obstacle.id: e for e in table.estimates()}
    assert est["a"].obstacle.position == (5.0, 0.0)
    assert est["a"].at(14.0).position == pytest.approx((7.0, 0.0))  # propagated from its stamp
    assert table.expire(now=101.5, timeout=2.0) == ["b"]
    assert [e.obstacle.id for e in table.estimates()] == ["a"]
    with pytest.raises(ValueError, match="id"):
        table.update(Obstacle((0.0, 0.0), (0.0, 0.0)), 0.0, 0.0)


def test_cloud_snapshot_propagates_and_expires():
    snap = CloudSnapshot.of([Obstacle((0.0, 1.0), (0.0, -1.0), id="1", radius=0.5),
                             Obstacle((2.0, 0.0), (1.0, 0.0), (0.1, 0.2), id="2")], stamp=5.0, received=6.0)
    assert len(snap) == 2
    later = snap.at(7.0)
    np.testing.assert_allclose(later.position, [[0.0, -1.0], [4.0, 0.0]])
    assert later.obstacles() == [Obstacle((0.0, -1.0), (0.0, -1.0), id="1", radius=0.5),
                                 Obstacle((4.0, 0.0), (1.0, 0.0), (0.1, 0.2), id="2")]
    assert not snap.expired(7.9, 2.0) and snap.expired(8.1, 2.0)


def test_vectorised_relevance_is_the_closest_approach_of_each_obstacle():
    """The gaps computed for all obstacles at once equal min_clearance of each obstacle alone, and the
    selection keeps the smallest gaps in input order (a random cloud of 300 against a bent path)."""
    rng = np.random.default_rng(5)
    n = 300
    obstacles = [Obstacle((float(x), float(y)), (float(vx), float(vy)), (0.05, 0.05), id=str(i),
                          radius=None if i % 3 else 0.7)
                 for i, (x, y, vx, vy) in enumerate(rng.uniform(-20, 20, (n, 4)) * [1, 1, 0.05, 0.05])]
    t = np.array([0.0, 4.0, 9.0, 15.0])
    xy = np.array([[0.0, 0.0], [4.0, 1.0], [8.0, -2.0], [14.0, 0.0]])
    arrays = ObstacleArrays.of(obstacles)
    gaps = relevance_gaps(arrays, 1.2, t, xy)
    loop = [min_clearance(t, xy, [o], [1.2 if o.radius is None else o.radius]) for o in obstacles]
    np.testing.assert_allclose(gaps, loop, rtol=0, atol=1e-12)
    kept, dropped = select_relevant_index(arrays, 1.2, 20, t, xy)
    assert list(kept) == sorted(np.argsort(loop, kind="stable")[:20].tolist())
    assert sorted(list(kept) + list(dropped)) == list(range(n))
    assert arrays.take(kept).obstacles() == [obstacles[i] for i in kept]


def test_implausible_estimates_are_named_by_track():
    ok = ObstacleArrays.of([Obstacle((0.0, 0.0), (3.0, 4.0), (1.0, 2.0), id="a")])
    assert implausible(ok, 5.0, 2.0) is None
    fast = ObstacleArrays.of([Obstacle((0.0, 0.0), (3.0, 4.0), (1.0, 2.0), id="a"),
                              Obstacle((0.0, 0.0), (30.0, 0.0), (1.0, 2.0), id="b")])
    assert "track 'b'" in implausible(fast, 20.0, 100.0) and "max_obstacle_speed" in implausible(fast, 20.0, 100.0)
    vague = ObstacleArrays.of([Obstacle((0.0, 0.0), (0.0, 0.0), (0.0, 1e9), id="c")])
    assert "max_velocity_variance" in implausible(vague, 20.0, 100.0)
    nan = ObstacleArrays.of([Obstacle((0.0, 0.0), (math.nan, 0.0), id="d")])
    assert "track 'd'" in implausible(nan, 20.0, 100.0)


def test_select_relevant_keeps_the_closest_to_the_reference_path():
    t, xy = reference_path((0.0, 0.0), (10.0, 0.0), 1.0)
    near = Obstacle((5.0, 2.0), (0.0, 0.0), id="near")
    crossing = Obstacle((5.0, 10.0), (0.0, -2.0), id="crossing")  # on the path when the robot is there
    far = Obstacle((5.0, 30.0), (0.0, 0.0), id="far")
    kept, dropped = select_relevant([far, near, crossing], 1.0, 2, t, xy)
    assert [o.id for o in kept] == ["near", "crossing"] and [o.id for o in dropped] == ["far"]
    kept, dropped = select_relevant([far, near], 1.0, 5, t, xy)
    assert len(kept) == 2 and not dropped


def test_reference_path_follows_the_shifted_plan():
    plan = knots_plan([0.0, 5.0, 10.0], [0.0, 5.0, 5.0], [0.0, 0.0, 5.0])
    t, xy = reference_path((9.0, 9.0), (5.0, 5.0), 1.0, plan, shift=2.5)
    np.testing.assert_allclose(t, [0.0, 2.5, 7.5])
    np.testing.assert_allclose(xy, [[2.5, 0.0], [5.0, 0.0], [5.0, 5.0]])
    t, xy = reference_path((0.0, 0.0), (3.0, 4.0), 2.0, plan, shift=11.0)  # plan over: straight segment
    np.testing.assert_allclose(t, [0.0, 2.5])
    assert drift(plan, 100.0, 102.5, (2.5, 1.0)) == pytest.approx(1.0)


def test_inside_safe_distance_and_rotated_covariance():
    obs = [Obstacle((0.0, 0.0), (0.0, 0.0), id="a"), Obstacle((5.0, 0.0), (0.0, 0.0), id="b", radius=2.0)]
    assert inside_safe_distance((3.5, 0.0), obs, 1.0).id == "b"
    assert inside_safe_distance((2.5, 0.0), obs, 1.0) is None
    # a track whose child frame is rotated keeps an exactly zero variance on its certain component
    track = odometry_from_obstacle(Obstacle((0.0, 0.0), (0.0, -0.25), (0.0, 0.1), id="o"), 1.0, "map",
                                   yaw=-1.234)
    adapted, _ = obstacle_from_odometry(track, 0.05, "map")
    assert adapted.velocity_variance[0] == 0.0 and adapted.uncertain == (False, True)


def test_parameter_checks_name_the_parameter():
    assert check_parameter("risk.mode", "doc") is None
    assert "risk.mode" in check_parameter("risk.mode", "nonsense")
    assert "risk.relevance" in check_parameter("risk.relevance", "box")
    assert "agent_model" in check_parameter("agent_model", "line")
    assert "start" in check_parameter("start", [math.nan, 0.0])
    assert check_parameter("start", [1.0, 2.0]) is None


def test_fake_publisher_draws_true_velocities_from_the_variances():
    scene = load_scene(resolve_scenario("multi_n3"))
    nominal = np.array([o.velocity for o in scene.obstacles])
    a = draw_true_velocities(scene, seed=4)
    np.testing.assert_array_equal(a, draw_true_velocities(scene, seed=4))
    np.testing.assert_array_equal(a[:, 0], nominal[:, 0])  # zero variance: exactly nominal
    assert np.all(a[:, 1] != nominal[:, 1])
    np.testing.assert_array_equal(draw_true_velocities(scene, seed=4, nominal_only=True), nominal)


def test_spin_ends_on_a_shutdown_that_wakes_nothing():
    """rclpy's signal handler shuts the context down from its own thread, without waking the
    executor; with a sim clock that stands still no timer fires either. The spin must still end
    (under ``rclpy.spin`` it waits for good)."""
    with private_context() as context:
        node = Node("spinner", context=context,
                    parameter_overrides=[Parameter("use_sim_time", Parameter.Type.BOOL, True)])
        node.create_timer(1.0, lambda: None)  # sim time, and no /clock: it never fires
        spinning = threading.Event()
        node.create_guard_condition(spinning.set).trigger()
        thread = threading.Thread(target=spin_until_shutdown, args=(node,), daemon=True)
        thread.start()
        assert spinning.wait(30.0), "the executor never ran"
        with context.handle:
            context.handle.shutdown()  # what the signal handler's thread does: no Python callbacks
        thread.join(30.0)
        assert not thread.is_alive(), "spin kept waiting after the shutdown"
        node.destroy_node()


# ============================================================================= fixtures
@pytest.fixture(scope="module")
def context() -> Iterator[Context]:
    with private_context(discovery="OFF") as ctx:
        yield ctx


@dataclasses.dataclass
class Graph:
    executor: SingleThreadedExecutor
    planner: RcsPlannerNode
    fake: FakeObstaclePublisher
    probe: Probe

    def matched(self, path) -> tuple[float, Plan, object] | None:
        """The planner's (start, plan, scene) of a received path, by its stamp."""
        start = stamp_to_seconds(path.header.stamp)
        for entry in self.planner.history:
            if abs(entry[0] - start) < 1e-6:  # float seconds near 1.8e9 resolve ~2.4e-7 s
                return entry
        return None

    def wait_plan(self, predicate=lambda entry, path: True, timeout_s: float = WAIT_S, after: float = -math.inf):
        """Spin until the probe has a plan, started after ``after``, whose planner entry satisfies
        ``predicate(entry, path)``; (entry, path) or None."""
        found: list = []

        def check() -> bool:
            for path in reversed(self.probe.plans_after(after)):
                entry = self.matched(path)
                if entry is not None and predicate(entry, path):
                    found.append((entry, path))
                    return True
            return False

        return found[0] if spin_until(self.executor, check, timeout_s) else None


@pytest.fixture(scope="module")
def graph(context: Context) -> Iterator[Graph]:
    executor = SingleThreadedExecutor(context=context)
    nodes: list[Node] = []
    try:
        planner = RcsPlannerNode(context=context, cli_args=PARAMS_ARGS, parameter_overrides=FAST)
        nodes.append(planner)
        fake = FakeObstaclePublisher(context=context, parameter_overrides=[
            Parameter("scenario", value="multi_n3.yaml"), Parameter("seed", value=3)])
        nodes.append(fake)
        probe = Probe(context)
        nodes.append(probe)
        for node in nodes:
            executor.add_node(node)
        yield Graph(executor, planner, fake, probe)
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()


# ============================================================================= the running pair
def test_plan_starts_at_robot_ends_at_goal_with_increasing_stamps(graph: Graph):
    found = graph.wait_plan(timeout_s=FIRST_PLAN_S)
    assert found is not None, f"no plan; planner status {graph.planner.report.last_status}"
    # the robot follows the plans on odom; wait until it has moved
    origin = graph.fake.scene.agent.start
    found = graph.wait_plan(lambda e, p: math.dist(e[2].agent.start, origin) > 0.1, timeout_s=WAIT_S)
    assert found is not None, "the plans do not start where the robot moved"
    (start, plan, scene), path = found
    assert path.header.frame_id == "map" and all(p.header.frame_id == "map" for p in path.poses)
    t, x, y, yaw = plan_arrays_from_path(path)
    stamps = np.array([stamp_to_seconds(p.header.stamp) for p in path.poses])
    assert stamp_to_seconds(path.header.stamp) == pytest.approx(start, abs=1e-6)
    assert stamps[0] == pytest.approx(start, abs=1e-6)
    assert np.all(np.diff(stamps) > 0.0)
    assert len(path.poses) == 21
    # first pose: the robot where its latest odometry before the plan put it (the probe got it too)
    np.testing.assert_allclose([x[0], y[0]], scene.agent.start, atol=1e-6)
    assert spin_until(graph.executor, lambda: any(stamp_to_seconds(m.header.stamp) > start
                                                  for m in graph.probe.odometry), WAIT_S)
    before = [(m.pose.pose.position.x, m.pose.pose.position.y) for m in graph.probe.odometry
              if stamp_to_seconds(m.header.stamp) <= start]
    assert before and min(math.dist((x[0], y[0]), xy) for xy in before) < 1e-9
    np.testing.assert_allclose([x[-1], y[-1]], graph.fake.scene.agent.goal, atol=1e-3)
    assert stamps[-1] - stamps[0] == pytest.approx(plan.travel_time, abs=1e-6)
    np.testing.assert_allclose(np.angle(np.exp(1j * (yaw - plan.headings()))), 0.0, atol=1e-6)


def test_trajectory_and_markers_accompany_each_plan(graph: Graph):
    found = graph.wait_plan(lambda e, p: len(e[2].obstacles) == 3, timeout_s=FIRST_PLAN_S)
    assert found is not None
    path = found[1]

    def same(msgs: list) -> list:
        return [m for m in msgs if m.header.stamp == path.header.stamp]

    def first_marker(msgs: list) -> list:
        return [m for m in msgs if m.markers and m.markers[0].header.stamp == path.header.stamp]

    assert spin_until(graph.executor, lambda: same(graph.probe.trajectories) and first_marker(graph.probe.markers),
                      WAIT_S)
    traj = same(graph.probe.trajectories)[0]
    t, xy = path_xy(path)
    columns = arrays_from_trajectory(traj)
    assert traj.header.frame_id == "map" and traj.joint_names == ["base_link"]
    np.testing.assert_allclose(columns["t"], t, atol=1e-6)
    np.testing.assert_allclose(np.column_stack([columns["x"], columns["y"]]), xy, atol=1e-9)
    speed = np.hypot(columns["vx"], columns["vy"])[:-1]
    assert np.all(speed <= 1.0 + 1e-6) and np.max(speed) > 0.5  # max_speed 1 m/s
    markers = first_marker(graph.probe.markers)[0].markers
    assert markers[0].action == Marker.DELETEALL
    assert {m.ns for m in markers} == {"rcs_planner"}
    assert len([m for m in markers if m.type == Marker.CYLINDER]) == 3  # one safe disc per obstacle


def test_plans_keep_the_safe_distance_from_the_obstacles_as_predicted(graph: Graph):
    assert graph.wait_plan(lambda e, p: len(graph.probe.plans) >= 6) is not None
    checked = 0
    for path in graph.probe.plans:
        entry = graph.matched(path)
        if entry is None:
            continue
        _, _, scene = entry
        assert clearance_of(path, scene) >= -CLEARANCE_TOL * scene.safe_distance
        checked += 1
    assert checked >= 3
    # the planner planned with the fake's tracks: nominal velocities and variances as sent, positions
    # the true ones at the stamp, propagated nominally to the plan start (exactly: see the ghost test)
    start, _, scene = [e for e in graph.planner.history if len(e[2].obstacles) == 3][-1]
    assert sorted(o.id for o in scene.obstacles) == ["o1", "o2", "o3"]
    truth = {o.id: o for o in graph.fake.true_obstacles(start)}
    errors = {o.id: np.asarray(v) - np.asarray(o.velocity)
              for o, v in zip(graph.fake.scene.obstacles, graph.fake.true_velocities)}
    for ob in scene.obstacles:
        np.testing.assert_allclose(ob.velocity, truth[ob.id].velocity, atol=1e-9)
        assert ob.velocity_variance == pytest.approx(truth[ob.id].velocity_variance, abs=1e-12)
        assert ob.uncertain == (False, True)
        # the prediction error grows with the age of the estimate at |v_true - v_nominal|
        assert math.dist(ob.position, truth[ob.id].position) <= float(np.hypot(*errors[ob.id])) * 10.0 + 1e-6


def test_diagnostics_report_each_plan(graph: Graph):
    def solved(s: DiagnosticStatus) -> bool:  # (the very first plan may come before any track)
        return status_values(s).get("status") == "solved" and status_values(s).get("obstacles") == "3"

    assert spin_until(graph.executor, lambda: any(map(solved, graph.probe.statuses("rcs_planner"))), FIRST_PLAN_S)
    status = [s for s in graph.probe.statuses("rcs_planner") if solved(s)][-1]
    values = status_values(status)
    assert status.level == DiagnosticStatus.OK
    assert set(DIAGNOSTIC_KEYS) | {"dropped_obstacles", "rejected_messages"} <= set(values)
    assert list(values)[:len(DIAGNOSTIC_KEYS)] == list(DIAGNOSTIC_KEYS)
    assert float(values["solve_time_ms"]) > 0.0
    assert int(values["iterations"]) >= 0 and int(values["starts"]) >= 1
    entry = published_entry(graph.planner, values)
    assert entry is not None, "the status names a plan the planner did not publish"
    _, plan, scene = entry
    assert float(values["travel_time_s"]) == pytest.approx(plan.travel_time, rel=1e-5)
    assert plan.travel_time >= math.dist(scene.agent.start, scene.agent.goal) / scene.agent.max_speed - 1e-6
    assert 0.0 <= float(values["collision_probability"]) <= 1.0
    assert values["obstacles"] == "3" and values["mode"] == "rcs" and float(values["weight"]) == pytest.approx(0.33)
    assert values["dropped_obstacles"] == "0"
    assert int(values["published_plans"]) >= 1
    # every solved status received, also one the heartbeat republished, pairs its figures with the
    # start of the plan they are of (the plans older than the history keeps are left out)
    oldest = graph.planner.history[0][0]
    checked = 0
    for s in graph.probe.statuses("rcs_planner"):
        v = status_values(s)
        if v.get("status") == "solved" and float(v["plan_start_s"]) >= oldest:
            entry = published_entry(graph.planner, v)
            assert entry is not None, f"a status names a plan the planner did not publish: {v}"
            assert float(v["travel_time_s"]) == pytest.approx(entry[1].travel_time, rel=1e-5)
            checked += 1
    assert checked >= 1


def test_replans_around_a_new_obstacle(graph: Graph):
    found = graph.wait_plan()
    assert found is not None
    (start, plan, _scene), _ = found
    # a static obstacle right on the current plan, 6 s ahead of the robot
    now = graph.probe.now_s()
    spot = plan.position_at(now - start + 6.0)
    blocker = Obstacle((float(spot[0]), float(spot[1])), (0.0, 0.0), (0.01, 0.01), id="42")
    assert min_clearance(plan.t, plan.positions, [blocker], [1.0]) < -0.5  # the old plan runs into it
    graph.probe.repeat_cloud(cloud([blocker]))
    try:
        found = graph.wait_plan(lambda e, p: "42" in [o.id for o in e[2].obstacles], timeout_s=FIRST_PLAN_S,
                                after=now)
        assert found is not None, f"no plan around the new obstacle; status {graph.planner.report.last_status}"
        (_, new_plan, scene), path = found
        assert len(scene.obstacles) == 4
        assert clearance_of(path, scene) >= -CLEARANCE_TOL
        t, xy = path_xy(path)
        assert min_clearance(t, xy, [o for o in scene.obstacles if o.id == "42"], [1.0]) >= -CLEARANCE_TOL
    finally:
        graph.probe.repeat_cloud(None)
    # an empty snapshot replaces the cloud: back to the three tracks
    cleared = graph.probe.now_s()
    graph.probe.cloud_pub.publish(pointcloud_from_obstacles([], cleared, "map"))
    assert graph.wait_plan(lambda e, p: len(e[2].obstacles) == 3, after=cleared) is not None


def test_max_obstacles_drops_the_least_relevant(graph: Graph):
    far = Obstacle((15.0, -40.0), (0.0, 0.0), (0.01, 0.01), id="99")
    graph.probe.repeat_cloud(cloud([far]))
    try:
        t0 = graph.probe.now_s()
        assert graph.wait_plan(lambda e, p: len(e[2].obstacles) == 4, timeout_s=FIRST_PLAN_S, after=t0)
        assert graph.planner.set_parameters([Parameter("max_obstacles", value=3)])[0].successful
        t1 = graph.probe.now_s()
        found = graph.wait_plan(lambda e, p: len(e[2].obstacles) == 3, after=t1)
        assert found is not None
        assert sorted(o.id for o in found[0][2].obstacles) == ["o1", "o2", "o3"]
        assert spin_until(graph.executor, lambda: any(
            status_values(s).get("dropped_obstacles") == "1" and status_values(s).get("status") == "solved"
            for s in graph.probe.statuses("rcs_planner")), WAIT_S)
        assert graph.planner.report.dropped_obstacles == 1
    finally:
        graph.probe.repeat_cloud(None)
        assert graph.planner.set_parameters([Parameter("max_obstacles", value=10)])[0].successful
    graph.probe.cloud_pub.publish(pointcloud_from_obstacles([], graph.probe.now_s(), "map"))


def test_settings_are_read_once_per_parameter_change(graph: Graph):
    """The changeable parameters are read once after each change, not once per message: the same
    settings until a parameter is set, then its new value."""
    node = graph.planner
    first = node._settings()
    assert node._settings() is first
    with restored(node, "max_speed"):
        assert node.set_parameters([Parameter("max_speed", value=0.9 * first.max_speed)])[0].successful
        assert node._settings().max_speed == pytest.approx(0.9 * first.max_speed)
    assert node._settings().max_speed == first.max_speed


class _MutedGuard:
    """A guard condition whose every trigger is lost."""

    def trigger(self) -> None:
        pass


def test_results_whose_wake_up_is_lost_are_still_taken(graph: Graph):
    """The worker wakes the executor with a guard condition to take its results. When those wake-ups
    are lost (rmw_wait can miss a trigger that races it), the heartbeat takes them: with every trigger
    dropped, plans still finish, are counted, and the next ones follow."""
    node = graph.planner
    guard = node._guard
    node._guard = _MutedGuard()
    try:
        published = node.published_plans
        assert spin_until(graph.executor, lambda: node.published_plans >= published + 3, WAIT_S), \
            f"{node.published_plans - published} plans taken; status {node.report.last_status}"
    finally:
        node._guard = guard
    published = node.published_plans
    assert spin_until(graph.executor, lambda: node.published_plans > published, WAIT_S)


def test_a_track_without_updates_times_out(graph: Graph):
    assert graph.wait_plan(timeout_s=FIRST_PLAN_S) is not None
    ghost = Obstacle((15.0, -30.0), (0.1, 0.05), (0.01, 0.01), id="z_ghost")  # far away: changes little
    t0 = graph.probe.now_s()
    stamp = t0 - 1.0  # an estimate of a second ago
    graph.probe.obstacles_pub.publish(odometry_from_obstacle(ghost, stamp, "map"))
    found = graph.wait_plan(lambda e, p: "z_ghost" in [o.id for o in e[2].obstacles], FIRST_PLAN_S, after=t0)
    assert found is not None
    seen = found[0][0]
    # propagated from its stamp to the plan start along its nominal velocity
    planned = next(o for o in found[0][2].obstacles if o.id == "z_ghost")
    np.testing.assert_allclose(planned.position, ghost.position_at(seen - stamp), atol=1e-9)
    timeout = graph.planner.get_parameter("obstacle_timeout_s").value
    found = graph.wait_plan(lambda e, p: "z_ghost" not in [o.id for o in e[2].obstacles], WAIT_S, after=seen)
    assert found is not None
    assert found[0][0] - t0 >= timeout - 0.1  # dropped by the node clock, not before the timeout
    assert {o.id for o in found[0][2].obstacles} <= {"o1", "o2", "o3"}


def _bad_tracks(now: float) -> list:
    def track(name: str):
        return odometry_from_obstacle(Obstacle((10.0, 3.0), (0.5, 0.0), (0.1, 0.1), id=name), now, "map")

    nan = track("bad_nan")
    nan.pose.pose.position.x = math.nan
    inf = track("bad_inf")
    inf.twist.twist.linear.x = math.inf
    frame = track("bad_frame")
    frame.header.frame_id = "odom"
    var = track("bad_var")
    cov = list(var.twist.covariance)
    cov[7] = -0.1
    var.twist.covariance = cov
    return [nan, inf, frame, var]


def test_bad_input_is_rejected_with_a_reason_and_planning_goes_on(graph: Graph):
    planner, probe = graph.planner, graph.probe
    assert graph.wait_plan() is not None
    before = planner.report.rejected_messages
    now = probe.now_s()
    for msg in _bad_tracks(now):
        probe.obstacles_pub.publish(msg)
    bad_cloud = pointcloud_from_obstacles([Obstacle((1.0, 2.0), (0.0, 0.0), id="5"),
                                           Obstacle((math.inf, 2.0), (0.0, 0.0), id="6")], now, "map")
    probe.cloud_pub.publish(bad_cloud)
    probe.goal_pub.publish(goal_message(5.0, 5.0, frame_id="odom"))
    assert spin_until(graph.executor, lambda: planner.report.rejected_messages >= before + 6, WAIT_S), \
        list(planner.report.rejections)
    texts = list(planner.report.rejections)[-(planner.report.rejected_messages - before):]

    def one(*words: str) -> str:
        hits = [t for t in texts if all(w in t for w in words)]
        assert hits, f"no rejection with {words} in {texts}"
        return hits[0]

    one("'bad_nan'", "pose.pose.position.x", "NaN")
    one("'bad_inf'", "twist.twist.linear.x", "inf")
    one("'bad_frame'", "'odom'", "tf2")
    one("'bad_var'", "twist.covariance[7]", "negative variance")
    one("obstacles_cloud", "'6'", "'x'", "inf")
    one("goal_pose", "'odom'", "tf2")
    # still up, still planning with the good tracks only, towards the scenario goal
    after = probe.now_s()
    found = graph.wait_plan(after=after)
    assert found is not None
    (_, _, scene), path = found
    assert sorted(o.id for o in scene.obstacles) == ["o1", "o2", "o3"]
    assert scene.agent.goal == graph.fake.scene.agent.goal
    assert spin_until(graph.executor, lambda: any(
        int(status_values(s).get("rejected_messages", "0")) >= before + 6 for s in probe.statuses("rcs_planner")),
        WAIT_S)


def test_fake_publisher_pointcloud_mode(context: Context):
    executor = SingleThreadedExecutor(context=context)
    nodes: list[Node] = []
    received: list[PointCloud2] = []
    try:
        fake = FakeObstaclePublisher(context=context, namespace="pc", parameter_overrides=[
            Parameter("scenario", value="multi_n2.yaml"), Parameter("mode", value="pointcloud"),
            Parameter("publish_goal", value=False), Parameter("publish_robot", value=False)])
        nodes.append(fake)
        listener = Node("listener", namespace="pc", context=context)
        nodes.append(listener)
        listener.create_subscription(PointCloud2, "obstacles_cloud", received.append, qos_profile_sensor_data)
        for node in nodes:
            executor.add_node(node)
        assert spin_until(executor, lambda: len(received) >= 2, WAIT_S)
        assert not fake.get_parameter("publish_robot").value
        assert not fake.set_parameters([Parameter("mode", value="lidar")])[0].successful
        obstacles, stamp = obstacles_from_pointcloud(received[-1], 0.0, "map")
        truth = fake.true_obstacles(stamp)
        assert len(obstacles) == 2
        for got, want in zip(obstacles, truth):
            np.testing.assert_allclose(got.position, want.position, atol=1e-5)  # float32 on the wire
            np.testing.assert_allclose(got.velocity, want.velocity, atol=1e-7)
            np.testing.assert_allclose(got.velocity_variance, want.velocity_variance, atol=1e-7)
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()


# ============================================================================= parameters
def test_params_file_is_loaded_with_descriptors(context: Context):
    spec = yaml.safe_load(PARAMS_FILE.read_text())["/**"]["ros__parameters"]

    def flat(d: dict, prefix: str = "") -> dict:
        out = {}
        for k, v in d.items():
            out.update(flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
        return out

    expected = flat(spec)
    assert set(expected) == {name for name, _, _ in PARAMETERS}
    node = RcsPlannerNode(context=context, namespace="loaded", cli_args=PARAMS_ARGS)
    try:
        for name, value in expected.items():
            assert node.get_parameter(name).value == value, name
        read_only = {d.name for d in node.describe_parameters(list(expected)) if d.read_only}
        assert read_only == {"frame_id", "agent_model", "risk.constraint_power", "intervals", "substeps",
                             "multistart.max_starts", "solver.max_time_s", "solver.codegen", "autostart",
                             "robot_frame_offsets"}
        for d in node.describe_parameters(list(expected)):
            assert d.description, d.name
        weight = node.describe_parameter("risk.weight").floating_point_range[0]
        assert (weight.from_value, weight.to_value) == (0.0, 1000.0)
        assert node.describe_parameter("intervals").integer_range[0].from_value == 2
        assert "rcs" in node.describe_parameter("risk.mode").additional_constraints
    finally:
        node.destroy_node()


def test_params_file_applies_in_any_namespace(context: Context, tmp_path: Path):
    path = tmp_path / "custom.yaml"
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": {
        "risk": {"weight": 1.5, "mode": "doc"}, "intervals": 12, "frame_id": "world"}}}))
    node = RcsPlannerNode(context=context, namespace="robot7/planning",
                          cli_args=["--ros-args", "--params-file", str(path)])
    try:
        assert node.get_fully_qualified_name() == "/robot7/planning/rcs_planner"
        assert node.get_parameter("risk.weight").value == 1.5
        assert node.get_parameter("risk.mode").value == "doc"
        assert node.planner.settings.intervals == 12
        assert node.frame_id == "world"
        assert node.status_name == "robot7/planning/rcs_planner"
    finally:
        node.destroy_node()


@pytest.mark.parametrize("name, value, reason", [
    ("risk.mode", "fast", "risk.mode"),
    ("risk.relevance", "box", "risk.relevance"),
    ("risk.weight", -1.0, "out of range"),
    ("risk.weight", "heavy", "type"),
    ("max_speed", 0.0, "out of range"),
    ("safe_distance", math.nan, "out of range"),
    ("max_obstacles", 100, "out of range"),
    ("start", [math.inf, 0.0], "start"),
    ("start", [1.0, 2.0, 3.0], "start"),
    ("intervals", 30, "read-only"),
    ("agent_model", "constant_speed", "read-only"),
    ("risk.constraint_power", 2.0, "read-only"),
])
def test_bad_parameter_values_are_rejected_with_a_reason(context: Context, name, value, reason):
    node = RcsPlannerNode(context=context, namespace="rejecting", cli_args=PARAMS_ARGS)
    try:
        old = node.get_parameter(name).value
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful
        assert reason in result.reason
        assert node.get_parameter(name).value == old
        assert node.set_parameters([Parameter("risk.weight", value=2.0)])[0].successful
    finally:
        node.destroy_node()


def test_a_bad_parameter_at_start_up_leaves_the_node_unconfigured_with_the_reason(context: Context,
                                                                                  tmp_path: Path):
    """With autostart the configure transition fails, the reason is kept and logged, and the node stays
    unconfigured; with autostart false, configure returns FAILURE. Nothing raises."""
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"risk": {"mode": "fast"}}}}))
    node = RcsPlannerNode(context=context, namespace="bad", cli_args=["--ros-args", "--params-file", str(path)])
    try:
        assert "risk.mode" in node.configure_error and node.planner is None
        assert node._state_machine.current_state[1] == "unconfigured"
    finally:
        node.destroy_node()
    manual = RcsPlannerNode(context=context, namespace="bad2", cli_args=[
        "--ros-args", "--params-file", str(path), "-p", "autostart:=false"])
    try:
        assert manual._state_machine.current_state[1] == "unconfigured" and not manual.configure_error
        assert manual.trigger_configure() == TransitionCallbackReturn.FAILURE
        assert "risk.mode" in manual.configure_error
    finally:
        manual.destroy_node()


def test_a_parameter_set_while_unconfigured_applies_at_the_next_configure(context: Context):
    """After cleanup a changed parameter is accepted (not an error of the node's reaction to it) and
    the next configure reads it; that reaction then runs once per change, not once per configure."""
    node = RcsPlannerNode(context=context, namespace="recfg", cli_args=PARAMS_ARGS, parameter_overrides=FAST)
    success = TransitionCallbackReturn.SUCCESS
    try:
        assert node.trigger_deactivate() == success and node.trigger_cleanup() == success
        result = node.set_parameters([Parameter("risk.time_budget", value=1.1)])[0]
        assert result.successful, result.reason
        assert node.trigger_configure() == success
        assert node._settings().time_budget == pytest.approx(1.1)
        changes: list[str] = []
        changed = node._scheduler.changed
        node._scheduler.changed = lambda trigger, **kw: (changes.append(trigger), changed(trigger, **kw))[1]
        assert node.set_parameters([Parameter("risk.time_budget", value=1.2)])[0].successful
        assert changes == ["parameter risk.time_budget"]
        assert node._settings().time_budget == pytest.approx(1.2)
    finally:
        node.destroy_node()


def test_a_result_or_callback_that_meets_the_shutdown_is_no_internal_error():
    """rclpy's signal handler shuts the context down at any moment, also between the check that it is
    up and a publish: the publish that fails then is the shutdown asked for, not an internal error."""
    with private_context(discovery="OFF") as ctx:
        node = RcsPlannerNode(context=ctx, namespace="down", cli_args=PARAMS_ARGS, parameter_overrides=FAST)
        try:
            def shut_down_then_publish(_event) -> None:
                rclpy.shutdown(context=ctx)  # SIGINT arrives here
                node._plan_pub.publish(PathMsg())  # raises: the publisher's context is invalid

            node._on_plan_event = shut_down_then_publish
            errors = node.report.internal_errors
            node._events.put(object())
            node._on_events()
            assert node.report.internal_errors == errors
            assert not rclpy.ok(context=ctx)
            # nor in any other callback (all are guarded): after the shutdown, a publish that fails
            node.report.guarded("heartbeat", lambda: node._plan_pub.publish(PathMsg()))()
            assert node.report.internal_errors == errors
        finally:
            node.destroy_node()


def test_a_republished_status_pairs_its_figures_with_the_start_of_their_plan():
    """The worker reports a plan as published (``path``) before its collision probability and its
    status (``risk``). A status republished between the two (the heartbeat, a refused request) still
    carries the figures of the plan before, so its ``plan_start_s`` must be that plan's start too."""
    scene = load_scene(resolve_scenario("single_obstacle"))
    info = {"obstacles": 1, "mode": "rcs", "weight": 0.33, "trigger": "test"}
    first = knots_plan([0.0, 10.0, 20.0], [0.0, 10.0, 20.0], [0.0, 0.0, 0.0])
    second = knots_plan([0.0, 12.0, 25.0], [0.0, 10.0, 20.0], [0.0, 2.0, 0.0])
    with private_context(discovery="OFF") as ctx:
        node = RcsPlannerNode(context=ctx, namespace="republished", cli_args=PARAMS_ARGS, parameter_overrides=FAST)
        try:
            def job(stamp: float) -> PlanJob:
                return PlanJob(Ticket("cold", "test", 0, stamp), scene, stamp=stamp, info=info)

            for kind in ("path", "risk"):
                node._on_plan_event(PlanEvent(job(100.0), kind, first, published=True))
            node._on_plan_event(PlanEvent(job(105.0), "path", second, published=True))
            assert node.last_plan is second  # published, its status not yet sent
            node.report.refused_request("make_plan: test", 105.5)
            node.report._last_time = -math.inf  # the heartbeat is due
            node.report.heartbeat()
            values = node.report.last_values
            assert float(values["travel_time_s"]) == pytest.approx(first.travel_time)
            assert float(values["plan_start_s"]) == pytest.approx(100.0, abs=1e-9)
            node._on_plan_event(PlanEvent(job(105.0), "risk", second, published=True))
            values = node.report.last_values
            assert float(values["travel_time_s"]) == pytest.approx(second.travel_time)
            assert float(values["plan_start_s"]) == pytest.approx(105.0, abs=1e-9)
        finally:
            node.destroy_node()


# ============================================================================= static planners in namespaces
NS1_GOAL = (20.0, 0.0)
NS2_GOAL = (0.0, 20.0)
NS1_OBSTACLES = [Obstacle((10.0, 0.3), (0.0, 0.0), (0.05, 0.05), id="1"),
                 Obstacle((15.0, 3.0), (0.0, 0.0), (0.05, 0.05), id="2")]
NS2_OBSTACLES = [Obstacle((0.3, 10.0), (0.0, 0.0), (0.05, 0.05), id="7")]


@dataclasses.dataclass
class Static:
    executor: SingleThreadedExecutor
    planners: dict[str, RcsPlannerNode]
    probes: dict[str, Probe]

    def plans(self, ns: str) -> int:
        return len(self.probes[ns].plans)

    def wait_new_plan(self, ns: str, count: int, timeout_s: float = WAIT_S):
        """Spin until ns has received more than ``count`` plans; the newest, or None."""
        ok = spin_until(self.executor, lambda: self.plans(ns) > count, timeout_s)
        return self.probes[ns].plans[-1] if ok else None

    def status(self, ns: str, predicate) -> DiagnosticStatus | None:
        hits = [s for s in self.probes[ns].statuses(f"{ns}/rcs_planner") if predicate(status_values(s))]
        return hits[-1] if hits else None

    def wait_status(self, ns: str, predicate, timeout_s: float = WAIT_S) -> DiagnosticStatus | None:
        spin_until(self.executor, lambda: self.status(ns, predicate) is not None, timeout_s)
        return self.status(ns, predicate)

    def deliver(self, ns: str, publish, delivered, timeout_s: float = WAIT_S) -> bool:
        """Publish until ``delivered()`` (the first message may go out before discovery matched)."""
        for _ in range(int(timeout_s / 0.5)):
            publish()
            if spin_until(self.executor, delivered, 0.5):
                return True
        return False


@pytest.fixture(scope="module")
def static(context: Context) -> Iterator[Static]:
    executor = SingleThreadedExecutor(context=context)
    nodes: list[Node] = []
    try:
        planners, probes = {}, {}
        for ns in ("ns1", "ns2"):
            planners[ns] = RcsPlannerNode(context=context, namespace=ns, cli_args=PARAMS_ARGS, parameter_overrides=[
                *FAST, Parameter("obstacle_timeout_s", value=3600.0)])
            probes[ns] = Probe(context, namespace=ns)
            nodes += [planners[ns], probes[ns]]
        for node in nodes:
            executor.add_node(node)
        st = Static(executor, planners, probes)
        for ns, goal, obstacles in (("ns1", NS1_GOAL, NS1_OBSTACLES), ("ns2", NS2_GOAL, NS2_OBSTACLES)):
            probe, planner = probes[ns], planners[ns]
            assert st.deliver(ns, lambda p=probe, o=obstacles: p.cloud_pub.publish(cloud(o)(p.now_s())),
                              lambda n=planner: n._cloud is not None)
            assert st.deliver(ns, lambda p=probe, g=goal: p.goal_pub.publish(goal_message(*g)),
                              lambda n=planner: n._goal is not None)
        yield st
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()


def test_planners_in_namespaces_do_not_cross_talk(static: Static):
    # a plan is published from the worker thread before the node records it on its executor: wait for both
    assert spin_until(static.executor, lambda: all(static.plans(ns) > 0 and static.planners[ns].last_scene is not None
                                                   for ns in ("ns1", "ns2")), FIRST_PLAN_S)
    for ns, goal, obstacles in (("ns1", NS1_GOAL, NS1_OBSTACLES), ("ns2", NS2_GOAL, NS2_OBSTACLES)):
        planner, probe = static.planners[ns], static.probes[ns]
        for path in probe.plans:
            _, xy = path_xy(path)
            np.testing.assert_allclose(xy[-1], goal, atol=1e-3)
        assert sorted(o.id for o in planner.last_scene.obstacles) == sorted(o.id for o in obstacles)
        assert planner.last_scene.agent.goal == goal
        status = static.wait_status(ns, lambda v: v["status"] == "solved")
        assert status is not None and status_values(status)["obstacles"] == str(len(obstacles))
    _, xy1 = path_xy(static.probes["ns1"].plans[-1])
    _, xy2 = path_xy(static.probes["ns2"].plans[-1])
    assert not np.allclose(xy1[-1], xy2[-1])


def test_static_scene_is_not_replanned_without_changes(static: Static):
    assert spin_until(static.executor, lambda: static.plans("ns1") > 0, FIRST_PLAN_S)
    spin_for(static.executor, 0.5)
    count = static.plans("ns1")
    spin_for(static.executor, 1.5)  # 7 timer ticks at 5 Hz
    assert static.plans("ns1") == count


def test_live_weight_change_alters_the_next_plan(static: Static):
    planner = static.planners["ns1"]
    with restored(planner, "risk.weight"):
        assert spin_until(static.executor, lambda: static.plans("ns1") > 0, FIRST_PLAN_S)
        results = {}
        for weight in (0.0, 2.0):
            count = static.plans("ns1")
            assert planner.set_parameters([Parameter("risk.weight", value=weight)])[0].successful
            path = static.wait_new_plan("ns1", count)
            assert path is not None
            status = static.wait_status("ns1", lambda v, w=weight: v["status"] == "solved"
                                        and float(v["weight"]) == w and "risk.weight" in v["trigger"])
            assert status is not None
            t, xy = path_xy(path)
            results[weight] = (t[-1], xy)
            assert float(status_values(status)["travel_time_s"]) == pytest.approx(t[-1], rel=1e-5)
        (t0, xy0), (t2, xy2) = results[0.0], results[2.0]
        assert t2 > t0 + 0.5  # a desensitized detour takes longer
        assert np.max(np.abs(xy2[:, 1])) > np.max(np.abs(xy0[:, 1])) + 0.5  # and keeps farther from the obstacles
        assert planner.set_parameters([Parameter("risk.weight", value=0.33)])[0].successful


def test_goal_or_robot_inside_an_obstacle_is_reported_without_a_plan(static: Static):
    planner, probe = static.planners["ns2"], static.probes["ns2"]
    with restored(planner, "start"):
        assert spin_until(static.executor, lambda: static.plans("ns2") > 0, FIRST_PLAN_S)
        good_plan = planner.last_plan
        count = static.plans("ns2")
        probe.goal_pub.publish(goal_message(0.5, 10.3))
        status = static.wait_status("ns2", lambda v: v["status"] == "goal_in_obstacle")
        assert status is not None and status.level == DiagnosticStatus.WARN
        assert "'7'" in status.message
        assert planner.set_parameters([Parameter("start", value=[0.0, 9.5])])[0].successful
        status = static.wait_status("ns2", lambda v: v["status"] == "robot_in_obstacle")
        assert status is not None and status.level == DiagnosticStatus.ERROR
        assert static.plans("ns2") == count and planner.last_plan is good_plan
        assert planner.set_parameters([Parameter("start", value=[0.0, 0.0])])[0].successful
        probe.goal_pub.publish(goal_message(*NS2_GOAL))
        path = static.wait_new_plan("ns2", count, FIRST_PLAN_S)
        assert path is not None
        np.testing.assert_allclose(path_xy(path)[1][-1], NS2_GOAL, atol=1e-3)


def test_failed_solves_keep_the_last_good_plan(static: Static, monkeypatch: pytest.MonkeyPatch):
    planner = static.planners["ns2"]
    with restored(planner, "risk.weight"):
        assert spin_until(static.executor, lambda: static.plans("ns2") > 0, FIRST_PLAN_S)
        real_plan = planner.planner.plan

        def infeasible(scene, **kwargs):
            return dataclasses.replace(real_plan(scene, **kwargs), status=Status.INFEASIBLE)

        # from here on no solve succeeds: a job already running finishes (and may publish) before the
        # last good plan is taken, so that nothing published after it comes from before
        monkeypatch.setattr(planner.planner, "plan", infeasible)
        assert spin_until(static.executor, lambda: not planner._worker.busy, WAIT_S)
        spin_for(static.executor, 0.3)
        good_plan, count = planner.last_plan, static.plans("ns2")
        assert planner.set_parameters([Parameter("risk.weight", value=0.5)])[0].successful
        status = static.wait_status("ns2", lambda v: v["status"] == "infeasible")
        assert status is not None and status.level == DiagnosticStatus.ERROR
        assert "keeping the last good plan" in status.message

        def broken(scene, **kwargs):
            raise RuntimeError("solver exploded")

        monkeypatch.setattr(planner.planner, "plan", broken)
        assert planner.set_parameters([Parameter("risk.weight", value=0.6)])[0].successful
        status = static.wait_status("ns2", lambda v: v["status"] == "error")
        assert status is not None and status.level == DiagnosticStatus.ERROR
        assert "solver exploded" in status.message
        spin_for(static.executor, 0.3)
        assert static.plans("ns2") == count and planner.last_plan is good_plan  # nothing bad was published
        monkeypatch.undo()
        assert planner.set_parameters([Parameter("risk.weight", value=0.33)])[0].successful
        assert static.wait_new_plan("ns2", count) is not None
        # the worker thread publishes a plan before the node records it on its executor: wait for both
        assert spin_until(static.executor, lambda: planner.last_plan is not good_plan, WAIT_S)


def test_drift_from_the_plan_triggers_a_replan_from_the_robot(static: Static):
    planner, probe = static.planners["ns1"], static.probes["ns1"]
    assert spin_until(static.executor, lambda: static.plans("ns1") > 0, FIRST_PLAN_S)
    count = static.plans("ns1")
    odom = Odometry()
    odom.header.frame_id = "map"
    odom.header.stamp = seconds_to_stamp(probe.now_s())
    odom.child_frame_id = "base_link"
    odom.pose.pose.position.x, odom.pose.pose.position.y = 2.0, 2.5
    odom.pose.pose.orientation.w = 1.0
    assert static.deliver("ns1", lambda: probe.odom_pub.publish(odom), lambda: static.plans("ns1") > count)
    path = probe.plans[-1]
    np.testing.assert_allclose(path_xy(path)[1][0], (2.0, 2.5), atol=1e-9)
    status = static.wait_status("ns1", lambda v: "drift" in v["trigger"] and v["status"] == "solved")
    assert status is not None
    drift_m = float(status_values(status)["trigger"].split("drift ")[1].split(" m")[0])
    assert drift_m > planner.get_parameter("replan.drift_tolerance").value


def test_one_update_of_many_tracks_makes_one_plan_and_plans_follow_the_rate_limit(static: Static):
    planner, probe = static.planners["ns2"], static.probes["ns2"]
    with restored(planner, "replan.settle_s"):
        assert spin_until(static.executor, lambda: static.plans("ns2") > 0, FIRST_PLAN_S)
        assert planner.set_parameters([Parameter("replan.settle_s", value=0.1)])[0].successful
        spin_for(static.executor, 0.5)
        # one tracker update: three tracks, one Odometry each, published back to back
        tracks = [Obstacle((4.0 + 3.0 * k, 12.0 + k), (0.0, 0.0), (0.05, 0.05), id=f"t{k}") for k in range(3)]
        count = static.plans("ns2")
        stamp = probe.now_s()
        for track in tracks:
            probe.obstacles_pub.publish(odometry_from_obstacle(track, stamp, "map"))
        assert static.wait_new_plan("ns2", count) is not None
        spin_for(static.executor, 1.0)  # five periods at 5 Hz: no second plan for the same update
        assert static.plans("ns2") == count + 1
        assert {"t0", "t1", "t2"} <= {o.id for o in planner.last_scene.obstacles}
        # a stream of changes faster than replan_rate_hz: plans start at least one period apart
        period = 1.0 / planner.get_parameter("replan_rate_hz").value
        assert planner.set_parameters([Parameter("replan.settle_s", value=0.0)])[0].successful
        first = len(planner.history)
        for k in range(60):
            moved = dataclasses.replace(tracks[0], position=(4.0 + 0.01 * k, 12.0))
            probe.obstacles_pub.publish(odometry_from_obstacle(moved, probe.now_s(), "map"))
            spin_for(static.executor, 0.02, step_s=0.005)
        spin_until(static.executor, lambda: len(planner.history) > first + 2, WAIT_S)
        starts = [start for start, _plan, _scene in list(planner.history)[first - 1:]]
        assert len(starts) >= 3
        assert min(np.diff(starts)) >= period * (1.0 - 1e-6)
        assert planner.set_parameters([Parameter("replan.settle_s", value=0.005)])[0].successful


@pytest.mark.slow  # a whole budget search
def test_a_new_goal_stops_a_running_budget_search(static: Static, monkeypatch: pytest.MonkeyPatch):
    """A budget search that a new goal supersedes stops before its next solve (the node logs it to
    /rosout): no plan to the old goal comes from it, and the next plan is the new goal's budget plan."""
    planner, probe = static.planners["ns2"], static.probes["ns2"]
    other = (3.0, 20.0)
    arrived = threading.Event()
    real_plan = planner.planner.plan

    def held(scene, *args, **kwargs):
        # a solve for the old goal returns only once the node has the new one (bounded): the goal
        # surely arrives while the search runs, however fast its solves are
        if tuple(scene.agent.goal) == NS2_GOAL:
            arrived.wait(WAIT_S)
        return real_plan(scene, *args, **kwargs)

    try:
        with restored(planner, "risk.time_budget"):
            assert spin_until(static.executor, lambda: static.plans("ns2") > 0, FIRST_PLAN_S)
            # no plan of an earlier test still runs; the plans this test makes start after `began` (a plan
            # published before may still be on its way to the probe)
            assert spin_until(static.executor, lambda: not planner._worker.busy, WAIT_S)
            began = probe.now_s()
            monkeypatch.setattr(planner.planner, "plan", held)
            assert planner.set_parameters([Parameter("risk.time_budget", value=1.15)])[0].successful
            assert spin_until(static.executor, lambda: planner._worker.busy, WAIT_S), "no search started"
            probe.goal_pub.publish(goal_message(*other))
            assert spin_until(static.executor, lambda: planner._goal == other, WAIT_S)
            arrived.set()
            status = static.wait_status("ns2", lambda v: v.get("budget") == "time 1.15"
                                        and v.get("budget_status") == "solved", FIRST_PLAN_S)
            assert status is not None
            assert spin_until(static.executor, lambda: len(probe.plans_after(began)) > 0, WAIT_S)
            ends = [path_xy(p)[1][-1] for p in probe.plans_after(began)]
            np.testing.assert_allclose(ends, [other] * len(ends), atol=1e-3)
            assert spin_until(static.executor, lambda: any("budget search stopped after 1 solves: superseded" in m.msg
                                                           for m in probe.log), WAIT_S)
    finally:  # the fixture's goal again, for the tests that follow, also when a check above failed
        arrived.set()
        monkeypatch.undo()
        count = static.plans("ns2")
        probe.goal_pub.publish(goal_message(*NS2_GOAL))
        assert spin_until(static.executor, lambda: any(np.allclose(path_xy(p)[1][-1], NS2_GOAL, atol=1e-3)
                                                       for p in probe.plans[count:]), FIRST_PLAN_S)


def test_housekeeping_runs_less_often_while_a_plan_runs(static: Static, monkeypatch: pytest.MonkeyPatch):
    """While a plan runs, when no plan can start, housekeeping runs every BUSY_HOUSEKEEPING_S instead of
    every 1 / replan_rate_hz (each wake-up of the executor takes the GIL from the planning worker), and
    at the rate again once the plan has ended."""
    planner = static.planners["ns1"]
    release = threading.Event()
    real_plan = planner.planner.plan
    rate = 50.0

    def held(scene, *args, **kwargs):
        release.wait(WAIT_S)  # the plan runs until the checks below are done (bounded)
        return real_plan(scene, *args, **kwargs)

    def period_s() -> float:
        return planner._housekeeping.timer_period_ns * 1e-9

    try:
        with restored(planner, "replan_rate_hz", "risk.weight"):
            assert spin_until(static.executor, lambda: static.plans("ns1") > 0, FIRST_PLAN_S)
            assert spin_until(static.executor, lambda: not planner._scheduler.busy, WAIT_S)
            assert planner.set_parameters([Parameter("replan_rate_hz", value=rate)])[0].successful
            assert period_s() == pytest.approx(1.0 / rate)
            monkeypatch.setattr(planner.planner, "plan", held)
            count = static.plans("ns1")
            assert planner.set_parameters([Parameter("risk.weight", value=1.0)])[0].successful
            assert spin_until(static.executor, lambda: planner._worker.busy, WAIT_S), "no plan started"
            assert period_s() == pytest.approx(BUSY_HOUSEKEEPING_S)
            release.set()
            assert static.wait_new_plan("ns1", count) is not None
            assert spin_until(static.executor, lambda: not planner._scheduler.busy, WAIT_S)
            assert period_s() == pytest.approx(1.0 / rate)
    finally:
        release.set()
        monkeypatch.undo()


def within_budget(planner: RcsPlannerNode, values: dict[str, str], budget: float) -> None:
    """The published plan a budget status names keeps its time budget, checked on the plan itself (the
    status's values have 6 digits), and the status reports its travel times."""
    entry = published_entry(planner, values)
    assert entry is not None, f"the status names a plan the planner did not publish: {values}"
    plan = entry[1]
    assert plan.travel_time <= budget * plan.budget["nominal_travel_time"] * (1 + 1e-9)
    assert float(values["travel_time_s"]) == pytest.approx(plan.travel_time, rel=1e-5)
    assert float(values["nominal_travel_time_s"]) == pytest.approx(plan.budget["nominal_travel_time"], rel=1e-5)


def test_a_time_budget_plans_the_lowest_risk_path_within_it(static: Static):
    """risk.time_budget makes the next plan a budget search: its travel time stays within the budget of
    the nominal one, and /diagnostics reports the weight it chose; risk.max_solves bounds its solves
    and risk.max_search_time_s its wall time; 0 turns it off again."""
    planner = static.planners["ns2"]
    with restored(planner, "risk.time_budget", "risk.max_solves", "risk.max_search_time_s"):
        assert spin_until(static.executor, lambda: static.plans("ns2") > 0, FIRST_PLAN_S)
        assert planner.set_parameters([Parameter("risk.time_budget", value=0.5)])[0].successful is False
        assert planner.set_parameters([Parameter("risk.time_budget", value=1.1)])[0].successful
        status = static.wait_status("ns2", lambda v: v.get("budget") == "time 1.1"
                                    and v.get("budget_status") == "solved", FIRST_PLAN_S)
        assert status is not None
        values = status_values(status)
        assert values["budget"] == "time 1.1" and float(values["weight"]) > 0.0
        within_budget(planner, values, 1.1)
        assert 1 <= int(values["budget_solves"]) <= MAX_SOLVES
        assert values["budget_time_limited"] in ("true", "false")
        assert values["obstacle_weights"] in ("uniform", "crossing_time")
        assert values["track_relevance"] in ("true", "false")
        assert float(values["relevance_spread"]) in (0.0, SEARCH_SPREAD)
        assert float(values["track_width"]) in (TRACK_WIDTH, SEARCH_TRACK_WIDTH)
        # the budget is a bound of the problem, and the plan keeps it (to the 6 digits of each value)
        assert float(values["travel_time_s"]) <= float(values["travel_time_bound_s"]) * (1 + 1e-5)
        assert float(values["travel_time_bound_s"]) <= 1.1 * float(values["nominal_travel_time_s"]) * (1 + 1e-5)
        for pair in values.get("obstacle_weight_factors", "").split():  # id:factor, one per obstacle
            assert float(pair.rpartition(":")[2]) > 0.0
        assert values["collision_probability_method"] in ("exact", "monte_carlo")
        # a bound on the solves: the next search keeps it
        assert planner.set_parameters([Parameter("risk.max_solves", value=1)])[0].successful is False
        assert all(r.successful for r in planner.set_parameters([Parameter("risk.max_solves", value=5),
                                                                 Parameter("risk.time_budget", value=1.2)]))
        status = static.wait_status("ns2", lambda v: v.get("budget") == "time 1.2"
                                    and v.get("budget_status") == "solved", FIRST_PLAN_S)
        assert status is not None
        values = status_values(status)
        assert 2 <= int(values["budget_solves"]) <= 5
        within_budget(planner, values, 1.2)
        # a bound on the search's wall time shorter than any solve: a new search, which ends with the
        # nominal plan (it meets the budget), time-limited
        assert planner.set_parameters([Parameter("risk.max_search_time_s", value=1e-6)])[0].successful
        status = static.wait_status("ns2", lambda v: v.get("budget") == "time 1.2"
                                    and v.get("budget_time_limited") == "true", FIRST_PLAN_S)
        assert status is not None
        values = status_values(status)
        assert values["budget_status"] == "solved" and values["budget_solves"] == "1"
        assert float(values["weight"]) == 0.0
        assert planner.set_parameters([Parameter("risk.time_budget", value=0.0)])[0].successful


def test_a_budget_search_publishes_its_better_plans_while_it_runs(static: Static):
    """With risk.publish_progress (the default) a budget search publishes the nominal plan at once, then
    each better plan within the budget, all stamped with the search's start, each reported on
    /diagnostics as ``searching`` and shown by markers; the chosen plan, which the status then reports,
    is the last of them. With it off, the search publishes its chosen plan alone."""
    planner, probe = static.planners["ns2"], static.probes["ns2"]

    def search(budget: float) -> tuple[dict, list]:
        assert planner.set_parameters([Parameter("risk.time_budget", value=budget)])[0].successful
        status = static.wait_status("ns2", lambda v: v.get("budget") == f"time {budget}"
                                    and v.get("budget_status") == "solved", FIRST_PLAN_S)
        assert status is not None
        values = status_values(status)
        stamp = float(values["plan_start_s"])

        def mine() -> list:
            return [p for p in probe.plans if abs(stamp_to_seconds(p.header.stamp) - stamp) < 1e-6]

        # a topic keeps its order: once the chosen plan is in, every plan published before it is too
        assert spin_until(static.executor, lambda: any(
            path_xy(p)[0][-1] == pytest.approx(float(values["travel_time_s"]), rel=1e-5) for p in mine()), WAIT_S)
        return values, mine()

    with restored(planner, "risk.time_budget", "risk.max_solves", "risk.publish_progress"):
        assert spin_until(static.executor, lambda: static.plans("ns2") > 0, FIRST_PLAN_S)
        assert planner.set_parameters([Parameter("risk.max_solves", value=40)])[0].successful
        values, paths = search(1.15)
        nominal, chosen = float(values["nominal_travel_time_s"]), float(values["travel_time_s"])
        durations = [float(path_xy(p)[0][-1]) for p in paths]
        assert len(paths) >= 2 and float(values["weight"]) > 0.0
        assert durations[0] == pytest.approx(nominal, rel=1e-5)  # the nominal plan first
        assert durations[-1] == pytest.approx(chosen, rel=1e-5)
        assert all(d <= 1.15 * nominal * (1 + 1e-5) for d in durations)
        # while it ran, the status reported each of them as the search's, and markers showed them
        stamp = float(values["plan_start_s"])
        running = [status_values(st) for st in probe.statuses("ns2/rcs_planner")
                   if status_values(st).get("status") == "searching"
                   and float(status_values(st)["plan_start_s"]) == pytest.approx(stamp, abs=1e-6)]
        assert running and all(v["budget"] == "time 1.15" and v["budget_status"] == "searching" for v in running)
        assert float(running[0]["weight"]) == 0.0 and float(running[-1]["weight"]) > 0.0  # the nominal plan first
        reported = [float(v["travel_time_s"]) for v in running]
        assert all(any(r == pytest.approx(d, rel=1e-5) for r in reported) for d in durations)
        assert all(any(r == pytest.approx(d, rel=1e-5) for d in durations) for r in reported)
        shown = [m for m in probe.markers if m.markers
                 and stamp_to_seconds(m.markers[0].header.stamp) == pytest.approx(stamp, abs=1e-6)]
        assert len(shown) >= 2  # a better plan's while the search ran, then the chosen plan's
        assert planner.set_parameters([Parameter("risk.publish_progress", value=False)])[0].successful
        values, paths = search(1.25)
        assert len(paths) == 1 and float(values["weight"]) > 0.0
