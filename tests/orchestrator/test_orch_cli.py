"""The command line (`python -m orchestrator run|doctor`), results files, progress bar."""
from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import types
from importlib.metadata import EntryPoint

import pandas as pd
import pytest

import orchestrator
from orchestrator import cli as cli_module
from orchestrator.errors import OptionError
from orchestrator.progress import Progress
from orchestrator.system_file import write_system
from orch_helpers import LOOP_PARAMETERS, gauss_seidel_loop, loop_components
from test_orch_errors import ROOT, cli


def test_run_writes_results_and_run_json(loop_ssp, tmp_path):
    result = cli("run", loop_ssp, "--stop", "0.5", "--step", "0.01", "--set", "damper.c=3",
                 "--csv", "--out", tmp_path)
    assert result.returncode == 0, result.stderr
    assert "51 rows to t=0.5, gauss-seidel, step 0.01" in result.stdout
    assert result.stderr == ""  # not a terminal: no progress bar
    frame = pd.read_csv(tmp_path / "results.csv")
    assert frame.columns[0] == "time"
    assert {"integ.x", "damper.u", "damper.x", "ramp.flag"} <= set(frame.columns)
    assert frame["integ.x"].tolist() == gauss_seidel_loop(50, c=3.0)  # CSV round-trips
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["step"] == 0.01 and run["stop"] == 0.5 and run["algorithm"] == "gauss-seidel"
    assert run["parameters"] == {**LOOP_PARAMETERS, "damper.c": 3.0}
    assert run["overrides"] == {"damper.c": "3"}
    assert run["parameter_set"] == "test"
    assert run["versions"]["fmpy"] == "0.3.32" and run["versions"]["pythonfmu"] == "0.7.0"
    assert run["versions"]["python"].startswith("3.")
    damper = run["components"]["damper"]
    assert damper["model_name"] == "OrchDamper" and len(damper["sha256"]) == 64
    assert damper["guid"] and "PythonFMU" in damper["generation_tool"]
    assert run["wall_time_s"] > 0 and run["steps"] == 50 and run["error"] is None
    assert run["files"] == {"csv": "results.csv", "parquet": "results.parquet"}
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "results.parquet"), frame)


def test_run_writes_parquet_only_unless_asked_for_the_csv(loop_ssp, tmp_path):
    result = cli("run", loop_ssp, "--stop", "0.5", "--step", "0.01", "--out", tmp_path)
    assert result.returncode == 0, result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == [".lock", "results.parquet", "run.json"]
    assert json.loads((tmp_path / "run.json").read_text())["files"] == {
        "parquet": "results.parquet"}
    frame = pd.read_parquet(tmp_path / "results.parquet")
    assert frame["integ.x"].tolist() == gauss_seidel_loop(50, c=LOOP_PARAMETERS["damper.c"])


def test_without_pyarrow_the_csv_takes_the_parquet_files_place(loop_ssp, tmp_path, monkeypatch):
    """No results are lost when the one format asked for cannot be written."""
    import sys

    for name in ("pyarrow", "pyarrow.csv", "pyarrow.parquet"):   # import fails: not installed
        monkeypatch.setitem(sys.modules, name, None)
    frame = orchestrator.simulate(loop_ssp, stop=0.1, out=tmp_path, formats=["parquet"])
    assert json.loads((tmp_path / "run.json").read_text())["files"] == {"csv": "results.csv"}
    assert not (tmp_path / "results.parquet").exists()
    assert pd.read_csv(tmp_path / "results.csv")["integ.x"].tolist() == frame["integ.x"].tolist()


def test_an_unknown_result_format_is_refused_before_the_run(loop_ssp, tmp_path):
    with pytest.raises(OptionError, match="result formats \\['xlsx'\\]: expected one or more "
                                          "of csv, parquet"):
        orchestrator.simulate(loop_ssp, stop=0.1, out=tmp_path / "out", formats=["xlsx"])
    assert not (tmp_path / "out").exists()


def test_run_jacobi_and_events_from_the_cli(loop_ssp, tmp_path):
    result = cli("run", loop_ssp, "--jacobi", "--stop-when", "ramp.flag", "--out", tmp_path)
    assert result.returncode == 0, result.stderr
    assert "event: ramp.flag became true at t=0.5 (stopped the run)" in result.stdout
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["algorithm"] == "jacobi" and run["stopped_by"]["time"] == 0.5


def test_parquet_when_pyarrow_is_installed(loop_ssp, tmp_path):
    frame = orchestrator.simulate(loop_ssp, stop=0.1, out=tmp_path)
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        assert not (tmp_path / "results.parquet").exists()
        return
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "results.parquet"), frame)


def test_progress_bar_only_on_a_terminal_and_after_a_second():
    class Terminal(io.StringIO):
        def isatty(self):
            return True

    assert not Progress.wanted(quiet=False, stream=io.StringIO())
    assert not Progress.wanted(quiet=True, stream=Terminal())
    assert Progress.wanted(quiet=False, stream=Terminal())
    stream = Terminal()
    slow = Progress(10.0, stream=stream, delay=1e9)
    slow.update(0.5, 5.0)
    assert stream.getvalue() == ""
    fast = Progress(10.0, stream=stream, delay=0.0)
    fast.update(0.5, 5.0)
    fast.close()
    assert "50.0%" in stream.getvalue() and "t=5/10" in stream.getvalue()


def test_extension_subcommands_register_themselves(monkeypatch):
    calls = []
    module = types.ModuleType("fake_climb")

    def register(subparsers):
        parser = subparsers.add_parser("climb")
        cli_module.add_run_options(parser)
        parser.set_defaults(func=lambda args: calls.append(cli_module.simulate_options(args)) or 7)

    module.register = register
    monkeypatch.setitem(sys.modules, "fake_climb", module)
    group = cli_module.COMMANDS_GROUP
    entries = [EntryPoint("climb", "fake_climb:register", group),
               EntryPoint("gone", "orchestrator.not_there:register", group)]  # a stale install
    monkeypatch.setattr(cli_module, "entry_points",
                        lambda group: [e for e in entries if e.group == group])
    assert cli_module.main(["climb", "--jacobi", "--set", "plant.h0=1"]) == 7
    assert calls[0].algorithm == "jacobi" and calls[0].set == {"plant.h0": "1"}


def test_the_studies_register_their_subcommands_as_entry_points():
    """The master names no study: climb, sweep and accuracy come from the installed
    distribution's entry points."""
    import inspect

    from importlib.metadata import entry_points

    found = {e.name: e.value for e in entry_points(group=cli_module.COMMANDS_GROUP)}
    assert found == {"climb": "studies.climb:register", "sweep": "studies.sweep:register",
                     "accuracy": "studies.accuracy:register"}
    source = inspect.getsource(cli_module)
    assert "studies" not in source.split('"""', 2)[2]  # the code after the docstring


def test_write_system_wires_by_name(fmus, tmp_path):
    path = write_system(tmp_path, loop_components(fmus), LOOP_PARAMETERS,
                        experiment=(0.0, 0.2, 0.01))
    assert path == tmp_path / "system.ssp"
    frame = orchestrator.simulate(path)
    assert frame.attrs["run"]["parameter_set"] == "climb"
    assert sorted(frame.attrs["run"]["connections"]) == [
        "damper.u -> integ.u", "flagger.boost -> damper.boost", "integ.x -> damper.x",
        "ramp.flag -> flagger.flag"]
    assert frame["integ.x"].tolist() == gauss_seidel_loop(20)


def test_doctor_prints_and_checks_the_host(tmp_path):
    from orchestrator.hosts.ecos import external_host_env

    result = cli("doctor")
    assert result.returncode == 0, result.stdout + result.stderr
    env = external_host_env()
    for key in ("LD_PRELOAD", "PYTHONHOME", "PYTHONPATH"):
        assert f"export {key}={env[key]}" in result.stdout
    assert "OK   libpython" in result.stdout and "OK   PYTHONPATH" in result.stdout


def test_doctor_fails_on_a_broken_environment(monkeypatch):
    from orchestrator import doctor as doctor_module
    from orchestrator.hosts.ecos import external_host_env

    broken = dict(external_host_env(), PYTHONPATH="/nonexistent", PYTHONHOME="/nonexistent")
    monkeypatch.setattr(doctor_module, "host_env", lambda: broken)
    out = io.StringIO()
    assert doctor_module.doctor(stream=out) == 1
    text = out.getvalue()
    assert "FAIL PYTHONHOME" in text and "FAIL PYTHONPATH" in text


@pytest.mark.skipif(__import__("orchestrator.hosts.ecos", fromlist=["x"]).ecos_executable() is None,
                    reason="ecos not available (ecospy + libtbb12)")
def test_doctor_runs_an_fmu_in_ecos(fmus):
    result = cli("doctor", "--ecos", "--fmu", fmus["ramp"])
    assert result.returncode == 0, result.stdout + result.stderr
    assert "OK   ecos run" in result.stdout and "OK   FMU" in result.stdout


def test_version_names_the_distribution_and_fmpy(capsys):
    from importlib.metadata import version

    with pytest.raises(SystemExit) as stop:
        cli_module.main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out == (f"orchestrator {version('hypersonic-guidance')} "
                                       f"(hypersonic-guidance), fmpy {version('fmpy')}\n")


@pytest.mark.parametrize("t, shown", [(110.26000000000001, "110.26"), (0.1 + 0.2, "0.3"),
                                      (300.0, "300"), (12345.678901234, "12345.678901234")])
def test_times_print_rounded(t, shown):
    assert cli_module.format_time(t) == shown


def test_the_cli_run_imports_no_pandas_and_writes_what_a_dataframe_would(loop_ssp, tmp_path):
    """`run` writes its files from the result buffer's arrays (simulate(frame=False)):
    pandas, 0.5 s of a short run's start-up, is never imported, and the files are
    byte for byte (CSV) and value for value (Parquet) those of a DataFrame. Nor
    are the studies registered (cli.BUILT_IN): the run of a toy system imports
    none of them."""
    code = ("import sys, runpy; sys.argv = ['orchestrator', 'run', sys.argv[1], '--csv', "
            "'--stop', '1.0', '--out', sys.argv[2], '--quiet'];\n"
            "try:\n    runpy.run_module('orchestrator', run_name='__main__')\n"
            "except SystemExit as e:\n    assert not e.code, e.code\n"
            "print('pandas' in sys.modules, any(m.partition('.')[0] == 'studies'"
            " for m in sys.modules))")
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    done = subprocess.run([sys.executable, "-c", code, str(loop_ssp), str(tmp_path / "cli")],
                          env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[-1] == "False False"
    assert done.stdout.splitlines()[0].startswith("101 rows to t=1, gauss-seidel, step 0.01")
    frame = orchestrator.simulate(loop_ssp, stop=1.0, out=tmp_path / "api", formats=["csv"])
    assert (tmp_path / "cli" / "results.csv").read_bytes() == \
        (tmp_path / "api" / "results.csv").read_bytes()
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "cli" / "results.parquet"), frame)


def test_frame_false_returns_what_run_json_holds_and_needs_out(loop_ssp, tmp_path):
    run = orchestrator.simulate(loop_ssp, stop=0.5, out=tmp_path, frame=False)
    written = json.loads((tmp_path / "run.json").read_text())
    assert run["rows"] == written["rows"] == 51 and run["last_row_time"] == 0.5
    assert run["status"] == written["status"] == "finished"
    with pytest.raises(OptionError, match="frame=False needs out"):
        orchestrator.simulate(loop_ssp, stop=0.5, frame=False)


def test_arrow_columns_are_those_of_the_dataframe():
    """results.arrow_table against pyarrow's conversion of the same DataFrame: the
    types, the values, NaN as null, for every column kind a record has."""
    pa = pytest.importorskip("pyarrow")
    import numpy as np
    from orchestrator.results import arrow_table

    rng = np.random.default_rng(1)
    reals = rng.normal(size=1000)
    reals[rng.integers(0, 1000, 50)] = np.nan
    columns = {"time": np.arange(1000) * 0.01, "x": reals, "n": rng.integers(-5, 5, 1000),
               "flag": rng.random(1000) < 0.3, "empty": np.array([np.nan] * 1000),
               "inf": np.array([np.inf, -np.inf] * 500)}
    mine = arrow_table(pa, columns)
    theirs = pa.Table.from_pandas(pd.DataFrame(columns), preserve_index=False)
    assert mine.schema.equals(theirs.schema, check_metadata=False)
    assert mine.equals(theirs)
    assert mine.column("x").null_count == int(np.isnan(reals).sum())
