"""A co-simulation master for FMI 2.0 co-simulation FMUs, built on fmpy.

    import orchestrator
    frame = orchestrator.simulate("build/system.ssp", stop=10, step=0.01)

Modules: ssp (SSP 1.0 files), wiring (connections by port name), system
(checks and plan), graph (algebraic loops, Gauss-Seidel order), slave (one
FMU), master (stepping), results, checkpoint, cli, doctor.
"""
from .errors import OrchestratorError
from .master import Event, Master, StopRun
from .simulation import simulate
from .ssp import Connection, read_ssp, write_ssp
from .wiring import connect_by_name

__all__ = ["simulate", "read_ssp", "write_ssp", "connect_by_name", "Connection", "Master",
           "Event", "StopRun", "OrchestratorError"]
