"""The master algorithms are objects (orchestrator.algorithms): a third one, defined
here only, registers by name and runs through simulate(), the command line and a
checkpoint without a change to any other file."""
from __future__ import annotations

import json

import numpy as np
import pytest

import orchestrator
from orchestrator import algorithms
from orchestrator import cli as cli_module
from orchestrator.errors import CheckpointError, OptionError

STOP = 0.3


class ReverseGaussSeidel(algorithms.GaussSeidel):
    """Gauss-Seidel's step in the reverse of the dependency order: each consumer steps
    before its producers, so on a system without feedback every input is the output
    at t_k, which is what Jacobi gives."""
    name = "reverse-gauss-seidel"

    def order(self, plan) -> list[str]:
        return list(reversed(plan.order))


@pytest.fixture
def reverse():
    algorithm = algorithms.register(ReverseGaussSeidel())
    yield algorithm
    del algorithms.REGISTRY[algorithm.name]


def assert_same(a, b) -> None:
    assert list(a.columns) == list(b.columns)
    for column in a.columns:
        assert np.array_equal(a[column].to_numpy(), b[column].to_numpy()), column


def test_a_registered_algorithm_runs_by_name(chain_ssp, reverse):
    frame = orchestrator.simulate(chain_ssp, stop=STOP, algorithm="reverse-gauss-seidel")
    gauss_seidel = orchestrator.simulate(chain_ssp, stop=STOP)
    run = frame.attrs["run"]
    assert run["algorithm"] == "reverse-gauss-seidel"
    assert run["order"] == list(reversed(gauss_seidel.attrs["run"]["order"]))
    # on a chain the reversed order is Jacobi, value for value, and not Gauss-Seidel
    assert_same(frame, orchestrator.simulate(chain_ssp, stop=STOP, algorithm="jacobi"))
    assert not np.array_equal(frame["integ.x"], gauss_seidel["integ.x"])
    # the object itself, registered or not, runs the same
    assert_same(frame, orchestrator.simulate(chain_ssp, stop=STOP,
                                             algorithm=ReverseGaussSeidel()))


def test_the_command_line_offers_a_registered_algorithm(chain_ssp, reverse, tmp_path, capsys):
    assert cli_module.main(["run", str(chain_ssp), "--stop", str(STOP), "--quiet",
                            "--algorithm", "reverse-gauss-seidel", "--out", str(tmp_path)]) == 0
    assert "reverse-gauss-seidel" in capsys.readouterr().out
    assert json.loads((tmp_path / "run.json").read_text())["algorithm"] == "reverse-gauss-seidel"


def test_a_checkpoint_records_the_algorithm_by_name(chain_ssp, reverse, tmp_path):
    full = orchestrator.simulate(chain_ssp, stop=STOP, algorithm=reverse, checkpoint_at=0.1,
                                 out=tmp_path)
    [checkpoint] = full.attrs["run"]["checkpoints"]
    resumed = orchestrator.simulate(chain_ssp, stop=STOP, algorithm="reverse-gauss-seidel",
                                    resume_from=checkpoint)
    assert_same(resumed, full[full["time"] >= resumed["time"].iloc[0]].reset_index(drop=True))
    with pytest.raises(CheckpointError, match="algorithm 'reverse-gauss-seidel' differs"):
        orchestrator.simulate(chain_ssp, stop=STOP, algorithm="jacobi", resume_from=checkpoint)


def test_what_is_no_algorithm_is_refused_up_front(chain_ssp, tmp_path):
    with pytest.raises(OptionError, match="'newton' is not one of gauss-seidel, jacobi"):
        orchestrator.simulate(chain_ssp, stop=STOP, algorithm="newton", out=tmp_path / "a")
    assert not (tmp_path / "a").exists()  # refused before anything was written
    with pytest.raises(OptionError, match="neither a name"):
        orchestrator.simulate(chain_ssp, stop=STOP, algorithm=True)  # the former jacobi=True
    with pytest.raises(OptionError, match="registered already"):
        algorithms.register(algorithms.Jacobi())


def test_an_order_that_misses_a_component_is_refused(chain_ssp):
    class Partial(ReverseGaussSeidel):
        name = "partial"

        def order(self, plan):
            return list(plan.order)[1:]

    with pytest.raises(OptionError, match="does not name each component"):
        orchestrator.simulate(chain_ssp, stop=STOP, algorithm=Partial())


def test_jacobi_is_an_alias_of_algorithm_jacobi(capsys):
    parser = cli_module.build_parser()

    def chosen(*options):
        return cli_module.simulate_options(parser.parse_args(["run", "x.ssp", *options]))

    assert chosen().algorithm == "gauss-seidel"
    assert chosen("--jacobi").algorithm == chosen("--algorithm", "jacobi").algorithm == "jacobi"
    with pytest.raises(SystemExit):
        chosen("--jacobi", "--algorithm", "gauss-seidel")
    assert "not allowed with argument" in capsys.readouterr().err
