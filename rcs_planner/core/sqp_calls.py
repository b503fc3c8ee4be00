"""Buffered calls of the SQP solver's CasADi functions, and their maps over intervals and members.

A :class:`_Call` evaluates a CasADi Function on preallocated numpy buffers (CasADi's zero-copy
function buffers), so an SQP iteration converts nothing. A :class:`_Family` keeps the maps of one
family's member functions by column count ((interval, member) pairs), so only the members that
exist are evaluated. :func:`qp_size` rounds the dense QPs' sizes to a grid so that their solvers
are reused.
"""

from __future__ import annotations

from collections import OrderedDict

import casadi as ca
import numpy as np


class _Call:
    """A CasADi Function evaluated on preallocated numpy buffers (no conversions).

    ``inputs[i]`` and ``outputs[i]`` are flat arrays of the nonzeros of input / output i,
    column-major; a mapped input of n rows and M columns is ``inputs[i].reshape(M, n)``.
    """

    def __init__(self, f: ca.Function) -> None:
        self.f = f
        self._buffer, self._run = f.buffer()
        self.inputs = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self.outputs = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        for i, arr in enumerate(self.inputs):
            self._buffer.set_arg(i, arr)
        for i, arr in enumerate(self.outputs):
            self._buffer.set_res(i, arr)
        #: inputs and outputs by name
        self.input = {f.name_in(i): arr for i, arr in enumerate(self.inputs)}
        self.output = {f.name_out(i): arr for i, arr in enumerate(self.outputs)}

    def __call__(self) -> None:
        self._run()
        if self._buffer.ret() != 0:
            raise RuntimeError(f"{self.f.name()}: evaluation failed")


def _matrix_out(flat: np.ndarray, m: int, rows: int, cols: int) -> np.ndarray:
    """A mapped dense (rows x cols) output of m columns as an (m, rows, cols) view."""
    return flat.reshape(m, cols, rows).transpose(0, 2, 1)


def qp_size(size: int, least: int) -> int:
    """``size`` rounded up to a grid of four sizes per octave, at least ``least`` (solver sizes)."""
    if size <= least:
        return least
    step = max(least // 4, 1 << max(int(size - 1).bit_length() - 3, 0))
    return -(-size // step) * step


class _Family:
    """The interval functions of one family's member, and their maps by member count."""

    #: maps kept per member slot (the least recently used beyond is dropped): enough for every
    #: member count of each kind, so that a churning count allocates nothing once each count has
    #: been seen, and the memory is bounded by the slots
    MAPS_PER_SLOT = 4

    def __init__(self, name: str, count: int, block: int, nmd: int, nmp: int, ng: int,
                 deriv: ca.Function, val: ca.Function, knot: ca.Function) -> None:
        self.name, self.count, self.block, self.nmd, self.nmp, self.ng = name, count, block, nmd, nmp, ng
        self.deriv, self.val, self.knot = deriv, val, knot
        self._maps: OrderedDict[tuple[str, int], _Call] = OrderedDict()

    def call(self, kind: str, columns: int) -> _Call:
        """The buffered map of ``kind`` (deriv, val, knot) over ``columns`` columns."""
        key = (kind, columns)
        call = self._maps.get(key)
        if call is None:
            call = self._maps[key] = _Call(getattr(self, kind).map(columns))
            while len(self._maps) > self.MAPS_PER_SLOT * self.count + 8:
                self._maps.popitem(last=False)
        self._maps.move_to_end(key)
        return call
