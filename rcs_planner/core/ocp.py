"""Declarative optimal control problem with uncertain parameters.

A problem is built in the style of rockit: declare states, controls, uncertain
parameters and data (values supplied at solve time), then dynamics, costs and
constraints as CasADi expressions of those symbols::

    ocp = OptimalControlProblem(final_time=FreeTime(guess=10.0))
    x = ocp.state("x")
    u = ocp.control("u", lb=-1, ub=1)
    k = ocp.parameter("k", nominal=0.5, variance=0.01)
    x0 = ocp.data("x0")
    ocp.set_der(x, -k * x + u)
    ocp.set_initial(x, x0)
    ocp.add_terminal_cost(ocp.T)
    ocp.add_terminal_constraint(x - 1.0)
    ocp.add_path_constraint(x - 2.0)   # g(x, p, t) <= 0

Symbols are scalar or column-vector ``casadi.SX``. ``ocp.t`` is time (from 0 at the
start of the plan) and ``ocp.T`` the final time, fixed or free.

A :class:`Family` declares many identical path constraints with their own data and
uncertain parameters, one *member* per slot (obstacles, other agents)::

    obstacle = ocp.family("obstacle", count=20)
    centre = obstacle.data("position", 2)
    velocity = obstacle.parameter("velocity", 2)
    obstacle.add_path_constraint(1.0 - ca.norm_2(ca.vertcat(x, y) - centre - velocity * ocp.t))

The problem is built once for ``count`` members; each solve gives the values of the
members that exist, and the others are inactive: no constraint and no penalty. Member
parameters may enter only the path constraints of their family (not the dynamics), so
their sensitivity is the direct one, S_g = dg/dp.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import casadi as ca
import numpy as np

from rcs_planner.core.families import Family, FamilyFunctions, MemberValues, member_block, relevance_weight_rows
from rcs_planner.core.symbols import Variable, as_column, as_scalar, as_vector

#: the public names, some defined in :mod:`rcs_planner.core.families` and :mod:`rcs_planner.core.symbols`
__all__ = [
    "Family",
    "FamilyFunctions",
    "FreeTime",
    "MemberValues",
    "OptimalControlProblem",
    "ProblemFunctions",
    "Variable",
    "member_block",
]


@dataclass(frozen=True)
class FreeTime:
    """A free final time: a decision variable with an initial guess and bounds."""

    guess: float
    lower: float = 1e-3
    upper: float = 1e4

    def __post_init__(self) -> None:
        for key in ("guess", "lower", "upper"):
            value = getattr(self, key)
            if not math.isfinite(value):
                raise ValueError(f"final_time.{key} must be finite, got {value}")
        if not 0.0 < self.lower <= self.guess <= self.upper:
            raise ValueError(
                "final_time: need 0 < lower <= guess <= upper, got "
                f"lower={self.lower}, guess={self.guess}, upper={self.upper}"
            )


class OptimalControlProblem:
    """An optimal control problem min phi(x(T), T) + int L dt with path constraints g <= 0.

    The uncertain parameters p enter the dynamics f(x, u, p, t) and the constraints
    g(x, p, t); they are evaluated at their nominal values p0, and the solver adds the
    sensitivity penalty of :mod:`rcs_planner.core.sensitivity`.
    """

    def __init__(self, final_time: float | FreeTime, name: str = "ocp") -> None:
        if isinstance(final_time, FreeTime):
            self.final_time: float | FreeTime = final_time
        else:
            try:
                value = float(final_time)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"final_time: expected a number or FreeTime, got {final_time!r}") from exc
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"final_time: must be a positive finite number, got {final_time!r}")
            self.final_time = value
        self.name = name
        self.variables: dict[str, Variable] = {}
        self.t = ca.SX.sym("t")
        self.T = ca.SX.sym("T")
        self._der: dict[str, ca.SX] = {}
        self._initial: dict[str, ca.SX] = {}
        self._running: list[ca.SX] = []
        self._terminal: list[ca.SX] = []
        self._terminal_eq: list[ca.SX] = []
        self._path: list[ca.SX] = []
        self._path_names: list[str] = []
        self._path_weights: list[ca.SX] = []
        self._path_scales: list[ca.SX] = []
        self.families: dict[str, Family] = {}

    # ----------------------------------------------------------------- declarations
    def _declare(self, kind: str, name: str, size: int) -> ca.SX:
        if not isinstance(name, str) or not name.isidentifier():
            raise ValueError(f"{kind} name must be an identifier, got {name!r}")
        if name in self.variables or name in ("t", "T"):
            raise ValueError(f"{kind} {name!r}: the name is already used")
        if not isinstance(size, int) or size < 1:
            raise ValueError(f"{kind} {name!r}: size must be a positive integer, got {size!r}")
        sym = ca.SX.sym(name, size)
        self.variables[name] = Variable(kind, name, sym)
        return sym

    def state(self, name: str, size: int = 1, lb=-np.inf, ub=np.inf) -> ca.SX:
        """Declare a state with optional bounds; returns its symbol."""
        sym = self._declare("state", name, size)
        self.set_bounds(name, lb, ub)
        return sym

    def control(self, name: str, size: int = 1, lb=-np.inf, ub=np.inf) -> ca.SX:
        """Declare a piecewise-constant control with optional bounds; returns its symbol."""
        sym = self._declare("control", name, size)
        self.set_bounds(name, lb, ub)
        return sym

    def parameter(self, name: str, nominal, variance=None, size: int | None = None) -> ca.SX:
        """Declare an uncertain parameter with nominal value (and optional variance)."""
        nominal_arr = np.atleast_1d(np.asarray(nominal, dtype=float))
        size = int(nominal_arr.size) if size is None else size
        sym = self._declare("parameter", name, size)
        var = self.variables[name]
        var.nominal = as_vector(nominal, size, f"parameter {name}.nominal")
        if not np.all(np.isfinite(var.nominal)):
            raise ValueError(f"parameter {name}.nominal must be finite")
        if variance is not None:
            var.variance = as_vector(variance, size, f"parameter {name}.variance")
            if np.any(var.variance < 0) or not np.all(np.isfinite(var.variance)):
                raise ValueError(f"parameter {name}.variance must be finite and non-negative")
        return sym

    def data(self, name: str, size: int = 1, default=None) -> ca.SX:
        """Declare data: a known value given at solve time (initial state, goal, ...)."""
        sym = self._declare("data", name, size)
        if default is not None:
            self.variables[name].default = as_vector(default, size, f"data {name}.default")
        return sym

    def family(self, name: str, count: int) -> Family:
        """Declare a family of ``count`` identical path-constraint members (see :class:`Family`)."""
        if not isinstance(name, str) or not name.isidentifier():
            raise ValueError(f"family name must be an identifier, got {name!r}")
        if name in self.families or name in self.variables:
            raise ValueError(f"family {name!r}: the name is already used")
        if isinstance(count, bool) or not isinstance(count, int) or count < 0:
            raise ValueError(f"family {name!r}: count must be an integer >= 0, got {count!r}")
        fam = Family(name, count)
        self.families[name] = fam
        return fam

    def set_bounds(self, name: str, lb=-np.inf, ub=np.inf) -> None:
        """Set the bounds of a declared state or control by name."""
        var = self._lookup(name, ("state", "control"), "set_bounds")
        lb_arr = as_vector(lb, var.size, f"{var.kind} {name}.lb")
        ub_arr = as_vector(ub, var.size, f"{var.kind} {name}.ub")
        if np.any(lb_arr > ub_arr):
            raise ValueError(f"{var.kind} {name}: lower bound exceeds upper bound")
        var.lb, var.ub = lb_arr, ub_arr

    def _lookup(self, name: str, kinds: Sequence[str], where: str) -> Variable:
        var = self.variables.get(name)
        if var is None or var.kind not in kinds:
            known = [n for n, v in self.variables.items() if v.kind in kinds]
            raise ValueError(f"{where}: unknown {'/'.join(kinds)} {name!r}; known: {known}")
        return var

    def _name_of(self, sym, kinds: Sequence[str], where: str) -> str:
        if isinstance(sym, str):
            return self._lookup(sym, kinds, where).name
        for var in self.variables.values():
            if var.kind in kinds and isinstance(sym, ca.SX) and ca.is_equal(var.sym, sym):
                return var.name
        raise ValueError(f"{where}: the first argument is not a declared {'/'.join(kinds)} symbol")

    # ------------------------------------------------------------------- equations
    def set_der(self, state, expr) -> None:
        """Set the time derivative of a state (symbol or name)."""
        name = self._name_of(state, ("state",), "set_der")
        der = as_column(expr, f"set_der({name})")
        if der.numel() != self.variables[name].size:
            raise ValueError(
                f"set_der({name}): derivative has {der.numel()} entries, the state has "
                f"{self.variables[name].size}"
            )
        self._der[name] = der

    def set_dynamics(self, f: ca.Function | Callable) -> None:
        """Set all derivatives at once from f(x, u, p, t) -> xdot (a CasADi Function or callable).

        x, u and p are the stacked states, controls and uncertain parameters in
        declaration order.
        """
        args = (self.x, self.u, self.p, self.t)
        if isinstance(f, ca.Function):
            if f.n_in() != 4 or f.n_out() != 1:
                raise ValueError(
                    f"set_dynamics: the Function must map (x, u, p, t) to xdot, it has "
                    f"{f.n_in()} inputs and {f.n_out()} outputs"
                )
            for i, (arg, label) in enumerate(zip(args, ("x", "u", "p", "t"))):
                if f.size1_in(i) * f.size2_in(i) != arg.numel():
                    raise ValueError(
                        f"set_dynamics: input {label} has {f.size1_in(i) * f.size2_in(i)} "
                        f"entries, the problem has {arg.numel()}"
                    )
            xdot = f(*args)
        else:
            xdot = f(*args)
        xdot = as_column(xdot, "set_dynamics")
        if xdot.numel() != self.x.numel():
            raise ValueError(
                f"set_dynamics: xdot has {xdot.numel()} entries, the problem has {self.x.numel()} states"
            )
        offset = 0
        for var in self._of_kind("state"):
            self._der[var.name] = xdot[offset : offset + var.size]
            offset += var.size

    def set_initial(self, state, expr) -> None:
        """Fix the initial value of a state: a number or an expression of data."""
        name = self._name_of(state, ("state",), "set_initial")
        value = as_column(expr, f"set_initial({name})")
        if value.numel() != self.variables[name].size:
            raise ValueError(
                f"set_initial({name}): {value.numel()} value(s) for a state of size "
                f"{self.variables[name].size}"
            )
        self._initial[name] = value

    def add_running_cost(self, expr) -> None:
        """Add a running cost L(x, u, p, t) to the integral term."""
        self._running.append(as_scalar(expr, "add_running_cost"))

    def add_terminal_cost(self, expr) -> None:
        """Add a terminal cost phi(x(T), T); state symbols stand for their final values."""
        self._terminal.append(as_scalar(expr, "add_terminal_cost"))

    def add_terminal_constraint(self, expr) -> None:
        """Add terminal equalities psi(x(T), T) = 0."""
        self._terminal_eq.append(as_column(expr, "add_terminal_constraint"))

    def add_path_constraint(self, expr, name: str = "", relevance_weight=None, relevance_scale=None) -> None:
        """Add path inequalities g(x, p, t) <= 0 that hold for all t in [0, T].

        ``relevance_weight`` w and ``relevance_scale`` s (expressions of x, p, d and t, one row or
        one per row of ``expr``; default 1; s > 0) shape each row's relevance in the penalty:
        S_r = diag(w rho(g / s)) S_g.
        """
        label = f"add_path_constraint({name})" if name else "add_path_constraint"
        g = as_column(expr, label)
        self._path_weights.append(relevance_weight_rows(relevance_weight, g.numel(), label))
        self._path_scales.append(relevance_weight_rows(relevance_scale, g.numel(), label, "relevance_scale"))
        self._path.append(g)
        self._path_names.extend(
            [name or f"g{len(self._path_names) + i}" for i in range(g.numel())]
            if g.numel() == 1
            else [f"{name or 'g'}[{i}]" for i in range(g.numel())]
        )

    # ------------------------------------------------------------------ accessors
    def _of_kind(self, kind: str) -> list[Variable]:
        return [v for v in self.variables.values() if v.kind == kind]

    def _stack(self, kind: str) -> ca.SX:
        syms = [v.sym for v in self._of_kind(kind)]
        return ca.vertcat(*syms) if syms else ca.SX(0, 1)

    @property
    def x(self) -> ca.SX:
        """Stacked states."""
        return self._stack("state")

    @property
    def u(self) -> ca.SX:
        """Stacked controls."""
        return self._stack("control")

    @property
    def p(self) -> ca.SX:
        """Stacked uncertain parameters."""
        return self._stack("parameter")

    @property
    def d(self) -> ca.SX:
        """Stacked data."""
        return self._stack("data")

    def names(self, kind: str) -> list[str]:
        """Names of the declared symbols of one kind, in order."""
        return [v.name for v in self._of_kind(kind)]

    def layout(self, kind: str) -> dict[str, slice]:
        """Slices of each named symbol inside the stacked vector of its kind."""
        out, offset = {}, 0
        for v in self._of_kind(kind):
            out[v.name] = slice(offset, offset + v.size)
            offset += v.size
        return out

    def bounds(self, kind: str) -> tuple[np.ndarray, np.ndarray]:
        """Stacked lower and upper bounds of the states or controls."""
        vs = self._of_kind(kind)
        if not vs:
            return np.zeros(0), np.zeros(0)
        return np.concatenate([v.lb for v in vs]), np.concatenate([v.ub for v in vs])

    def nominal(self) -> np.ndarray:
        """Stacked nominal parameter values p0."""
        vs = self._of_kind("parameter")
        return np.concatenate([v.nominal for v in vs]) if vs else np.zeros(0)

    def variance(self) -> np.ndarray | None:
        """Stacked parameter variances, or None if any parameter has none."""
        vs = self._of_kind("parameter")
        if not vs or any(v.variance is None for v in vs):
            return None
        return np.concatenate([v.variance for v in vs])

    @property
    def path_names(self) -> list[str]:
        """One name per scalar path constraint."""
        return list(self._path_names)

    # ------------------------------------------------------------------ validation
    def finalize(self) -> "ProblemFunctions":
        """Check the description and return its CasADi functions; raises ValueError naming the field."""
        states = self._of_kind("state")
        if not states:
            raise ValueError("states: the problem has no state")
        for v in states:
            if v.name not in self._der:
                raise ValueError(f"set_der: state {v.name!r} has no derivative")
            if v.name not in self._initial:
                raise ValueError(f"set_initial: state {v.name!r} has no initial value")
        x, u, p, d, t, T = self.x, self.u, self.p, self.d, self.t, self.T
        f = ca.vertcat(*[self._der[v.name] for v in states])
        x0 = ca.vertcat(*[self._initial[v.name] for v in states])
        running = sum(self._running, ca.SX(0))
        terminal = sum(self._terminal, ca.SX(0))
        psi = ca.vertcat(*self._terminal_eq) if self._terminal_eq else ca.SX(0, 1)
        g = ca.vertcat(*self._path) if self._path else ca.SX(0, 1)
        w = ca.vertcat(*self._path_weights) if self._path else ca.SX(0, 1)
        s = ca.vertcat(*self._path_scales) if self._path else ca.SX(0, 1)
        allowed = {
            "dynamics": [x, u, p, d, t],
            "initial value": [d],
            "running cost": [x, u, p, d, t],
            "terminal cost": [x, d, T],
            "terminal constraint": [x, d, T],
            "path constraint": [x, p, d, t],
            "relevance weight": [x, p, d, t],
            "relevance scale": [x, p, d, t],
        }
        exprs = {
            "dynamics": f,
            "initial value": x0,
            "running cost": running,
            "terminal cost": terminal,
            "terminal constraint": psi,
            "path constraint": g,
            "relevance weight": w,
            "relevance scale": s,
        }
        for label, expr in exprs.items():
            _check_depends(expr, allowed[label], label, self)
        families = []
        for fam in self.families.values():
            md, mp = fam.stack("data"), fam.stack("parameter")
            gf = ca.vertcat(*fam.path) if fam.path else ca.SX(0, 1)
            wf = ca.vertcat(*fam.relevance_weights) if fam.path else ca.SX(0, 1)
            sf = ca.vertcat(*fam.relevance_scales) if fam.path else ca.SX(0, 1)
            _check_depends(gf, [x, p, d, t, md, mp], f"family {fam.name} path constraint", self)
            _check_depends(wf, [x, p, d, t, md, mp], f"family {fam.name} relevance weight", self)
            _check_depends(sf, [x, p, d, t, md, mp], f"family {fam.name} relevance scale", self)
            families.append(FamilyFunctions(
                name=fam.name,
                count=fam.count,
                g=ca.Function(f"g_{fam.name}", [x, p, t, d, md, mp], [gf], ["x", "p", "t", "d", "md", "mp"], ["g"]),
                nmd=md.numel(),
                nmp=mp.numel(),
                ng=gf.numel(),
                family=fam,
                w=_weight_function(f"w_{fam.name}", wf, [x, p, t, d, md, mp], ["x", "p", "t", "d", "md", "mp"]),
                s=_weight_function(f"s_{fam.name}", sf, [x, p, t, d, md, mp], ["x", "p", "t", "d", "md", "mp"], "s"),
            ))
        return ProblemFunctions(
            f=ca.Function("f", [x, u, p, t, d], [f], ["x", "u", "p", "t", "d"], ["xdot"]),
            x0=ca.Function("x0", [d], [x0], ["d"], ["x0"]),
            L=ca.Function("L", [x, u, p, t, d], [running], ["x", "u", "p", "t", "d"], ["L"]),
            phi=ca.Function("phi", [x, T, d], [terminal], ["xf", "T", "d"], ["phi"]),
            psi=ca.Function("psi", [x, T, d], [psi], ["xf", "T", "d"], ["psi"]),
            g=ca.Function("g", [x, p, t, d], [g], ["x", "p", "t", "d"], ["g"]),
            nx=x.numel(),
            nu=u.numel(),
            np_=p.numel(),
            nd=d.numel(),
            ng=g.numel(),
            families=families,
            w=_weight_function("w", w, [x, p, t, d], ["x", "p", "t", "d"]),
            s=_weight_function("s", s, [x, p, t, d], ["x", "p", "t", "d"], "s"),
        )

    def data_vector(self, values: dict | None) -> np.ndarray:
        """Stack data values given by name, using defaults; raises ValueError on unknown or missing names."""
        def default(v: Variable) -> np.ndarray:
            if v.default is None:
                raise ValueError(f"data {v.name}: no value given and no default")
            return v.default

        return self._stack_values("data", values, "", default, "data: unknown name(s)")

    def parameter_vector(self, values: dict | None, attribute: str) -> np.ndarray:
        """Stack nominal values or variances (``attribute``), overriding entries given by name."""
        def default(v: Variable) -> np.ndarray:
            base = getattr(v, attribute)
            return np.ones(v.size) if base is None else base

        return self._stack_values("parameter", values, f".{attribute}", default,
                                  f"{attribute}: unknown parameter name(s)", non_negative=attribute == "variance")

    def _stack_values(self, kind: str, values: dict | None, suffix: str, default, unknown: str,
                      non_negative: bool = False) -> np.ndarray:
        values = dict(values or {})
        out = []
        for v in self._of_kind(kind):
            if v.name not in values:
                out.append(default(v))
                continue
            label = f"{kind} {v.name}{suffix}"
            arr = as_vector(values.pop(v.name), v.size, label, broadcast=False)
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{label}: values must be finite")
            if non_negative and np.any(arr < 0):
                raise ValueError(f"{label} must be non-negative")
            out.append(arr)
        if values:
            raise ValueError(f"{unknown} {sorted(values)}; known: {self.names(kind)}")
        return np.concatenate(out) if out else np.zeros(0)


def _check_depends(expr: ca.SX, allowed: list[ca.SX], label: str, ocp: OptimalControlProblem) -> None:
    """Raise ValueError if ``expr`` uses a symbol outside ``allowed``."""
    check = ca.Function("check", allowed, [expr], {"allow_free": True})
    if not check.has_free():
        return
    free = [str(s) for s in check.free_sx()]
    known = set(ocp.variables) | {"t", "T"}
    declared = [n for n in free if n.split("_")[0] in known or n in known]
    if declared:
        raise ValueError(f"{label}: may not depend on {declared}")
    raise ValueError(f"{label}: depends on undeclared symbol(s) {free}")


@dataclass
class ProblemFunctions:
    """The checked problem as CasADi Functions of stacked vectors."""

    f: ca.Function
    x0: ca.Function
    L: ca.Function
    phi: ca.Function
    psi: ca.Function
    g: ca.Function
    nx: int
    nu: int
    np_: int
    nd: int
    ng: int
    families: list["FamilyFunctions"] = field(default_factory=list)
    extra: dict = field(default_factory=dict)
    #: w(x, p, t, d): the relevance weight of each row of g (None: all 1)
    w: ca.Function | None = None
    #: s(x, p, t, d): the relevance scale of each row of g (None: all 1)
    s: ca.Function | None = None


def _weight_function(name: str, w: ca.SX, inputs: list, names: list[str], out: str = "w") -> ca.Function | None:
    """The relevance weights (or scales) ``w`` as a Function of ``inputs``; None when every row is the
    constant 1."""
    if w.numel() == 0 or (w.is_constant() and np.all(np.asarray(ca.DM(w)) == 1.0)):
        return None
    return ca.Function(name, inputs, [w], names, [out])
