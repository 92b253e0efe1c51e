"""A co-simulation master for FMI 2.0 and FMI 3.0 co-simulation FMUs, built on fmpy.

    import orchestrator
    frame = orchestrator.simulate("build/system.ssp", stop=10, step=0.01)

Modules: ssp (SSP 1.0 files), wiring (connections by port name), system
(checks and plan), graph (algebraic loops, Gauss-Seidel order), slave (one
FMU), algorithms (Gauss-Seidel, Jacobi: the order and each communication step),
master (stepping), results, checkpoint, cli, doctor.
"""
import sys

if sys.argv[:1] == ["-m"]:  # `python -m orchestrator` is starting: Ctrl-C while importing
    import os
    import signal

    def _interrupted_while_starting(signum, frame):  # nothing has run: no traceback, 128 + n
        os.write(2, b"interrupted\n")
        os._exit(128 + signum)

    # __main__ restores SIGINT's default and gives SIGTERM, SIGHUP theirs (interrupt.py)
    for _name in ("SIGINT", "SIGTERM", "SIGHUP"):
        if hasattr(signal, _name):
            signal.signal(getattr(signal, _name), _interrupted_while_starting)

from .errors import OrchestratorError  # noqa: E402
from .master import Event, Master, StopRun  # noqa: E402
from .simulation import Options, simulate  # noqa: E402
from .ssp import Connection, read_ssp, write_ssp  # noqa: E402
from .wiring import connect_by_name  # noqa: E402

__all__ = ["simulate", "read_ssp", "write_ssp", "connect_by_name", "Connection", "Master",
           "Event", "StopRun", "OrchestratorError"]
