"""Relevance functions rho(z) that weight a constraint's sensitivity by its value.

Each entry of :data:`RELEVANCE` is the smooth profile rho~(z). The paper's piecewise
rule turns it into the relevance actually used::

    rho(z) = rho~(z)  for z <= 0   (constraint satisfied: relevance fades with margin)
    rho(z) = rho~(0)  for z > 0    (constraint violated: full relevance)

which is ``rho~(min(z, 0))``. Every profile is written with CasADi operations, so the
same entry serves symbolic expressions (``casadi.SX``/``MX``) and numbers.
"""

from __future__ import annotations

from typing import Callable

import casadi as ca
import numpy as np


def _logistic(z):
    # written with exp(-|z|) <= 1 so that neither the value nor its gradient overflows
    e = ca.exp(-ca.fabs(z))
    return ca.if_else(z >= 0, 1.0 / (1.0 + e), e / (1.0 + e))


def _logistic_derivative(z):
    # s(z) (1 - s(z)) = e / (1 + e)^2 with e = exp(-|z|), symmetric in z
    e = ca.exp(-ca.fabs(z))
    return e / (1.0 + e) ** 2


#: Named relevance profiles rho~(z); the piecewise rule is applied by :func:`relevance`.
RELEVANCE: dict[str, Callable] = {
    "logistic_derivative": _logistic_derivative,
    "gaussian": lambda z: ca.exp(-z**2),
    "hat": lambda z: ca.fmax(0.0, 1.0 - ca.fabs(z)),
    "logistic": _logistic,
    "cauchy": lambda z: 1.0 / (1.0 + z**2),
    "inverse_square": lambda z: 1.0 / (1.0 + ca.fabs(z)) ** 2,
}

DEFAULT_RELEVANCE = "logistic_derivative"


def check_relevance(name: str, field: str = "relevance") -> str:
    """Return ``name`` if it is a known relevance function, else raise ValueError."""
    if name not in RELEVANCE:
        raise ValueError(
            f"{field}: unknown relevance function {name!r}; expected one of {sorted(RELEVANCE)}"
        )
    return name


def relevance(name: str, z):
    """Relevance rho(z) of constraint value ``z`` (g <= 0 is satisfied), symbolic or numeric."""
    return RELEVANCE[check_relevance(name)](ca.fmin(z, 0.0))


def relevance_numpy(name: str, z) -> np.ndarray:
    """Numeric relevance of an array of constraint values, as a numpy array of the same shape."""
    z = np.asarray(z, dtype=float)
    out = np.asarray(ca.DM(relevance(name, ca.DM(z.reshape(-1)))).full()).reshape(z.shape)
    return out
