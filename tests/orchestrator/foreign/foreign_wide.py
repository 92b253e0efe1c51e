"""A foreign FMU with many outputs (a plain pythonfmu slave): y_i = u + i*t, i < 200.
A results row of it is about 1.6 kB: memory that grows with --stop shows at once.
get_real and do_step are written for speed (a list comprehension over __dict__)."""
from pythonfmu import Fmi2Causality, Fmi2Slave, Real

N = 200
NAMES = [f"y{i}" for i in range(N)]


class ForeignWide(Fmi2Slave):
    description = "y_i = u + i*t for i < 200 (tests of the results' memory)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        for name in NAMES:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.output))
        self._by_reference = {vr: v.name for vr, v in self.vars.items()}

    def get_real(self, vrs):
        values, names = self.__dict__, self._by_reference
        return [float(values[names[vr]]) for vr in vrs]

    def do_step(self, current_time, step_size):
        t, u = current_time + step_size, self.u
        self.__dict__.update(zip(NAMES, [u + i * t for i in range(N)]))
        return True
