"""Fixed-step Runge-Kutta integration on tuples of floats (no numpy: hot path)."""
from __future__ import annotations

import math


def rk4_step(f, x, h):
    """One classical RK4 step of dx/dt = f(x) from the tuple x."""
    k1 = f(x)
    hh = 0.5 * h
    k2 = f(tuple([a + hh * b for a, b in zip(x, k1)]))
    k3 = f(tuple([a + hh * b for a, b in zip(x, k2)]))
    k4 = f(tuple([a + h * b for a, b in zip(x, k3)]))
    h6 = h / 6.0
    return tuple([a + h6 * (b1 + 2.0 * (b2 + b3) + b4)
                  for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)])


def substeps(dt: float, h_max: float) -> int:
    """How many equal substeps of at most h_max cover dt."""
    return max(1, math.ceil(dt / h_max - 1e-9))


def advance(f, x, dt: float, h_max: float):
    """Integrate dx/dt = f(x) over dt with equal RK4 substeps of at most h_max."""
    n = substeps(dt, h_max)
    h = dt / n
    for _ in range(n):
        x = rk4_step(f, x, h)
    return x
