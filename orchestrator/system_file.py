"""build/system.ssp from built FMUs: the one place where the wiring is decided.

    from orchestrator.system_file import write_system
    write_system(Path("build"), {"plant": ..., "controller": ..., "guidance": ...},
                 parameters={"plant.h0": 25908.0, ...}, experiment=(0.0, 400.0, 0.01))

Connections come from `connect_by_name`: nobody lists them by hand.
"""
from __future__ import annotations

import logging
from pathlib import Path

from fmpy import read_model_description

from .ssp import write_ssp
from .wiring import connect_by_name, unconnected_inputs

log = logging.getLogger(__name__)


def write_system(build_dir, fmus: dict[str, str | Path], parameters: dict[str, object] | None = None,
                 experiment: tuple[float, float, float] | None = None,
                 parameter_set: str = "climb", step_multiples: dict[str, int] | None = None,
                 name: str = "system",
                 more_sets: dict[str, dict[str, object]] | None = None) -> Path:
    """Write build_dir/system.ssp with the FMUs wired by port name; return its path.

    `parameters` become the set `parameter_set`; more_sets adds named sets."""
    descriptions = {n: read_model_description(str(p)) for n, p in fmus.items()}
    connections = connect_by_name(descriptions)
    for port in unconnected_inputs(descriptions, connections):
        log.warning("%s is not connected: it keeps its start value", port)
    sets = {parameter_set: dict(parameters)} if parameters else {}
    sets.update({k: dict(v) for k, v in (more_sets or {}).items()})
    return write_ssp(Path(build_dir) / f"{name}.ssp", fmus, connections, sets, experiment,
                     step_multiples, name=name)
