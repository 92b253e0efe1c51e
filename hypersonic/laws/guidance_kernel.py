"""The guidance's backward-Euler root for kappa as a compiled kernel (hypersonic.compiled).

`kappa_root` is the safeguarded Newton iteration of guidance.kappa_backward_euler
(whose docstring says what it solves), on floats only: Phi's value phi_n and
slope d in kappa, Phi_ch, and the law's constants. Its Python source runs
where numba does not, with the same results bit for bit (tests/test_kernels.py).
An empty barrier domain returns NaN; the caller names the error.
"""
from __future__ import annotations

from ..compiled import kernel


@kernel("float64(float64, float64, float64, float64, float64, float64, float64, float64,"
        " float64, float64, int64)")
def kappa_root(kappa_n, h, rho, d, ch, phi_n, eps1, kappa_star, phi_0, tol, max_iter):
    """k solving k = kappa_n + h kappa_dot(k), Phi(k) = phi_n + d (k - kappa_n)."""
    # F divided by h eps1, so that h = inf (inv_he = 0) is the slow manifold itself
    inv_he = 1.0 / (h * eps1)
    if rho <= 0.0 or abs(d) < 1e-300:
        return (kappa_n * inv_he + kappa_star) / (inv_he + 1.0)
    # bracket in k where Phi(k) is inside
    k_a = kappa_n + (phi_0 - phi_n) / d
    k_b = kappa_n + (ch - phi_n) / d
    lo, hi = (k_a, k_b) if k_a < k_b else (k_b, k_a)
    if not hi > lo:
        return float("nan")

    def F(k):
        phi = phi_n + d * (k - kappa_n)
        r_lo, r_hi = 1.0 / (phi - phi_0), 1.0 / (ch - phi)
        return ((k - kappa_n) * inv_he + k - kappa_star + rho * (r_hi - r_lo) * d,
                inv_he + 1.0 + rho * d * d * (r_lo * r_lo + r_hi * r_hi))

    k = min(max(kappa_n, lo), hi)
    if not lo < k < hi:
        k = 0.5 * (lo + hi)
    for _ in range(max_iter):
        f, df = F(k)
        if f > 0.0:
            hi = k
        else:
            lo = k
        k_new = k - f / df
        if not lo < k_new < hi:
            k_new = 0.5 * (lo + hi)
        if abs(k_new - k) <= tol * max(1.0, abs(k)) or hi - lo <= tol * max(1.0, abs(k)):
            return k_new
        k = k_new
    return k
