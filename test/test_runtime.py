"""run_node in a real process: a node whose shutdown hangs prints every thread's stack, and still exits 0.

The node under test blocks in ``destroy_node`` until the test writes a line to its stdin, as a hung
shutdown would; the test reads its stderr until the stack dump names ``destroy_node`` (a bounded
wait on the pipe), then releases it. Every wait is bounded.
"""

from __future__ import annotations

import queue
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from ros_helpers import repo_env

#: every test here starts a ROS process
pytestmark = pytest.mark.slow

SCRIPT = '''
import sys

from rclpy.node import Node

from rcs_planner.ros import runtime

runtime.SHUTDOWN_DUMP_S = 0.5


class StuckAtExit(Node):
    """Says when it spins; its destruction waits for a line on stdin."""

    def __init__(self):
        super().__init__("stuck_at_exit")
        self._timer = self.create_timer(0.05, self._spinning)

    def _spinning(self):
        self._timer.cancel()
        print("spinning", flush=True)

    def destroy_node(self):
        print("destroying", flush=True)
        sys.stdin.readline()
        super().destroy_node()


runtime.run_node(StuckAtExit, "stuck_at_exit")
'''
WAIT_S = 60.0


def _lines(stream, out: queue.Queue) -> None:
    """Put each line of ``stream`` on ``out``, then None at its end."""
    for line in iter(stream.readline, ""):
        out.put(line)
    out.put(None)


def _read_until(lines: queue.Queue, seen: list[str], predicate, timeout_s: float) -> bool:
    """Collect lines into ``seen`` until ``predicate(seen)`` holds (True) or the stream ends or
    ``timeout_s`` passes (False)."""
    while not predicate(seen):
        try:
            line = lines.get(timeout=timeout_s)
        except queue.Empty:
            return False
        if line is None:
            return False
        seen.append(line)
    return True


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_node_stuck_in_shutdown_prints_its_stacks_and_exits(ros_env: dict[str, str], tmp_path: Path, sig: int):
    script = tmp_path / "stuck.py"
    script.write_text(SCRIPT)
    proc = subprocess.Popen([sys.executable, str(script)], env=repo_env(ros_env), cwd=tmp_path, text=True,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    out_lines: queue.Queue = queue.Queue()
    err_lines: queue.Queue = queue.Queue()
    readers = [threading.Thread(target=_lines, args=(proc.stdout, out_lines), daemon=True),
               threading.Thread(target=_lines, args=(proc.stderr, err_lines), daemon=True)]
    for reader in readers:
        reader.start()
    out: list[str] = []
    err: list[str] = []
    try:
        assert _read_until(out_lines, out, lambda s: "spinning\n" in s, WAIT_S), (out, proc.poll())
        proc.send_signal(sig)
        assert _read_until(out_lines, out, lambda s: "destroying\n" in s, WAIT_S), out
        dumped = _read_until(err_lines, err, lambda s: any("in destroy_node" in line for line in s), WAIT_S)
        assert dumped, "".join(err)
        proc.stdin.write("\n")
        proc.stdin.flush()
        assert proc.wait(timeout=WAIT_S) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=WAIT_S)
        for reader in readers:
            reader.join(timeout=WAIT_S)
    text = "".join(err)
    assert "most recent call first" in text  # faulthandler's stack dump of each thread
    assert "Traceback" not in text
