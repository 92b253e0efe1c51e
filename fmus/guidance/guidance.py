"""Guidance FMU: the reference generator, with or without the adaptive guidance.

The spec is hypersonic.components.guidance.Guidance (ports, parameters, state,
behaviour); this script only makes it an FMU (hypersonic.fmu.slave).
"""
from hypersonic.components.guidance import Guidance as GuidanceSpec
from hypersonic.fmu.slave import spec_slave


class Guidance(spec_slave(GuidanceSpec)):
    pass
