"""Smooth (C2) tensor-product cubic spline of the thermal-choking limit.

Phi_ch(alpha, qbar, V) is fitted (at generation time, with scipy) to the
first-principles values of ``hypersonic.vehicle.choking`` on a grid over the seed's
Table I ranges, in the coordinates (alpha [rad], ln qbar [ln psf], V [ft/s]):
ln qbar because the altitude, hence the temperature, is linear in it. The fit
is the cubic B-spline interpolant with not-a-knot ends along each axis.

For speed the JSON (hypersonic/data/phi_ch_spline.json) stores each grid
cell's spline piece in power form: 64 coefficients a[s1][s2][s3] of
u^s1 v^s2 w^s3, with u, v, w the cell's local coordinates scaled to [0, 1],
all cells' coefficients as one base64 text of little-endian float64 values
(decode_cells: exact, and 27% smaller than decimal text once deflated, which
each FMU and each climb's SSP carries). The evaluator is pure Python floats
(no numpy per call); its gradient is the exact derivative of the spline
(chain rule through ln qbar included).

Outside the grid each coordinate uses its end cell's cubic piece, extended:
the value and its derivatives stay continuous, but the extension is a cubic
extrapolation, not first principles; keep queries inside Table I.

Regenerate with ``python -m hypersonic.vehicle.spline_fit fit``.
"""
from __future__ import annotations

import array
import base64
import json
import math
import sys
from bisect import bisect_right
from pathlib import Path

DATA = Path(__file__).resolve().parents[1] / "data" / "phi_ch_spline.json"   # hypersonic/data


def data_path(engine: str = "seed") -> Path:
    """The JSON of the named engine variant (params.ENGINES): the seed's is DATA,
    another's phi_ch_spline_<engine>.json beside it."""
    return DATA if engine == "seed" else DATA.with_name(f"phi_ch_spline_{engine}.json")

# Grid (chosen): node counts per axis. 17 nodes in ln qbar because the USSA 1976
# lapse-rate change at 32 km (a kink in T(h)) crosses the (qbar, V) box. The fit
# records its accuracy against first principles over Table I in the JSON
# (max_rel_error_2000_random, write_json); docs/guidance.md, section 2, quotes it.
N_ALPHA, N_QBAR, N_V = 7, 17, 11


# --- evaluator (pure Python) ----------------------------------------------------
CELL_SIZE = 64  # coefficients per cell


def encode_cells(cells) -> str:
    """The cells' coefficients (64 floats each) as base64 of little-endian float64."""
    values = array.array("d", (float(v) for cell in cells for v in cell))
    if sys.byteorder == "big":
        values.byteswap()
    return base64.b64encode(values.tobytes()).decode("ascii")


def decode_cells(text: str) -> list[list[float]]:
    """encode_cells' inverse: a list of 64 floats per cell (the same bits)."""
    values = array.array("d")
    values.frombytes(base64.b64decode(text, validate=True))
    if sys.byteorder == "big":
        values.byteswap()
    if len(values) % CELL_SIZE:
        raise ValueError(f"spline cells: {len(values)} coefficients, not a multiple of "
                         f"{CELL_SIZE}")
    flat = values.tolist()
    return [flat[i:i + CELL_SIZE] for i in range(0, len(flat), CELL_SIZE)]


def _load(path: Path = DATA):
    d = json.loads(path.read_text())
    d["cells"] = decode_cells(d["cells"])
    breaks = [d["breaks"][k] for k in ("alpha", "lnqbar", "V")]
    cells = []
    for a in d["cells"]:  # a[s1*16 + s2*4 + s3], descending s1, s2 for Horner
        cells.append(tuple(tuple(tuple(a[16 * s1 + 4 * s2: 16 * s1 + 4 * s2 + 4])
                                 for s2 in (3, 2, 1, 0)) for s1 in (3, 2, 1, 0)))
    return d, breaks, cells


def _reload(path: Path = DATA) -> None:
    global META, _BA, _BQ, _BV, _CELLS, _NQ, _NV
    META, (_BA, _BQ, _BV), _CELLS = _load(path)
    _NQ, _NV = len(_BQ) - 1, len(_BV) - 1
    _ENGINES.clear()  # functions() binds the tables anew


META, _BA, _BQ, _BV, _CELLS, _NQ, _NV = None, [], [], [], [], 0, 0
_ENGINES: dict = {}  # (engine, compiled) -> (phi_ch, phi_ch_with_gradient): functions()
if DATA.exists():
    _reload()


def _locate(b: list[float], x: float):
    """Cell index (clamped to the end cells), local coordinate, cell width."""
    i = bisect_right(b, x) - 1
    last = len(b) - 2
    if i < 0:
        i = 0
    elif i > last:
        i = last
    h = b[i + 1] - b[i]
    return i, (x - b[i]) / h, h


def _with_gradient(alpha, qbar, V, ba, bq, bv, cells, nq, nv):
    lq = math.log(qbar)
    i, u, ha = _locate(ba, alpha)
    j, v, hq = _locate(bq, lq)
    k, w, hv = _locate(bv, V)
    p = pu = pv = pw = 0.0
    for row in cells[(i * nq + j) * nv + k]:      # s1 = 3, 2, 1, 0
        g = gv = gw = 0.0
        for c0, c1, c2, c3 in row:                   # s2 = 3, 2, 1, 0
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


def _value(alpha, qbar, V, ba, bq, bv, cells, nq, nv):
    i, u, _ = _locate(ba, alpha)
    j, v, _ = _locate(bq, math.log(qbar))
    k, w, _ = _locate(bv, V)
    p = 0.0
    for row in cells[(i * nq + j) * nv + k]:      # s1 = 3, 2, 1, 0
        g = 0.0
        for c0, c1, c2, c3 in row:                   # s2 = 3, 2, 1, 0
            g = g * v + (c0 + w * (c1 + w * (c2 + w * c3)))
        p = p * u + g
    return p


def phi_ch_with_gradient(alpha: float, qbar: float, V: float):
    """(Phi_ch, dPhi_ch/dalpha [1/rad], dPhi_ch/dqbar [1/psf], dPhi_ch/dV [s/ft])."""
    return _with_gradient(alpha, qbar, V, _BA, _BQ, _BV, _CELLS, _NQ, _NV)


def phi_ch(alpha: float, qbar: float, V: float) -> float:
    """Spline value of the choking limit at alpha [rad], qbar [psf], V [ft/s]
    (the value of phi_ch_with_gradient, with the same operations, without the gradient)."""
    return _value(alpha, qbar, V, _BA, _BQ, _BV, _CELLS, _NQ, _NV)


# --- other engine variants (params.ENGINES) ------------------------------------------
class EngineSpline:
    """phi_ch / phi_ch_with_gradient of one engine variant's JSON (data_path):
    the module functions' operations on that variant's cells."""

    __slots__ = ("engine", "meta", "_ba", "_bq", "_bv", "_cells", "_nq", "_nv")

    def __init__(self, engine: str):
        path = data_path(engine)
        if not path.exists():
            raise FileNotFoundError(f"no choking spline for engine {engine!r} ({path}); "
                                    f"generate it: python -m hypersonic.vehicle.spline_fit fit "
                                    f"--engine {engine}")
        self.engine = engine
        self.meta, (self._ba, self._bq, self._bv), self._cells = _load(path)
        self._nq, self._nv = len(self._bq) - 1, len(self._bv) - 1

    def phi_ch_with_gradient(self, alpha: float, qbar: float, V: float):
        return _with_gradient(alpha, qbar, V, self._ba, self._bq, self._bv, self._cells,
                              self._nq, self._nv)

    def phi_ch(self, alpha: float, qbar: float, V: float) -> float:
        return _value(alpha, qbar, V, self._ba, self._bq, self._bv, self._cells,
                      self._nq, self._nv)


def functions(engine: str = "seed", compiled: bool = True):
    """(phi_ch, phi_ch_with_gradient) of the named engine variant: the compiled
    evaluators (spline_kernel) bound to its table where they compiled, else (or
    with compiled=False, which imports no numba) the readable ones (for the seed,
    the module functions). Both run the same operations, to the last bit."""
    key = (engine, compiled)
    if key not in _ENGINES:
        _ENGINES[key] = (compiled and _compiled(engine)) or (
            (phi_ch, phi_ch_with_gradient) if engine == "seed" else
            (lambda e: (e.phi_ch, e.phi_ch_with_gradient))(EngineSpline(engine)))
    return _ENGINES[key]


def _compiled(engine: str):
    """(phi_ch, phi_ch_with_gradient) of spline_kernel on the engine's table, or None
    when the kernels run as Python (the readable evaluators are faster then)."""
    from .. import compiled
    from . import spline_kernel as k

    if not compiled.load(k):
        return None
    import numpy as np

    if engine == "seed":
        ba, bq, bv, cells = _BA, _BQ, _BV, _CELLS
    else:
        e = EngineSpline(engine)
        ba, bq, bv, cells = e._ba, e._bq, e._bv, e._cells
    ba, bq, bv = (np.array(b, dtype=np.float64) for b in (ba, bq, bv))
    flat = np.array(k.flat_cells(cells), dtype=np.float64)
    nq, nv = len(bq) - 1, len(bv) - 1
    value, with_gradient = k.value, k.with_gradient

    def compiled_phi_ch(alpha: float, qbar: float, V: float) -> float:
        return value(alpha, qbar, V, ba, bq, bv, flat, nq, nv)

    def compiled_phi_ch_with_gradient(alpha: float, qbar: float, V: float):
        return with_gradient(alpha, qbar, V, ba, bq, bv, flat, nq, nv)

    return compiled_phi_ch, compiled_phi_ch_with_gradient
