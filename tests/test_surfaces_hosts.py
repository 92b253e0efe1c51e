"""Issue 15's surfaces acceptance in every valid schedule and in ecos and libcosim
(slow: 2 x 300 s co-simulations per row; studies.surfaces_hosts writes the same
rows as the table of docs/surfaces.md, section 6b).

Our master: Gauss-Seidel in the climb's order (plant, guidance, controller), in
the order guidance, plant, controller, and Jacobi, each at 0.005, 0.01, 0.02 and
0.04 s. ecos and libcosim (Jacobi hosts) at the scenario's 0.02 s. Every row:
without the deflection guidance the commands saturate for more than 1 s; with
it they never do, |delta_cmd| < 20 deg, the commanded rates are inside
DELTA_RATE_MAX, no choke, min(Phi_ch - Phi) > 0, and the climb completes.
"""
from __future__ import annotations

import numpy as np
import pytest

from studies import surfaces_hosts as S
from studies.host_table import common

pytestmark = pytest.mark.slow

# ecos and libcosim against our Jacobi run at the same step: what they compute is
# ours but for their time arithmetic and ecos's 6-decimal CSV (chosen bound on the
# commands, 1e-4 deg; measured values in docs/surfaces.md 6b)
HOSTS_DDELTA_DEG = 1e-4


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("surfaces_hosts")


@pytest.fixture(scope="module")
def systems(project_fmus, work):
    cache = {}

    def get(step):
        if step not in cache:
            cache[step] = S.systems(project_fmus, work / f"step-{step}", step)
        return cache[step]
    return get


@pytest.fixture(scope="module")
def jacobi_runs(systems, work):
    """Our Jacobi runs at the scenario's step, {case: Run} (the hosts' reference)."""
    ssps = systems(S.STEP)
    return {case: S.ours(ssps[case], "Jacobi", S.STEP, case, work) for case, _ in S.CASES}


def metrics(runs, initial=None):
    return [runs[case].metrics(None if initial is None else initial[case].frame.iloc[0])
            for case, _ in S.CASES]


@pytest.mark.parametrize("step", S.STEPS)
@pytest.mark.parametrize("schedule", ["PGC", "GPC", "Jacobi"])
def test_surfaces_acceptance_in_every_schedule(systems, work, jacobi_runs, schedule, step):
    if schedule == "Jacobi" and step == S.STEP:
        runs = jacobi_runs
    else:
        ssps = systems(step)
        runs = {case: S.ours(ssps[case], schedule, step, case, work) for case, _ in S.CASES}
    without, with_ = metrics(runs)
    assert S.acceptance(without, with_) == [], (schedule, step, without, with_)
    assert with_["rate_approximation_error"]["deflection_outside_steps"] == 0


@pytest.mark.parametrize("host", S.HOSTS)
def test_surfaces_acceptance_in_third_party_hosts(systems, jacobi_runs, host):
    ssps = systems(S.STEP)
    runs = {case: S.theirs(ssps[case], host, S.STEP, case) for case, _ in S.CASES}
    without, with_ = metrics(runs, jacobi_runs)
    assert S.acceptance(without, with_) == [], (host, without, with_)
    assert with_["rate_approximation_error"]["deflection_outside_steps"] == 0
    # a Jacobi host computes what our Jacobi master does
    case = S.CASES[1][0]
    ours, theirs = jacobi_runs[case].frame, runs[case].commands(jacobi_runs[case].frame.iloc[0])
    ia, ib = common(ours["time"].to_numpy(float), theirs["time"].to_numpy(float))
    for name in ("controller.delta_c_cmd", "controller.delta_e_cmd"):
        diff = np.abs(ours[name].to_numpy(float)[ia] - theirs[name].to_numpy(float)[ib])
        assert np.degrees(diff.max()) < HOSTS_DDELTA_DEG, (host, name, diff.max())
