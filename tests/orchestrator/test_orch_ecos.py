"""The same SSP file runs in Ecos (a C++ co-simulation engine) and matches our Jacobi run.

Ecos is a Jacobi master: every FMU steps with the inputs that were transferred
after the previous step, and the CSV row of t_k is written after the transfer.
So our Jacobi run and Ecos compute the same numbers, with two known differences:

* Ecos initialises by iterating get/set in initialization mode, before any FMU
  has left it. Our FMUs (pythonfmu/PortSlave) compute their outputs only when
  leaving initialization mode, so Ecos's initial row holds stale outputs of a
  feedthrough FMU (here damper.u = 0 at t = 0) where we, initialising in
  dependency order, have the consistent value. The system below feeds that
  FMU's output to nobody, so from t = h on every value agrees; the t = 0 row of
  damper.u is checked to differ as expected.
* Ecos writes Reals with "%f" (6 decimals): values are compared to 1e-9
  relative plus half a unit in the 6th decimal; the values are chosen large
  (>= 100) so that this resolution is below 5e-9 relative.
"""
from __future__ import annotations

import os
import subprocess

import numpy as np
import pytest

import orchestrator
from hypersonic.fmu.host import ecos_executable, external_host_env, read_ecos_csv

ECOS = ecos_executable()
pytestmark = pytest.mark.skipif(ECOS is None, reason="ecos not available: needs the ecospy "
                                "package (pip) and libtbb12 (apt)")
STEP, STOP = 0.01, 1.0


def run_ecos(ssp, workdir, parameter_set: str) -> dict[str, np.ndarray]:
    # ecos adds the step to t and stops before passing stopTime: half a step of slack
    # gives exactly STOP/STEP steps.
    command = [str(ECOS), "simulate", "--path", str(ssp), "--stepSize", repr(STEP),
               "--stopTime", repr(STOP + 0.5 * STEP), "--parameterSet", parameter_set,
               "--logLevel", "warn"]
    result = subprocess.run(command, cwd=workdir, env={**os.environ, **external_host_env()},
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    columns = read_ecos_csv(workdir / f"{ssp.stem}.csv")
    return {k: np.array(v) for k, v in columns.items()}


def test_ecos_runs_our_ssp_and_matches_our_jacobi_run(chain_ssp, tmp_path):
    ecos = run_ecos(chain_ssp, tmp_path, "test")
    ours = orchestrator.simulate(chain_ssp, stop=STOP, step=STEP, jacobi=True)
    assert len(ecos["time"]) == len(ours) == 101
    np.testing.assert_allclose(ecos["time"], ours["time"], rtol=0, atol=1e-9)
    compared = 0
    for column in ours.columns[1:]:
        if column not in ecos:
            continue
        mine = ours[column].to_numpy(dtype=float)
        theirs = ecos[column]
        first = 1 if column == "damper.u" else 0
        error = np.abs(theirs[first:] - mine[first:])
        assert np.all(error <= 1e-9 * np.abs(mine[first:]) + 5e-7), column
        compared += 1
    assert compared >= 8
    # the known initialisation difference (module docstring)
    assert ours["damper.u"].iloc[0] == -200.0 and ecos["damper.u"][0] == 0.0
    # the values that carry the dynamics, to 1e-9 relative
    for column in ("integ.x", "damper.u", "ramp.v"):
        mine, theirs = ours[column].to_numpy()[1:], ecos[column][1:]
        assert np.max(np.abs(theirs - mine) / np.abs(mine)) < 1e-9, column
    # Ecos applied the SSP's parameter set
    assert ecos["damper.c"][0] == 2.0 and ecos["integ.x0"][0] == 100.0
    assert ecos["damper.boost"][50] == 1.0 and ecos["damper.boost"][49] == 0.0
