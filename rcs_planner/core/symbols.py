"""The declared symbols of a problem and the checks that turn given values into vectors and columns.

Shared by :mod:`rcs_planner.core.ocp` and :mod:`rcs_planner.core.families`; every check raises
ValueError naming the field.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np


@dataclass
class Variable:
    """One declared symbol of the problem: its kind, name, symbol and numeric attributes."""

    kind: str
    name: str
    sym: ca.SX
    lb: np.ndarray | None = None
    ub: np.ndarray | None = None
    nominal: np.ndarray | None = None
    variance: np.ndarray | None = None
    default: np.ndarray | None = None

    @property
    def size(self) -> int:
        """Number of scalar entries."""
        return int(self.sym.numel())


def as_vector(value, size: int, field_name: str, broadcast: bool = True) -> np.ndarray:
    """``value`` as a float vector of length ``size`` (a scalar is broadcast if allowed).

    Raises ValueError naming the field.
    """
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{field_name}: not a number or numeric vector: {value!r}") from exc
    if broadcast and arr.size == 1 and size != 1:
        arr = np.full(size, float(arr[0]))
    if arr.size != size:
        raise ValueError(f"{field_name}: expected {size} value(s), got {arr.size}")
    if np.any(np.isnan(arr)):
        raise ValueError(f"{field_name}: NaN is not allowed")
    return arr


def as_column(expr, field_name: str) -> ca.SX:
    """Return ``expr`` as an SX column vector, raising ValueError naming the field."""
    if isinstance(expr, (int, float, np.ndarray, list, tuple)):
        expr = ca.SX(ca.DM(np.asarray(expr, dtype=float)))
    if isinstance(expr, ca.MX):
        raise ValueError(f"{field_name}: MX expressions are not supported; use the SX symbols of the problem")
    if not isinstance(expr, (ca.SX, ca.DM)):
        raise ValueError(f"{field_name}: expected a CasADi SX expression, got {type(expr).__name__}")
    expr = ca.SX(expr)
    if expr.is_empty():
        return ca.SX(0, 1)
    if expr.size2() != 1:
        if expr.size1() == 1:
            expr = expr.T
        else:
            raise ValueError(f"{field_name}: expected a column vector, got shape {expr.shape}")
    return expr


def as_scalar(expr, field_name: str) -> ca.SX:
    """Return ``expr`` as a 1 x 1 SX, raising ValueError naming the field."""
    col = as_column(expr, field_name)
    if col.numel() != 1:
        raise ValueError(f"{field_name}: expected a scalar, got {col.numel()} entries")
    return col

