"""The system as a graph: algebraic loops and the Gauss-Seidel order.

Variable graph: one node per port ("instance.variable"); an edge for every
connection (output -> input) and for every declared direct dependency inside
an FMU (input -> output, from ModelStructure/Outputs; an output that declares
nothing depends on every input). A cycle in it is an algebraic loop.

Component graph: an edge A -> B when an output of A feeds an input of B that
some output of B depends on directly: B must step after A in Gauss-Seidel
order, so that B's outputs are computed from A's fresh outputs. Components
whose outputs do not depend on their inputs (integrators, plants) impose no
order on their producers.
"""
from __future__ import annotations

import graphlib

from .errors import AlgebraicLoopError
from .ssp import Connection
from .variables import Interface


def variable_graph(interfaces: dict[str, Interface],
                   connections: list[Connection]) -> dict[str, list[str]]:
    graph: dict[str, list[str]] = {}
    for instance, interface in interfaces.items():
        for output in interface.outputs:
            target = f"{instance}.{output.name}"
            graph.setdefault(target, [])
            for name in interface.depends_on(output):
                graph.setdefault(f"{instance}.{name}", []).append(target)
    for c in connections:
        graph.setdefault(c.start, []).append(c.end)
        graph.setdefault(c.end, [])
    return graph


def find_cycle(graph: dict[str, list[str]]) -> list[str] | None:
    """One cycle of the graph as a list of nodes (first node repeated last), or None."""
    white, grey, black = 0, 1, 2
    color = {node: white for node in graph}
    for root in graph:
        if color[root] != white:
            continue
        path = [root]
        stack = [iter(graph[root])]
        color[root] = grey
        while stack:
            child = next(stack[-1], None)
            if child is None:
                color[path.pop()] = black
                stack.pop()
            elif color.get(child, white) == grey:
                return path[path.index(child):] + [child]
            elif color.get(child, white) == white:
                color[child] = grey
                path.append(child)
                stack.append(iter(graph.get(child, [])))
    return None


def check_algebraic_loops(interfaces: dict[str, Interface],
                          connections: list[Connection]) -> None:
    cycle = find_cycle(variable_graph(interfaces, connections))
    if cycle:
        component, _, variable = cycle[0].partition(".")
        raise AlgebraicLoopError("algebraic loop: " + " -> ".join(cycle)
                                 + " (outputs depend directly on themselves)",
                                 component, variable)


def component_graph(interfaces: dict[str, Interface],
                    connections: list[Connection]) -> dict[str, set[str]]:
    feedthrough = {
        instance: {name for o in interface.outputs for name in interface.depends_on(o)}
        for instance, interface in interfaces.items()
    }
    graph: dict[str, set[str]] = {name: set() for name in interfaces}
    for c in connections:
        if c.start_element != c.end_element and c.end_connector in feedthrough[c.end_element]:
            graph[c.start_element].add(c.end_element)
    return graph


def strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components (in reverse topological order)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    result: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for child in sorted(graph[node], key=list(graph).index):
            if child not in index:
                visit(child)
                low[node] = min(low[node], low[child])
            elif child in on_stack:
                low[node] = min(low[node], index[child])
        if low[node] == index[node]:
            group = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                group.append(member)
                if member == node:
                    break
            result.append(group)

    for node in graph:
        if node not in index:
            visit(node)
    return result


def gauss_seidel_order(interfaces: dict[str, Interface],
                       connections: list[Connection]) -> list[str]:
    """Components in stepping order: producers before feedthrough consumers.

    Ties (and members of a component-level cycle, which is not an algebraic
    loop once check_algebraic_loops passed) keep the declaration order.
    """
    graph = component_graph(interfaces, connections)
    declared = list(interfaces)
    groups = strongly_connected(graph)
    group_of = {m: i for i, g in enumerate(groups) for m in g}
    successors: dict[int, set[int]] = {i: set() for i in range(len(groups))}
    for a, targets in graph.items():
        for b in targets:
            if group_of[a] != group_of[b]:
                successors[group_of[a]].add(group_of[b])
    first = {i: min(declared.index(m) for m in g) for i, g in enumerate(groups)}
    # Kahn's order of the groups (graphlib), the first declared of those ready first
    sorter = graphlib.TopologicalSorter({i: set() for i in successors})
    for a, targets in successors.items():
        for b in targets:
            sorter.add(b, a)
    sorter.prepare()
    ready: list[int] = []
    order: list[str] = []
    while sorter.is_active():
        ready = sorted([*ready, *sorter.get_ready()], key=first.get)
        i = ready.pop(0)
        order += sorted(groups[i], key=declared.index)
        sorter.done(i)
    return order
