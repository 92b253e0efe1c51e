"""The same SSP file runs in Ecos (a C++ co-simulation engine) and matches our Jacobi run.

Ecos is a Jacobi master: every FMU steps with the inputs that were transferred
after the previous step, and the CSV row of t_k is written after the transfer.
So our Jacobi run and Ecos compute the same numbers, with two known differences:

* Ecos writes its CSV row after the transfer, reading every output again: a
  feedthrough FMU's output (here damper.u = -c x) is recomputed by PortSlave
  from the input just set, u(t_k) = -c x(t_k). Our Jacobi master records the
  outputs read right after the step, before the transfer: u = -c x(t_k - h).
  The dynamics are the same (nobody reads damper.u); the test checks each of
  the two recorded values against its definition.
* Ecos writes Reals with "%f" (6 decimals): values are compared to 1e-9
  relative plus half a unit in the 6th decimal; the values are chosen large
  (>= 100) so that this resolution is below 5e-9 relative.
"""
from __future__ import annotations

import subprocess

import numpy as np
import pytest

import orchestrator
from orchestrator.hosts.ecos import ecos_environment, ecos_executable, read_ecos_csv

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
    with ecos_environment() as env:
        result = subprocess.run(command, cwd=workdir, env=env, capture_output=True, text=True,
                                timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    columns = read_ecos_csv(workdir / f"{ssp.stem}.csv")
    return {k: np.array(v) for k, v in columns.items()}


def test_ecos_runs_our_ssp_and_matches_our_jacobi_run(chain_ssp, tmp_path):
    ecos = run_ecos(chain_ssp, tmp_path, "test")
    ours = orchestrator.simulate(chain_ssp, stop=STOP, step=STEP, algorithm="jacobi")
    assert len(ecos["time"]) == len(ours) == 101
    np.testing.assert_allclose(ecos["time"], ours["time"], rtol=0, atol=1e-9)
    compared = 0
    for column in ours.columns[1:]:
        if column not in ecos:
            continue
        mine = ours[column].to_numpy(dtype=float)
        theirs = ecos[column]
        if column == "damper.u":
            continue  # recorded at different instants, see the module docstring
        error = np.abs(theirs - mine)
        assert np.all(error <= 1e-9 * np.abs(mine) + 5e-7), column
        compared += 1
    assert compared >= 8
    # damper.u as each records it (module docstring); both consistent at t = 0
    x, boost = ours["damper.x"].to_numpy(), ours["damper.boost"].to_numpy().astype(bool)
    c = ecos["damper.c"][0]
    fresh = -c * x * np.where(boost, 2.0, 1.0)
    np.testing.assert_allclose(ecos["damper.u"], fresh, rtol=1e-9, atol=5e-7)
    stale = -c * x[:-1] * np.where(boost[:-1], 2.0, 1.0)
    np.testing.assert_allclose(ours["damper.u"].to_numpy()[1:], stale, rtol=1e-12)
    assert ours["damper.u"].iloc[0] == ecos["damper.u"][0] == -200.0
    # the values that carry the dynamics, to 1e-9 relative
    for column in ("integ.x", "ramp.v"):
        mine, theirs = ours[column].to_numpy()[1:], ecos[column][1:]
        assert np.max(np.abs(theirs - mine) / np.abs(mine)) < 1e-9, column
    # Ecos applied the SSP's parameter set
    assert ecos["damper.c"][0] == 2.0 and ecos["integ.x0"][0] == 100.0
    assert ecos["damper.boost"][50] == 1.0 and ecos["damper.boost"][49] == 0.0


def test_an_ecos_run_leaves_nothing_in_the_temporary_folder(chain_ssp, tmp_path, monkeypatch):
    """ecos unpacks each SSP into $TMPDIR/ecos_ssp_<uuid> and never removes it
    (hosts.ecos): our runs give it a TMPDIR of their own and remove it."""
    import tempfile

    from orchestrator.hosts.ecos import run_ecos as hosts_run_ecos
    from orchestrator.hosts.run import run_ecos as run_host_ecos

    shared = tmp_path / "tmp"
    shared.mkdir()
    monkeypatch.setenv("TMPDIR", str(shared))
    monkeypatch.setattr(tempfile, "tempdir", None)   # gettempdir() reads TMPDIR again
    work = tmp_path / "work"
    work.mkdir()
    csv = hosts_run_ecos(chain_ssp, STEP, STOP, work, extra_args=("--parameterSet", "test"))
    assert len(read_ecos_csv(csv)["time"]) == 101
    assert len(run_host_ecos(chain_ssp, STOP, STEP, "test")) == 100
    assert list(shared.iterdir()) == []
