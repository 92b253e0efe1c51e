"""Whole-system checkpoints: a resumed run equals the uninterrupted run bit for bit."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import orchestrator
from orch_helpers import make_ssp
from orchestrator.errors import CheckpointError
from test_orch_errors import cli


def assert_identical(resumed: pd.DataFrame, full: pd.DataFrame) -> None:
    tail = full[full["time"] >= resumed["time"].iloc[0]].reset_index(drop=True)
    assert list(resumed.columns) == list(full.columns)
    assert len(resumed) == len(tail)
    for column in full.columns:
        assert np.array_equal(resumed[column].to_numpy(), tail[column].to_numpy()), column


@pytest.mark.parametrize("options", [
    {},
    {"algorithm": "jacobi"},
    {"step_multiples": {"damper": 3}},  # checkpoint between two damper steps
])
def test_resume_equals_the_uninterrupted_run(loop_ssp, tmp_path, options):
    full = orchestrator.simulate(loop_ssp, checkpoint_at=[0.37, 0.8], out=tmp_path, **options)
    first, second = full.attrs["run"]["checkpoints"]
    assert first.endswith("checkpoint_000000037.ckpt")
    resumed = orchestrator.simulate(loop_ssp, resume_from=first, **options)
    assert resumed["time"].iloc[0] == pytest.approx(0.37)
    assert resumed.attrs["run"]["resumed_at"] == full["time"].iloc[37]
    assert_identical(resumed, full)
    assert_identical(orchestrator.simulate(loop_ssp, resume_from=second, **options), full)


def test_resume_in_a_new_process(loop_ssp, tmp_path):
    assert cli("run", loop_ssp, "--checkpoint-at", "0.25", "--out", tmp_path / "a").returncode == 0
    checkpoint = tmp_path / "a" / "checkpoint_000000025.ckpt"
    result = cli("run", loop_ssp, "--resume", checkpoint, "--out", tmp_path / "b")
    assert result.returncode == 0, result.stderr
    full = pd.read_parquet(tmp_path / "a" / "results.parquet")
    resumed = pd.read_parquet(tmp_path / "b" / "results.parquet")
    assert_identical(resumed, full)


def test_a_watch_survives_the_checkpoint(loop_ssp, tmp_path):
    full = orchestrator.simulate(loop_ssp, stop_when="ramp.flag", checkpoint_at=0.3, out=tmp_path)
    resumed = orchestrator.simulate(loop_ssp, stop_when="ramp.flag",
                                    resume_from=full.attrs["run"]["checkpoints"][0])
    assert resumed["time"].iloc[-1] == pytest.approx(0.5)
    assert_identical(resumed, full)


def test_checkpoint_of_another_run_is_refused(loop_ssp, fmus, tmp_path):
    full = orchestrator.simulate(loop_ssp, checkpoint_at=0.2, out=tmp_path)
    checkpoint = full.attrs["run"]["checkpoints"][0]
    with pytest.raises(CheckpointError, match="step"):
        orchestrator.simulate(loop_ssp, step=0.02, resume_from=checkpoint)
    with pytest.raises(CheckpointError, match="algorithm"):
        orchestrator.simulate(loop_ssp, algorithm="jacobi", resume_from=checkpoint)
    with pytest.raises(CheckpointError, match="parameters"):
        orchestrator.simulate(loop_ssp, set={"damper.c": 1.0}, resume_from=checkpoint)
    with pytest.raises(CheckpointError, match="GUID"):
        orchestrator.simulate(loop_ssp, fmus={"damper": fmus["damper_alt"]},
                              resume_from=checkpoint)
    other = make_ssp(tmp_path / "o.ssp", {"integ": fmus["integrator"], "damper": fmus["damper"]})
    with pytest.raises(CheckpointError, match="components"):
        orchestrator.simulate(other, resume_from=checkpoint)
    with pytest.raises(CheckpointError, match="record selection"):
        orchestrator.simulate(loop_ssp, record=["integ.x"], resume_from=checkpoint)


def test_checkpoint_needs_a_folder(loop_ssp):
    with pytest.raises(CheckpointError, match="folder"):
        orchestrator.simulate(loop_ssp, checkpoint_at=0.5)
