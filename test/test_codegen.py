"""The compiled-code path gives the same solution as the interpreted one, and is cached."""

from __future__ import annotations

import numpy as np
import pytest
from core_problems import single_obstacle_problem, swing_guesses

from rcs_planner.core.solver import RcsSolver, RiskSettings, SolverOptions, Status
from rcs_planner.core.transcription import MultipleShooting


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
