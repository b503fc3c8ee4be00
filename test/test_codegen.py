"""The compiled-code path gives the same solution as the interpreted one, is cached, and its build stops."""

from __future__ import annotations

import os
import shutil
import stat
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from core_problems import single_obstacle_problem, swing_guesses

from rcs_planner.core.codegen import CompiledFunctions
from rcs_planner.core.solver import RcsSolver, RiskSettings, SolverOptions, Status
from rcs_planner.core.transcription import MultipleShooting

HAS_CC = any(shutil.which(name) for name in (os.environ.get("CC"), "gcc", "cc") if name)


@pytest.mark.slow
@pytest.mark.skipif(not HAS_CC, reason="no C compiler (CC, gcc or cc) on the PATH")
def test_compiled_functions_match_interpreted(tmp_path, monkeypatch):
    monkeypatch.setenv("RCS_PLANNER_CACHE", str(tmp_path))
    guesses = swing_guesses(10, sides=(-3.0,))
    plain = RcsSolver(single_obstacle_problem(), RiskSettings(weight=10.0), MultipleShooting(10, 2))
    compiled = RcsSolver(single_obstacle_problem(), RiskSettings(weight=10.0), MultipleShooting(10, 2),
                         SolverOptions(codegen=True, codegen_flags=("-O0",)))
    # until the background build is done, solves run on the interpreted functions
    assert compiled.codegen_status in ("building", "ready")
    assert compiled.wait_for_codegen(timeout=600), compiled.codegen_status
    a = plain.solve(guess=guesses)
    b = compiled.solve(guess=guesses)
    assert compiled.codegen_status == "active"
    assert a.status is Status.SOLVED and b.status is Status.SOLVED
    assert b.T == pytest.approx(a.T, rel=1e-9)
    assert np.allclose(b.x, a.x, atol=1e-7) and np.allclose(b.u, a.u, atol=1e-7)
    assert b.iterations == a.iterations
    # warm starts work on the compiled functions too
    warm = compiled.solve(data={"start": [0.02, 0.0]}, warm_start=b)
    assert warm.status is Status.SOLVED and warm.iterations < b.iterations
    # the same structure is found in the cache without a new build
    again = RcsSolver(single_obstacle_problem(), RiskSettings(weight=1.0), MultipleShooting(10, 2),
                      SolverOptions(codegen=True, codegen_flags=("-O0",)))
    assert again._compiled._process is None and again.codegen_status == "active"
    assert len(list(tmp_path.glob("*.so"))) == 1


def _gone(pid: int) -> bool:
    """Whether process ``pid`` has ended (a zombie waiting for its reaper counts as ended)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except (OSError, IndexError):
        return True


@pytest.mark.slow
@pytest.mark.parametrize("leader_dead", [False, True], ids=["build running", "build process already dead"])
def test_close_stops_the_compiler_of_a_running_build(tmp_path, monkeypatch, leader_dead):
    """close() stops the whole build, the compiler it runs included, within its bounded waits; also when
    the build process itself is gone and only its compiler is left."""
    marker = tmp_path / "compiler.pid"
    fake = tmp_path / "fake-cc"
    fake.write_text(f"#!/bin/sh\necho $$ > {marker}\nexec sleep 300\n")
    fake.chmod(fake.stat().st_mode | stat.S_IXUSR)
    monkeypatch.setenv("CC", str(fake))
    x = ca.SX.sym("x", 2)
    build = CompiledFunctions({"f": ca.Function("f", [x], [ca.sumsqr(x)])}, folder=tmp_path / "cache")
    try:
        deadline = time.monotonic() + 120.0
        while not (marker.exists() and marker.read_text().strip()) and time.monotonic() < deadline:
            assert build._process.poll() is None, [p.read_text() for p in (tmp_path / "cache").glob("*.log")]
            time.sleep(0.05)
        assert marker.exists(), "the build never started the compiler"
        pid = int(marker.read_text())
        assert not _gone(pid)
        if leader_dead:
            build._process.kill()
            build._process.wait(timeout=10.0)
            assert not _gone(pid)
    finally:
        clock = time.monotonic()
        build.close(timeout=5.0)
        closing = time.monotonic() - clock
    assert build._process.poll() is not None
    deadline = time.monotonic() + 5.0
    while not _gone(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _gone(pid), "the compiler outlived close()"
    assert closing < 11.0
    assert not build.ready() and "exit code" in (build.error or "")
