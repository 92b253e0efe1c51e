"""Plant FMU: the flexible hypersonic vehicle of the seed's eq. (1).

The spec is hypersonic.components.plant.Plant (ports, parameters, state,
behaviour); this script only makes it an FMU (hypersonic.fmu.slave).
"""
from hypersonic.components.plant import Plant as PlantSpec
from hypersonic.fmu.slave import spec_slave


class Plant(spec_slave(PlantSpec)):
    pass
