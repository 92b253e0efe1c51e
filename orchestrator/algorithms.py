"""The master algorithms: in what order the components step, and how one
communication step sets their inputs and calls doStep.

An algorithm is an object with

    name          what run.json and checkpoints record ("gauss-seidel", "jacobi")
    order(plan)   the names of plan.components, each once, in the order they step
                  (the master's schedule of step multiples keeps this order)
    step(due, t)  one communication step from t: `due` holds an entry for each
                  slave that steps at t, in that order

The master calls step() once per communication step; the slaves' loop is the
algorithm's own. An entry is the tuple (slave, dt, push, do_step, instance,
pull): the bound calls that loop needs, so that it looks up no attribute and
allocates nothing. dt is the slave's own step (its step multiple times the
communication step); push(t) sets the slave's connected inputs from the
master's value arrays; do_step(instance, t, dt, 1) is the raw fmi2DoStep
(fmi3DoStep: slave.Slave3); pull(t + dt) reads its outputs into the arrays. A
status above fmi2Warning raises slave.failure(slave.step_function, status, t).

Each algorithm writes its loop out (the push, doStep and status check repeat):
a shared helper would be one more Python call per slave per step.

REGISTRY names the algorithms that simulate(algorithm=NAME) and the command
line's --algorithm know; register() adds one. simulate() also takes an
algorithm object itself, registered or not.
"""
from __future__ import annotations

from .errors import OptionError

# The fields of a due entry, a plain tuple (a loop unpacks a plain tuple faster
# than a named one): what master.make_schedule puts in each.
DUE = ("slave", "dt", "push", "do_step", "instance", "pull")


def advance(slave, dt: float, push, do_step, instance, t: float) -> None:
    """One component's part of a communication step: set its inputs, doStep
    (noSetFMUStatePriorToCurrentPoint = true), and raise on an error status."""
    push(t)
    status = do_step(instance, t, dt, 1)
    if status > 1:
        raise slave.failure(slave.step_function, status, t)


class GaussSeidel:
    """Each component steps in the dependency order (graph.py: producers before the
    components whose outputs depend directly on them), its inputs set from the
    newest outputs just before its doStep."""
    name = "gauss-seidel"

    def order(self, plan) -> list[str]:
        return list(plan.order)

    def step(self, due, t: float) -> None:
        for slave, dt, push, do_step, instance, pull in due:
            advance(slave, dt, push, do_step, instance, t)
            pull(t + dt)


class Jacobi:
    """Every component sets its inputs from the outputs at t and steps; then all
    outputs are read (how ecos and libcosim step). The order changes no value."""
    name = "jacobi"

    def order(self, plan) -> list[str]:
        return list(plan.components)

    def step(self, due, t: float) -> None:
        for slave, dt, push, do_step, instance, pull in due:
            advance(slave, dt, push, do_step, instance, t)
        for slave, dt, push, do_step, instance, pull in due:
            pull(t + dt)


REGISTRY: dict[str, object] = {}


def register(algorithm, replace: bool = False):
    """Add an algorithm under its name (refused if the name is taken, unless replace)."""
    check(algorithm)
    if algorithm.name in REGISTRY and not replace:
        raise OptionError(f"algorithm {algorithm.name!r} is registered already")
    REGISTRY[algorithm.name] = algorithm
    return algorithm


def names() -> list[str]:
    return list(REGISTRY)


def check(algorithm) -> None:
    name = getattr(algorithm, "name", None)
    if not (isinstance(name, str) and name and callable(getattr(algorithm, "order", None))
            and callable(getattr(algorithm, "step", None))):
        raise OptionError(f"algorithm {algorithm!r} is neither a name ({', '.join(REGISTRY)}) "
                          "nor an object with a name, order(plan) and step(due, t)")


def get(algorithm):
    """The algorithm of a registered name, or the algorithm object given."""
    if isinstance(algorithm, str):
        try:
            return REGISTRY[algorithm]
        except KeyError:
            raise OptionError(f"algorithm {algorithm!r} is not one of "
                              f"{', '.join(REGISTRY)}") from None
    check(algorithm)
    return algorithm


def check_order(algorithm, plan) -> list[str]:
    """algorithm.order(plan), refused unless it names every component once."""
    order = list(algorithm.order(plan))
    if sorted(order) != sorted(plan.components):
        raise OptionError(f"algorithm {algorithm.name!r}: its order {order} does not name "
                          f"each component of {sorted(plan.components)} once")
    return order


register(GaussSeidel())
register(Jacobi())
