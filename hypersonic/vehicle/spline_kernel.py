"""The choking spline's evaluators as compiled kernels (hypersonic.compiled).

spline.py's `_value` and `_with_gradient` with the cells in one flat float
array (`flat_cells`: 64 coefficients a cell, in the order the readable
evaluator walks them: s1 = 3..0, s2 = 3..0, then c0..c3) and the breaks as
arrays; the cell is found by the bisection bisect.bisect_right does. The
operations are those of the readable evaluator in the same order, so the two
agree bit for bit (tests/test_kernels.py); spline.functions serves these where
they compiled.
"""
from __future__ import annotations

import math

from ..compiled import kernel


@kernel("Tuple((int64, float64, float64))(float64[::1], float64)")
def locate(b, x):
    """(cell index, local coordinate, cell width): spline._locate (bisect_right,
    clamped to the end cells)."""
    lo, hi = 0, len(b)
    while lo < hi:
        mid = (lo + hi) // 2
        if x < b[mid]:
            hi = mid
        else:
            lo = mid + 1
    i = lo - 1
    last = len(b) - 2
    if i < 0:
        i = 0
    elif i > last:
        i = last
    h = b[i + 1] - b[i]
    return i, (x - b[i]) / h, h


@kernel("UniTuple(float64, 4)(float64, float64, float64, float64[::1], float64[::1],"
        " float64[::1], float64[::1], int64, int64)")
def with_gradient(alpha, qbar, V, ba, bq, bv, cells, nq, nv):
    """spline._with_gradient: (Phi_ch, d/dalpha, d/dqbar, d/dV)."""
    lq = math.log(qbar)
    i, u, ha = locate(ba, alpha)
    j, v, hq = locate(bq, lq)
    k, w, hv = locate(bv, V)
    base = ((i * nq + j) * nv + k) * 64
    p = pu = pv = pw = 0.0
    for s1 in range(4):                              # s1 = 3, 2, 1, 0
        g = gv = gw = 0.0
        for s2 in range(4):                          # s2 = 3, 2, 1, 0
            at = base + 16 * s1 + 4 * s2
            c0, c1, c2, c3 = cells[at], cells[at + 1], cells[at + 2], cells[at + 3]
            e = c0 + w * (c1 + w * (c2 + w * c3))
            ew = c1 + w * (2.0 * c2 + 3.0 * w * c3)
            gv = gv * v + g
            g = g * v + e
            gw = gw * v + ew
        pu = pu * u + p
        p = p * u + g
        pv = pv * u + gv
        pw = pw * u + gw
    return p, pu / ha, pv / (hq * qbar), pw / hv


@kernel("float64(float64, float64, float64, float64[::1], float64[::1], float64[::1],"
        " float64[::1], int64, int64)")
def value(alpha, qbar, V, ba, bq, bv, cells, nq, nv):
    """spline._value: Phi_ch alone, with the same operations."""
    i, u, _ = locate(ba, alpha)
    j, v, _ = locate(bq, math.log(qbar))
    k, w, _ = locate(bv, V)
    base = ((i * nq + j) * nv + k) * 64
    p = 0.0
    for s1 in range(4):
        g = 0.0
        for s2 in range(4):
            at = base + 16 * s1 + 4 * s2
            g = g * v + (cells[at] + w * (cells[at + 1] + w * (cells[at + 2] + w * cells[at + 3])))
        p = p * u + g
    return p


def flat_cells(cells):
    """spline's nested cells (cell, s1, s2, c) as one flat list, in walking order."""
    return [c for cell in cells for row in cell for quad in row for c in quad]

