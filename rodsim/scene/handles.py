"""Handles: constrained node sets that each follow a prescribed motion of their own (two
hands on a rope, one end turned while the other is held). The scene's ``support:`` is the
special case of one motion carrying every constrained node, in the body's frame."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rodsim.config.scenario import ScenarioConfig
from rodsim.errors import InputError
from rodsim.scene.loads import select_scenario_nodes
from rodsim.scene.supports import support_motion

# The methods that move node sets on their own: the full model prescribes them in the world.
HANDLE_METHODS = ("nonlinear_full",)


@dataclass(frozen=True, eq=False)
class Handle:
    """``nodes`` (n,) int64 carried rigidly by ``motion`` (``scene.supports``' kinds: a
    point at x0 at rest is at Q (x0 - pivot) + pivot + offset); only their fixed DOFs
    follow it (a ``fix: position`` node turns freely)."""

    nodes: np.ndarray
    motion: object


def build_handles(scenario: ScenarioConfig, graph, fixed_dof: np.ndarray
                  ) -> tuple[Handle, ...]:
    """The scenario's ``handles:`` on ``graph`` with fixed DOFs (N, 6) bool. Raises
    ``InputError`` (one line naming the handle and the fix) for a method without handles,
    a handle on an unconstrained node and a node two handles claim (a selection of no node
    is refused where it is read or selected, handles in a static analysis where the
    scenario is read)."""
    if not scenario.handles:
        return ()
    first = f"{scenario.source}: {scenario.handles[0].key_path}"
    if scenario.method not in HANDLE_METHODS:
        raise InputError(f"{first}: method {scenario.method} moves no node set on its own; use "
                         f"method: {' or '.join(HANDLE_METHODS)}, or support: for one base")
    owner = np.full(graph.node_count, -1, dtype=np.int64)
    handles = []
    for index, config in enumerate(scenario.handles):
        where = f"{scenario.source}: {config.key_path}"
        nodes = select_scenario_nodes(config, graph, source=scenario.source)  # not empty
        loose = nodes[~fixed_dof[nodes].any(axis=1)]
        if loose.size:
            raise InputError(f"{where}: node {int(loose[0])} is not constrained in the graph; "
                             "a handle moves constrained nodes: add a constraint for it "
                             "(fix: position or all)")
        claimed = nodes[owner[nodes] >= 0]
        if claimed.size:
            node = int(claimed[0])
            raise InputError(f"{where}: node {node} is also moved by handles[{owner[node]}]; "
                             "give each node to one handle")
        owner[nodes] = index
        handles.append(Handle(nodes=nodes, motion=support_motion(config.motion)))
    return tuple(handles)
