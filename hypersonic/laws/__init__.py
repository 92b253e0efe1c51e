"""The control laws: the seed's design model, controller and guidance (pure Python).

The design model (eqs. 1-2), the robust adaptive inner loop (eqs. 3-4), the
reference generator and the adaptive guidance (eqs. 6, 10, 11), their
sampled-data terms (sampling), and the future-work laws (deflection guidance,
the hedging baseline). They read the vehicle's published functions
(hypersonic.vehicle: the atmosphere, the choking spline), never its state.
"""
