"""Helpers of the orchestrator tests (SSP files of the test FMUs)."""
from __future__ import annotations

from pathlib import Path

from fmpy import read_model_description

from orchestrator.ssp import Connection, write_ssp
from orchestrator.wiring import connect_by_name


def make_ssp(path: Path, components: dict[str, Path], connections=None, parameters=None,
             experiment=(0.0, 1.0, 0.01), **kwargs) -> Path:
    """An SSP of the given components; connections by name unless given."""
    if connections is None:
        connections = connect_by_name({n: read_model_description(str(p))
                                       for n, p in components.items()})
    sets = {"test": parameters} if parameters else {}
    return write_ssp(path, components, connections, sets, experiment, **kwargs)


def loop_components(fmus) -> dict[str, Path]:
    return {"ramp": fmus["ramp"], "integ": fmus["integrator"], "damper": fmus["damper"],
            "flagger": fmus["flagger"]}


LOOP_PARAMETERS = {"ramp.flag_at": 0.5, "integ.x0": 1.0, "damper.c": 2.0}

CHAIN_PARAMETERS = {"ramp.slope": 1000.0, "ramp.offset": 3000.0, "ramp.flag_at": 0.5,
                    "integ.x0": 100.0, "damper.c": 2.0}


def chain_components(fmus) -> dict[str, Path]:
    return {"ramp": fmus["ramp"], "integ": fmus["integrator"], "damper": fmus["damper"]}


def chain_connections():
    return [Connection("ramp", "v", "integ", "u"), Connection("integ", "x", "damper", "x"),
            Connection("ramp", "flag", "damper", "boost")]


def boost_at(k: int, h: float = 0.01, flag_at: float = 0.5) -> float:
    return 2.0 if k * h >= flag_at - 1e-12 else 1.0


def gauss_seidel_loop(steps: int, h=0.01, x0=1.0, c=2.0) -> list[float]:
    """x of the loop system stepped in the order integ, flagger, damper:
    integ uses u(t_k) = -c x_k boost(t_k), which the damper computed from fresh values."""
    x = [x0]
    for k in range(steps):
        u = -c * x[k] * boost_at(k)
        x.append(x[k] + u * h)
    return x


def jacobi_loop(steps: int, h=0.01, x0=1.0, c=2.0) -> list[float]:
    """x under Jacobi: each FMU steps with the others' outputs at t_k. The damper's
    u(t_k) was computed in the step before from x(t_{k-1}) and boost(t_{k-1}); boost
    reaches the damper through the flagger, one more step late."""
    x = [x0]
    u = -c * x0 * boost_at(0)  # initialisation in dependency order
    flag = [boost_at(0) > 1.0]  # flagger.boost(t_0) = ramp.flag(t_0)
    for k in range(steps):
        x.append(x[k] + u * h)
        u = -c * x[k] * (2.0 if flag[k] else 1.0)
        flag.append(boost_at(k) > 1.0)  # flagger.boost(t_{k+1}) = ramp.flag(t_k)
    return x


def edit_ssd(source: Path, dest: Path, old: str, new: str) -> Path:
    """A copy of an SSP whose SystemStructure.ssd has `old` replaced by `new`."""
    import zipfile

    from orchestrator.ssp import replace_in_zip

    text = zipfile.ZipFile(source).read("SystemStructure.ssd").decode()
    assert old in text, f"{old!r} not in the SSD"
    return replace_in_zip(source, "SystemStructure.ssd", text.replace(old, new).encode(), dest)


CHAIN_LINK = 'startElement="integ" startConnector="x" endElement="damper" endConnector="x"'
