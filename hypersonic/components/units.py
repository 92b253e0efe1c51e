"""The unit and the meaning of every named signal the components exchange (one table each).

Units: ft, slug, lbf, s, rad (FMI unit names, as in modelDescription.xml;
fmi_units gives each its BaseUnit).

The modal coordinates eta_i (hypersonic.vehicle.plant) of the mass-normalised bending
modes have a unit with half-integer powers (ft sqrt(slug/ft), as
hypersonic/params.py writes it; "ft.slug0.5" here before), which FMI's BaseUnit
cannot express. They are declared dimensionless: the value of eta_i is the
coordinate over one unit of it, and eta_i_dot is declared 1/s; the values are
the model's, unchanged (docs/architecture.md, "Units: the modal coordinates").
"""
UNITS = {
    # the vehicle's state and measured outputs (hypersonic.vehicle.plant.MEASURED)
    "V": "ft/s", "h": "ft", "gamma": "rad", "theta": "rad", "alpha": "rad", "Q": "rad/s",
    "qbar": "lbf/ft2", "Mach": "1", "Phi_ch": "1",
    # the modal coordinates, declared dimensionless (see above)
    "eta1": "1", "eta2": "1", "eta3": "1",
    "eta1_dot": "1/s", "eta2_dot": "1/s", "eta3_dot": "1/s",
    # the vehicle's inputs: the controller's commands
    "Phi": "1", "delta_c": "rad", "delta_e": "rad",
    # the reference signals (hypersonic.laws.reference.SIGNALS)
    "V_ref": "ft/s", "V_ref_dot": "ft/s2", "V_ref_ddot": "ft/s3",
    "h_ref": "ft", "h_ref_dot": "ft/s", "h_ref_ddot": "ft/s2", "h_ref_dddot": "ft/s3",
    "alpha_ref": "rad", "alpha_ref_dot": "rad/s", "alpha_ref_ddot": "rad/s2",
    # sample times (hypersonic.laws.sampling)
    "t_x": "s", "t_ref": "s",
}
# What each named signal is (the ports' descriptions: the plant's outputs, the
# guidance's reference outputs and the inputs they are wired to).
DESCRIPTIONS = {
    "V": "airspeed", "h": "altitude", "gamma": "flight-path angle",
    "theta": "pitch attitude", "alpha": "angle of attack", "Q": "pitch rate",
    "qbar": "dynamic pressure", "Mach": "Mach number",
    "Phi_ch": "fuel-to-air ratio at which the engine chokes thermally",
    **{f"eta{i}": f"coordinate of mass-normalised bending mode {i} (in ft sqrt(slug/ft), "
                  f"declared dimensionless)" for i in (1, 2, 3)},
    **{f"eta{i}_dot": f"rate of the modal coordinate eta{i} (in ft sqrt(slug/ft)/s, "
                      f"declared 1/s)" for i in (1, 2, 3)},
    "V_ref": "velocity reference: V0_star -> Vinf_star through the prefilter (6)",
    "V_ref_dot": "first time derivative of V_ref",
    "V_ref_ddot": "second time derivative of V_ref",
    "h_ref": "altitude reference: the constant-qbar altitude at V_ref through a "
             "third-order command filter",
    "h_ref_dot": "first time derivative of h_ref",
    "h_ref_ddot": "second time derivative of h_ref",
    "h_ref_dddot": "third time derivative of h_ref",
    "alpha_ref": "angle-of-attack reference: alpha0_star -> alpha_star through a "
                 "second-order filter",
    "alpha_ref_dot": "first time derivative of alpha_ref",
    "alpha_ref_ddot": "second time derivative of alpha_ref",
}
# Components of theta1, theta2, theta3 (hypersonic.laws.design_model.THETA1..3):
# theta1, theta2 = S/m * coefficient, theta3 = zT S/Iyy or cbar S/Iyy * coefficient
# (coefficients per rad^n, rad dropped); the component g is gravity.
THETA_UNITS = ("ft2/slug", "ft2/slug", "ft/slug")
# the guidance's tuning inputs v1, v2 (eq. 11), by component (g: ft/s3)
V_UNITS = ("ft2/(slug.s)", "ft2/(slug.s)")


def theta_unit(i: int, name: str) -> str:
    """The unit of component `name` of theta_{i+1}."""
    return "ft/s2" if name == "g" else THETA_UNITS[i]


def v_unit(i: int, name: str) -> str:
    """The unit of component `name` of the tuning input v_{i+1}."""
    return "ft/s3" if name == "g" else V_UNITS[i]
