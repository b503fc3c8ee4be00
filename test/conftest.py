"""Test-wide set-up: keep every ROS participant of a test run private to that run.

This runs when pytest loads the test folder, before any test module can import rclpy, and
fixes the ROS environment of this process:

* ROS_HOME and ROS_LOG_DIR point into a fresh temporary folder, removed when the process ends,
  so logs never land in ~/.ros;
* ROS_DOMAIN_ID is a private id derived from the process id, so two test runs on one machine
  (or a ROS system already running there) do not see each other's nodes;
* discovery is limited to this machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST); a test that
  needs no other process may set OFF itself before it creates its context.

Tests that start ROS processes use the ``ros_env`` fixture, which gives each subprocess its own
domain id and folders. This module must not import rclpy.
"""

from __future__ import annotations

import atexit
import itertools
import os
import shutil
import tempfile
from pathlib import Path

import pytest

# Domain ids 0..101 are the ones whose default DDS ports stay below the Linux ephemeral port
# range (32768 and up); 0 is everybody's default and is left alone. This process takes one id
# from 1..50 and hands out ids for subprocesses from 51..101, so they never clash with it.
_PROCESS_IDS = range(1, 51)
_SUBPROCESS_IDS = range(51, 102)

_ROS_TMP = Path(tempfile.mkdtemp(prefix="rcs_planner_ros_"))
atexit.register(shutil.rmtree, _ROS_TMP, ignore_errors=True)

PROCESS_DOMAIN_ID = _PROCESS_IDS[os.getpid() % len(_PROCESS_IDS)]

os.environ["ROS_HOME"] = str(_ROS_TMP / "ros_home")
os.environ["ROS_LOG_DIR"] = str(_ROS_TMP / "log")
os.environ["ROS_DOMAIN_ID"] = str(PROCESS_DOMAIN_ID)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)  # deprecated in Jazzy; warns next to the range
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")

_next_subprocess_id = itertools.count(os.getpid())


def free_domain_id() -> int:
    """A domain id for a subprocess: distinct on each call (for up to 51 calls in a process)
    and never the id of this test process."""
    return _SUBPROCESS_IDS[next(_next_subprocess_id) % len(_SUBPROCESS_IDS)]


@pytest.fixture
def ros_env(tmp_path: Path) -> dict[str, str]:
    """Environment for a ROS subprocess: a copy of os.environ with its own domain id and its own
    ROS_HOME and ROS_LOG_DIR under the test's tmp_path. Processes that must talk to each other
    are started with the same dict."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(free_domain_id())
    env["ROS_HOME"] = str(tmp_path / "ros_home")
    env["ROS_LOG_DIR"] = str(tmp_path / "ros_log")
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    return env


@pytest.fixture
def limit_prices(monkeypatch) -> list[int]:
    """The paths the risk limit searches price from now on, one entry each: a counting wrapper of
    :meth:`rcs_planner.planning.exact_risk.PathPricer.exact`, which prices their paths."""
    from rcs_planner.planning.exact_risk import PathPricer

    priced: list[int] = []
    price = PathPricer.exact
    monkeypatch.setattr(PathPricer, "exact", lambda *a, **k: priced.append(1) or price(*a, **k))
    return priced
