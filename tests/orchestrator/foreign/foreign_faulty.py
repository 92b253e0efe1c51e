"""A foreign FMU: a plain pythonfmu slave (none of fmus.framework's workarounds)
whose y = u until t passes fail_at, when it does what `mode` says:

    0 nothing (y = u throughout)    1 raise RuntimeError in doStep
    2 do_step returns False         3 y = NaN (status OK)
    4 hang in doStep (sleep; first creates the file $FOREIGN_HANG_MARKER names)
    5 os._exit(3) in doStep
"""
import math
import os
import time

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class ForeignFaulty(Fmi2Slave):
    description = "a foreign FMU that fails at t = fail_at as mode says (tests)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.fail_at = 0.5
        self.mode = 0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Real("fail_at", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Integer("mode", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.tunable))

    def do_step(self, current_time, step_size):
        self.y = self.u
        if current_time + step_size > self.fail_at + 1e-9:
            if self.mode == 1:
                raise RuntimeError(f"ForeignFaulty gave up at t = {current_time:g}")
            if self.mode == 2:
                return False
            if self.mode == 3:
                self.y = math.nan
            if self.mode == 4:
                marker = os.environ.get("FOREIGN_HANG_MARKER")
                if marker:  # tells the test that the hang has begun
                    open(marker, "w").close()
                while True:
                    time.sleep(0.05)
            if self.mode == 5:
                os._exit(3)
        return True
