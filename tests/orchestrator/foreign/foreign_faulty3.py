"""A foreign FMI 3.0 FMU: a plain pythonfmu3 slave whose y = u until t passes
fail_at, when it does what `mode` says:

    0 nothing    1 raise RuntimeError in doStep    2 return the status error
"""
from pythonfmu3 import (Fmi3Causality, Fmi3Slave, Fmi3Status, Fmi3StepResult,
                        Fmi3Variability, Float64, Int32)


class ForeignFaulty3(Fmi3Slave):
    description = "a foreign FMI 3.0 FMU that fails at t = fail_at as mode says (tests)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.u = 0.0
        self.y = 0.0
        self.fail_at = 0.5
        self.mode = 0
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        self.register_variable(Float64("u", causality=Fmi3Causality.input,
                                       variability=Fmi3Variability.continuous, start=0.0))
        self.register_variable(Float64("y", causality=Fmi3Causality.output,
                                       variability=Fmi3Variability.continuous))
        self.register_variable(Float64("fail_at", causality=Fmi3Causality.parameter,
                                       variability=Fmi3Variability.tunable, start=0.5))
        self.register_variable(Int32("mode", causality=Fmi3Causality.parameter,
                                     variability=Fmi3Variability.tunable, start=0))

    def do_step(self, current_time, step_size):
        self.y = self.u
        if current_time + step_size > self.fail_at + 1e-9:
            if self.mode == 1:
                raise RuntimeError(f"ForeignFaulty3 gave up at t = {current_time:g}")
            if self.mode == 2:
                self.log(f"ForeignFaulty3 refuses the step at t = {current_time:g}",
                         Fmi3Status.error)
                return Fmi3StepResult(status=Fmi3Status.error)
        self.time = current_time + step_size
        return Fmi3StepResult()
