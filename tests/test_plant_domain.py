"""The plant refuses a state outside its model's domain (issue 11): V <= 0, a state,
qbar or Phi_ch that is not finite, qbar <= 0, naming the variable and the time."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

from hypersonic.vehicle.plant import STATE, domain_problem, in_domain

ROOT = Path(__file__).resolve().parents[1]
GOOD = (9000.0, 85000.0, 0.0, 0.035, 0.0, 0.1, 0.0, 0.1, 0.0, 0.1, 0.0)


def with_state(index: int, value: float) -> tuple:
    x = list(GOOD)
    x[index] = value
    return tuple(x)


def test_a_state_inside_the_domain_passes():
    assert in_domain(GOOD, 1800.0, 1.2) and domain_problem(GOOD, 1800.0, 1.2) is None


@pytest.mark.parametrize("x, qbar, limit, says", [
    (with_state(0, 0.0), 1800.0, 1.2, "velocity V = 0 ft/s is not positive"),
    (with_state(0, -4.9e7), 1800.0, 1.2, "velocity V = -4.9e+07 ft/s is not positive"),
    (with_state(1, math.nan), 1800.0, 1.2, "state h = nan is not finite"),
    (with_state(9, math.inf), 1800.0, 1.2, "state eta3 = inf is not finite"),
    (GOOD, 0.0, 1.2, "dynamic pressure qbar = 0 psf is not positive"),
    (GOOD, math.inf, 1.2, "dynamic pressure qbar = inf psf"),
    (GOOD, 1800.0, math.nan, "Phi_ch = nan is not finite"),
])
def test_a_state_outside_the_domain_is_named(x, qbar, limit, says):
    assert not in_domain(x, qbar, limit)
    assert says in domain_problem(x, qbar, limit)


def test_state_names_follow_the_state_vector():
    assert len(STATE) == len(GOOD) and STATE[0] == "V" and STATE[-1] == "eta3_dot"


@pytest.fixture
def plant_class():
    sys.path.insert(0, str(ROOT / "fmus" / "plant"))
    try:
        import plant
        yield plant.Plant
    finally:
        sys.path.remove(str(ROOT / "fmus" / "plant"))
        sys.modules.pop("plant", None)


def test_the_plant_fmu_refuses_to_step_out_of_the_domain(plant_class, capsys):
    p = plant_class(instance_name="plant")
    p.enter_initialization_mode()
    p.exit_initialization_mode()
    assert p.do_step(0.0, 0.02)  # the trim steps
    p.system.x = with_state(0, -1.0)
    # a refusal: do_step returns False (fmi2Discard, terminated) with the reason
    # logged at fmi2Error, category logStatusError, and on standard error
    assert p.do_step(0.02, 0.02) is False
    assert_refused(p, r"velocity V = -1\.\d+ ft/s is not positive at t = 0.040000000000000001",
                   capsys)
    p.system.x = with_state(1, -1e12)  # exp overflows in the step: named, not bare
    assert p.do_step(0.04, 0.02) is False
    assert_refused(p, "left the model's domain during the step from t = 0.04", capsys)


def assert_refused(p, pattern: str, capsys) -> None:
    import re
    from pythonfmu.enums import Fmi2Status
    message = p.log_queue[-1]
    assert (message.status, message.category) == (Fmi2Status.error, "logStatusError")
    assert re.search(pattern, message.msg), message.msg
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("[ERROR] plant: ") and re.search(pattern, err[-1]), err


def test_the_unguided_set_without_the_choke_stop_ends_at_the_plant(project_fmus, tmp_path):
    """The seed's unguided run, not stopped at its first choke: the plant reports
    its state leaving the domain (before: it integrated on to V of 1e5 ft/s and
    more and the first error came from elsewhere)."""
    import orchestrator
    from orchestrator.errors import FMUCallError

    sys.path.insert(0, str(ROOT))
    from studies import build as build_fmus

    ssp = build_fmus.write_system_file(tmp_path, project_fmus)
    with pytest.raises(FMUCallError) as e:
        orchestrator.simulate(ssp, stop=60.0, parameter_set="unguided")
    text = str(e.value)
    assert e.value.component == "plant" and "model's domain" in text and "\n" not in text
    assert 0.0 < e.value.time < 60.0
    frame = e.value.results
    assert frame["plant.V"].iloc[-1] > 0 and frame["time"].iloc[-1] == pytest.approx(e.value.time)


def test_measured_is_measure_in_the_plant_ports_order():
    """VehicleSystem.measured (the plant's hot path, a tuple) against measure()
    (a dict) at random states and inputs, inside and outside Table I."""
    import numpy as np

    from hypersonic.components.plant import Plant
    from hypersonic.vehicle import envelope
    from hypersonic.vehicle.plant import VehicleSystem

    assert envelope.ORDER == ("V", "h", "gamma", "theta", "Q", "Phi", "delta_c", "delta_e",
                              "alpha", "qbar", "Mach")   # the order measured() passes
    system, trim = VehicleSystem.trimmed(9000.0, 1800.0, 0.035)
    rng = np.random.default_rng(43)
    outside = 0
    for _ in range(300):
        system.x = tuple(float(v) for v in np.array(trim.x) + rng.normal(0, 1, 11)
                         * [800, 8000, 0.05, 0.2, 0.1, 0.1, 1, 0.1, 1, 0.1, 1])
        u = (float(rng.uniform(0.0, 1.6)), float(rng.uniform(-0.4, 0.4)),
             float(rng.uniform(-0.4, 0.4)))
        values = system.measure(u)
        assert system.measured(u) == tuple(values[n] for n in Plant.MEASURED_PORTS)
        outside += not values["in_envelope"]
    assert 0 < outside < 300
