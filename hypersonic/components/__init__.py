"""The components of the closed loop, each specified once (pure Python, no FMI).

    base        Component, the base of a spec; ComponentError
    ports       Port, the declaration of one input, output or parameter
    units       the unit of every named signal the components exchange
    plant       the vehicle, eq. (1)                    (hypersonic.vehicle.plant)
    controller  the adaptive inner loop, eqs. (3)-(4)    (hypersonic.laws.controller)
    guidance    the reference and the adaptive guidance (hypersonic.laws.reference,
                hypersonic.laws.guidance)
    hedging     the reference with pseudo-control hedging, a baseline that
                replaces the guidance                  (hypersonic.laws.hedging)
    loop        Diagram: components wired by port name, stepped in one process
                on the master's schedule (the monolithic reference's loop)

A spec declares its ports, parameters and state and implements setup(),
compute_outputs() and step(t, dt). The FMUs (fmus/*/*.py, over
fmus.framework.slave.spec_slave) and the monolithic references
(hypersonic.closed_loop, over loop.Diagram) are thin users of the same specs. This package
imports the specs lazily (import hypersonic.components.plant): an FMU bundles
only the modules it imports.
"""
