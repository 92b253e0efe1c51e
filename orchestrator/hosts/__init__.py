"""Other people's FMI hosts, for running our SSP files outside our master.

- run: ecos, libcosim, fmpy.ssp and a fmu-manipulation-toolbox container, each
  running an SSP file into one table (`python -m orchestrator.hosts`);
- ecos: what it takes to run pythonfmu FMUs in the ecos program (its
  environment, its CSV).

The master (orchestrator.master, .simulation) imports nothing from here.
"""
from .run import HOSTS, HostError, fmpy_parameter_set, run, run_isolated

__all__ = ["HOSTS", "HostError", "fmpy_parameter_set", "run", "run_isolated"]
