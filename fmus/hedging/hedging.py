"""Hedging FMU: the seed's reference model with pseudo-control hedging (Johnson and
Calise), a baseline that replaces the guidance FMU (docs/hedging.md).

The spec is hypersonic.components.hedging.Hedging (ports, parameters, state,
behaviour); this script only makes it an FMU (fmus.framework.slave).
"""
from hypersonic.components.hedging import Hedging as HedgingSpec
from fmus.framework.slave import spec_slave


class Hedging(spec_slave(HedgingSpec)):
    pass
