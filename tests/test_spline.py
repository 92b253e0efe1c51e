"""Tests of hypersonic.vehicle.spline: accuracy against first principles, exact
derivatives, smoothness, stored data up to date, speed."""
import math
import random
import time

import pytest
from hypothesis import given, settings, strategies as st

from hypersonic.vehicle import choking as C
from hypersonic.vehicle import spline as S
from hypersonic.vehicle import spline_fit
from hypersonic.params import DEG, ENVELOPE, TABLE

A_LO, A_HI = ENVELOPE["alpha"][:2]
Q_LO, Q_HI = ENVELOPE["qbar"][:2]
V_LO, V_HI = ENVELOPE["V"][:2]

alphas = st.floats(A_LO, A_HI)
qbars = st.floats(Q_LO, Q_HI)
speeds = st.floats(V_LO, V_HI)


def test_json_matches_parameter_table():
    for k, v in S.META["engine"].items():
        assert TABLE[k].value == v, f"{k} changed: rerun python -m hypersonic.vehicle.spline_fit fit"


def test_json_is_the_current_fit():
    fresh = spline_fit.fit()
    assert fresh["breaks"] == S.META["breaks"]
    worst = max(abs(x - y) for a, b in zip(fresh["cells"], S.META["cells"]) for x, y in zip(a, b))
    assert worst < 1e-12


def test_under_one_percent_at_random_points():
    rng = random.Random(2024)
    for _ in range(400):
        a, q, v = rng.uniform(A_LO, A_HI), rng.uniform(Q_LO, Q_HI), rng.uniform(V_LO, V_HI)
        ex = C.phi_ch_exact(a, q, v)
        assert abs(S.phi_ch(a, q, v) - ex) < 0.01 * ex


@settings(max_examples=150, deadline=None)
@given(alphas, qbars, speeds)
def test_under_one_percent_property(a, q, v):
    ex = C.phi_ch_exact(a, q, v)
    assert S.phi_ch(a, q, v) == pytest.approx(ex, rel=0.01)


def test_interpolates_grid_nodes():
    nodes = S.META["nodes"]
    for a in nodes["alpha"][::2]:
        for lq in nodes["lnqbar"][::4]:
            for v in nodes["V"][::3]:
                q = math.exp(lq)
                assert S.phi_ch(a, q, v) == pytest.approx(C.phi_ch_exact(a, q, v), rel=1e-12)


@settings(max_examples=200, deadline=None)
@given(alphas, qbars, speeds)
def test_gradient_is_derivative_of_spline(a, q, v):
    p, da, dq, dv = S.phi_ch_with_gradient(a, q, v)
    assert p == S.phi_ch(a, q, v)
    ha, hq, hv = 1e-6, 1e-4 * q, 1e-3
    fd = [(S.phi_ch(a + ha, q, v) - S.phi_ch(a - ha, q, v)) / (2 * ha),
          (S.phi_ch(a, q + hq, v) - S.phi_ch(a, q - hq, v)) / (2 * hq),
          (S.phi_ch(a, q, v + hv) - S.phi_ch(a, q, v - hv)) / (2 * hv)]
    for g, f, scale in zip((da, dq, dv), fd, (1.0, 1e-4, 1e-3)):
        assert g == pytest.approx(f, rel=1e-5, abs=1e-7 * scale)


def test_gradient_close_to_first_principles():
    a, q, v = 2 * DEG, 1800.0, 9000.0
    _, da, dq, dv = S.phi_ch_with_gradient(a, q, v)
    ex = C.phi_ch_exact
    fd_a = (ex(a + 0.1 * DEG, q, v) - ex(a - 0.1 * DEG, q, v)) / (0.2 * DEG)
    fd_v = (ex(a, q, v + 10) - ex(a, q, v - 10)) / 20
    assert da == pytest.approx(fd_a, rel=0.02)
    assert dv == pytest.approx(fd_v, rel=0.02)
    assert da < 0 < dv


def _c2_jump(f, b, eps=1e-4):
    """Jumps of value, first and second differences of f across b."""
    left = [f(b - k * eps) for k in (0.5, 1.5, 2.5)]
    right = [f(b + k * eps) for k in (0.5, 1.5, 2.5)]
    d1 = ((right[0] - left[0]) / eps, (right[1] - right[0]) / eps, (left[0] - left[1]) / eps)
    d2l = (left[0] - 2 * left[1] + left[2]) / eps ** 2
    d2r = (right[0] - 2 * right[1] + right[2]) / eps ** 2
    return d1, d2l, d2r


def test_c2_across_cell_breaks():
    q, v = 1800.0, 9000.0
    for b in S.META["breaks"]["alpha"][1:-1]:
        f = lambda x: S.phi_ch(x, q, v)  # noqa: E731
        (d_mid, d_r, d_l), d2l, d2r = _c2_jump(f, b)
        assert d2l == pytest.approx(d2r, rel=1e-2, abs=1e-3)
        assert d_mid == pytest.approx(0.5 * (d_r + d_l), rel=1e-3)
    for b in S.META["breaks"]["V"][1:-1]:
        g = lambda x: S.phi_ch_with_gradient(2 * DEG, q, x)[3]  # noqa: E731
        assert g(b - 1e-6) == pytest.approx(g(b + 1e-6), rel=1e-6)


def test_cubic_extension_outside_grid_is_continuous():
    a, q = 2 * DEG, 1800.0
    inside = S.phi_ch_with_gradient(a, q, V_HI)
    outside = S.phi_ch_with_gradient(a, q, V_HI + 1e-6)
    for x, y in zip(inside, outside):
        assert x == pytest.approx(y, rel=1e-6)
    # a short cubic extrapolation stays close to first principles
    assert S.phi_ch(a, q, V_HI + 200) == pytest.approx(C.phi_ch_exact(a, q, V_HI + 200), rel=0.02)


def test_trends_and_limits():
    q = 1800.0
    vs = [V_LO + 350 * i for i in range(11)]
    for a in (A_LO, 0.0, 2 * DEG, A_HI):
        vals = [S.phi_ch(a, q, v) for v in vs]
        assert all(x < y for x, y in zip(vals, vals[1:]))
    for v in (V_LO, 9000.0, V_HI):
        vals = [S.phi_ch(k * DEG, q, v) for k in range(-5, 6)]
        assert all(x > y for x, y in zip(vals, vals[1:]))
    assert 0.45 <= S.phi_ch(2 * DEG, q, 9000.0) <= 0.6


def test_cost_per_call():
    f, n = S.phi_ch_with_gradient, 20000
    t = time.perf_counter()
    for i in range(n):
        f(0.03, 1800.0, 9000.0 + 0.05 * i)
    per_call = (time.perf_counter() - t) / n
    assert per_call < 30e-6


@settings(max_examples=300, deadline=None)
@given(alpha=st.floats(-0.1, 0.2), qbar=st.floats(300.0, 3000.0), V=st.floats(6000.0, 12000.0))
def test_value_only_evaluation_equals_the_gradient_one(alpha, qbar, V):
    """phi_ch (the plant's, value only) is phi_ch_with_gradient's value to the last bit."""
    from hypersonic.vehicle.spline import phi_ch_with_gradient
    assert S.phi_ch(alpha, qbar, V) == phi_ch_with_gradient(alpha, qbar, V)[0]
