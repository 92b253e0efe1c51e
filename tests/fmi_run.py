"""A minimal fmpy driver for one FMU, for tests that exercise an FMU alone."""
from __future__ import annotations

import shutil
import tempfile

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave


class SingleFmu:
    """Instantiate, initialise and step one co-simulation FMU with fmpy."""

    def __init__(self, path, parameters=None, log=None):
        self.md = read_model_description(path)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.dir = extract(path, unzipdir=tempfile.mkdtemp())
        self.messages = [] if log is None else log
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName="test")
        self.fmu.instantiate(loggingOn=True, callbacks=None)
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.set(parameters or {})
        self.fmu.exitInitializationMode()
        self.t = 0.0

    def set(self, values):
        for name, value in values.items():
            if self.types[name] == "Boolean":
                self.fmu.setBoolean([self.vr[name]], [bool(value)])
            else:
                self.fmu.setReal([self.vr[name]], [float(value)])

    def get(self, *names):
        out = []
        for name in names:
            if self.types[name] == "Boolean":
                out.append(self.fmu.getBoolean([self.vr[name]])[0])
            else:
                out.append(self.fmu.getReal([self.vr[name]])[0])
        return out

    def step(self, dt):
        self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=dt)
        self.t += dt

    def close(self):
        try:
            self.fmu.terminate()
        finally:
            self.fmu.freeInstance()
            shutil.rmtree(self.dir, ignore_errors=True)


# A host process for the exit-guard tests (also run under valgrind): argv[1] goes
# first on sys.path, each FMU of argv[3:] is instantiated once with fmpy, then all
# are terminated and freed; it prints how many FMU libraries the version's exit
# guard took ("guarded N") and "done". argv[2] "unguarded" turns the guard off
# (the FMUs then use this process's fmus package, which has it turned off).
EXIT_HOST = """
import sys
sys.path.insert(0, sys.argv[1])
from fmpy import extract, read_model_description
from fmpy.{fmi} import {slave_class} as Slave
from fmus.framework import {guard} as guard
if sys.argv[2] == "unguarded":
    guard.install = lambda *args: []
slaves = []
for i, fmu in enumerate(sys.argv[3:]):
    md = read_model_description(fmu)
    s = Slave(guid=md.guid, unzipDirectory=extract(fmu), instanceName=f"i{{i}}",
              modelIdentifier=md.coSimulation.modelIdentifier)
    s.instantiate()
    slaves.append(s)
for s in slaves:
    s.terminate()
    s.freeInstance()
print("guarded", len(guard.GUARDED))
print("done")
"""
FMI2_EXIT_HOST = EXIT_HOST.format(fmi="fmi2", slave_class="FMU2Slave", guard="exit_guard")
FMI3_EXIT_HOST = EXIT_HOST.format(fmi="fmi3", slave_class="FMU3Slave", guard="exit_guard3")
