"""The vehicle: the seed's flexible scramjet model and what it needs (pure Python).

Atmosphere, gas dynamics and the thermal-choking limit (choking, its spline),
the equations of motion (model), trim, the actuators and the envelope, and
the time-stepped vehicle (plant). Nothing here knows the control laws
(hypersonic.laws); the import-linter contract in pyproject.toml checks it.
"""
