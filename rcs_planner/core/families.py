"""Families of identical path constraints: the declaration, its checked functions and the member values.

A :class:`Family` is declared on an :class:`~rcs_planner.core.ocp.OptimalControlProblem` with
``ocp.family(name, count)`` (see the module docstring of :mod:`rcs_planner.core.ocp`);
:meth:`~rcs_planner.core.ocp.OptimalControlProblem.finalize` turns it into
:class:`FamilyFunctions`, and each solve gives the members that exist as :class:`MemberValues`,
which :func:`member_block` stacks into the rows [active; md; mp0; mq] of the NLP parameters.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from rcs_planner.core.symbols import Variable, as_column


@dataclass
class Family:
    """A family of identical path constraints, one member per slot; see :mod:`rcs_planner.core.ocp`.

    Its symbols are templates: ``data`` and ``parameter`` return the symbol of one member,
    and ``add_path_constraint`` takes expressions of them, of the problem's states, data,
    parameters and time.
    """

    name: str
    count: int
    variables: dict[str, Variable] = field(default_factory=dict)
    path: list[ca.SX] = field(default_factory=list)
    path_names: list[str] = field(default_factory=list)
    #: the relevance weight of each block of ``path`` (rows of 1 when none was given)
    relevance_weights: list[ca.SX] = field(default_factory=list)
    #: the relevance scale of each block of ``path`` (rows of 1 when none was given)
    relevance_scales: list[ca.SX] = field(default_factory=list)

    def _declare(self, kind: str, name: str, size: int) -> ca.SX:
        if not isinstance(name, str) or not name.isidentifier():
            raise ValueError(f"family {self.name}: {kind} name must be an identifier, got {name!r}")
        if name in self.variables:
            raise ValueError(f"family {self.name}: {kind} {name!r}: the name is already used")
        if not isinstance(size, int) or size < 1:
            raise ValueError(f"family {self.name}: {kind} {name!r}: size must be a positive integer, got {size!r}")
        sym = ca.SX.sym(f"{self.name}.{name}", size)
        self.variables[name] = Variable(kind, name, sym)
        return sym

    def data(self, name: str, size: int = 1) -> ca.SX:
        """Declare per-member data (a position, a radius, ...); returns the template symbol."""
        return self._declare("data", name, size)

    def parameter(self, name: str, size: int = 1) -> ca.SX:
        """Declare a per-member uncertain parameter; nominal values and variances come per solve."""
        return self._declare("parameter", name, size)

    def add_path_constraint(self, expr, name: str = "", relevance_weight=None, relevance_scale=None) -> None:
        """Add member path inequalities g(x, p, t, member) <= 0.

        ``relevance_weight`` w and ``relevance_scale`` s (expressions of the same symbols, one row
        or one per row of ``expr``; default 1; s > 0) shape each row's relevance:
        S_r = diag(w rho(g / s)) S_g.
        """
        label = f"family {self.name}: add_path_constraint"
        g = as_column(expr, label)
        self.relevance_weights.append(relevance_weight_rows(relevance_weight, g.numel(), label))
        self.relevance_scales.append(relevance_weight_rows(relevance_scale, g.numel(), label, "relevance_scale"))
        self.path.append(g)
        base = name or f"g{len(self.path_names)}"
        self.path_names.extend([base] if g.numel() == 1 else [f"{base}[{i}]" for i in range(g.numel())])

    def names(self, kind: str) -> list[str]:
        """Names of the member symbols of one kind (``data`` or ``parameter``), in order."""
        return [v.name for v in self.variables.values() if v.kind == kind]

    def layout(self, kind: str) -> dict[str, slice]:
        """Slices of each named member symbol inside the stacked member vector of its kind."""
        out, offset = {}, 0
        for v in self.variables.values():
            if v.kind == kind:
                out[v.name] = slice(offset, offset + v.size)
                offset += v.size
        return out

    def stack(self, kind: str) -> ca.SX:
        """Stacked template symbols of one kind."""
        syms = [v.sym for v in self.variables.values() if v.kind == kind]
        return ca.vertcat(*syms) if syms else ca.SX(0, 1)


def relevance_weight_rows(weight, rows: int, label: str, what: str = "relevance_weight") -> ca.SX:
    """The relevance weight (or scale, ``what``) of ``rows`` constraint rows: ``weight`` (None: 1;
    one row is repeated)."""
    if weight is None:
        return ca.SX.ones(rows, 1)
    w = as_column(weight, f"{label}: {what}")
    if w.numel() == 1:
        return ca.repmat(w, rows, 1)
    if w.numel() != rows:
        raise ValueError(f"{label}: {what}: expected one row or one per constraint row ({rows}), "
                         f"got {w.numel()}")
    return w


@dataclass
class FamilyFunctions:
    """One checked family: its member constraint g(x, p, t, d, md, mp) and sizes.

    ``md`` and ``mp`` are one member's stacked data and parameters.
    """

    name: str
    count: int
    g: ca.Function
    nmd: int
    nmp: int
    ng: int
    family: Family
    #: w(x, p, t, d, md, mp): the relevance weight of each row (None: all 1)
    w: ca.Function | None = None
    #: s(x, p, t, d, md, mp): the relevance scale of each row (None: all 1)
    s: ca.Function | None = None

    @property
    def block(self) -> int:
        """Entries of one member in the NLP parameter vector: [active; md; mp0; mq]."""
        return 1 + self.nmd + 2 * self.nmp


@dataclass
class MemberValues:
    """Values of the members of a family that exist in one solve: one row per member.

    ``data`` maps each member data name to an (n, size) array, ``nominal`` and ``variance``
    each member parameter name; members n to count - 1 are inactive. A missing variance
    means 1 (weight 1 in the penalty); a zero variance makes the component certain
    (weight 0 in the penalty). ``weight`` (n values, default 1) multiplies each member's
    penalty weights: per-member weights of Q.
    """

    data: dict = field(default_factory=dict)
    nominal: dict = field(default_factory=dict)
    variance: dict | None = None
    weight: np.ndarray | None = None

    def count(self, family: str = "members") -> int:
        """Number of members given (the length of every array); raises ValueError when they differ."""
        sizes = {}
        for kind, values in (("data", self.data), ("nominal", self.nominal), ("variance", self.variance or {})):
            for name, value in values.items():
                arr = np.asarray(value, dtype=float)
                sizes[f"{kind} {name}"] = arr.shape[0] if arr.ndim else 1
        if self.weight is not None:
            arr = np.asarray(self.weight, dtype=float)
            sizes["weight"] = arr.shape[0] if arr.ndim else 1
        if not sizes:
            return 0
        counts = set(sizes.values())
        if len(counts) != 1:
            raise ValueError(f"{family}: every member array needs one row per member, got {sizes}")
        return counts.pop()


def member_block(ff: FamilyFunctions, values: MemberValues | None, q_scaling: str = "identity") -> np.ndarray:
    """The (count, block) array of a family's members, [active; md; mp0; mq] per row.

    Raises ValueError naming the family and key for missing, unknown or non-finite values,
    or more members than slots. ``q_scaling`` ``identity`` gives q = 1 for an uncertain
    component (variance > 0 or not given) and 0 for a certain one; ``variance`` q = variance.
    A member's ``weight`` multiplies its q.
    """
    fam = ff.family
    label = f"members.{fam.name}"
    out = np.zeros((ff.count, ff.block))
    if values is None:
        return out
    n = values.count(label)
    if n > ff.count:
        raise ValueError(f"{label}: {n} members given, the problem has {ff.count} slots")
    if n == 0:
        return out
    out[:n, 0] = 1.0
    for kind, given, offset in (("data", values.data, 1), ("nominal", values.nominal, 1 + ff.nmd)):
        layout = fam.layout("data" if kind == "data" else "parameter")
        unknown = set(given) - set(layout)
        if unknown:
            raise ValueError(f"{label}.{kind}: unknown name(s) {sorted(unknown)}; known: {sorted(layout)}")
        for name, sl in layout.items():
            if name not in given:
                raise ValueError(f"{label}.{kind}.{name}: missing")
            arr = np.asarray(given[name], dtype=float).reshape(n, -1)
            if arr.shape[1] != sl.stop - sl.start:
                raise ValueError(f"{label}.{kind}.{name}: expected {sl.stop - sl.start} value(s) per member, "
                                 f"got {arr.shape[1]}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{label}.{kind}.{name}: values must be finite")
            out[:n, offset + sl.start: offset + sl.stop] = arr
    layout = fam.layout("parameter")
    variance = values.variance or {}
    unknown = set(variance) - set(layout)
    if unknown:
        raise ValueError(f"{label}.variance: unknown name(s) {sorted(unknown)}; known: {sorted(layout)}")
    q = np.ones((n, ff.nmp))
    for name, sl in layout.items():
        if name not in variance:
            continue
        arr = np.asarray(variance[name], dtype=float).reshape(n, -1)
        if arr.shape[1] != sl.stop - sl.start:
            raise ValueError(f"{label}.variance.{name}: expected {sl.stop - sl.start} value(s) per member, "
                             f"got {arr.shape[1]}")
        if not np.all(np.isfinite(arr)) or np.any(arr < 0.0):
            raise ValueError(f"{label}.variance.{name}: values must be finite and non-negative")
        q[:, sl] = arr if q_scaling == "variance" else (arr > 0.0).astype(float)
    if values.weight is not None:
        weight = np.asarray(values.weight, dtype=float).reshape(-1)
        if weight.shape != (n,):
            raise ValueError(f"{label}.weight: expected one value per member ({n}), got shape {weight.shape}")
        if not np.all(np.isfinite(weight)) or np.any(weight < 0.0):
            raise ValueError(f"{label}.weight: values must be finite and non-negative")
        q *= weight[:, None]
    out[:n, 1 + ff.nmd + ff.nmp:] = q
    return out
