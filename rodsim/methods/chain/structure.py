"""The tree of ``modal_chain``: a rod graph cut at its clamped nodes into a forest of rigid
links hinged at the nodes (see ``rodsim.methods.chain.stepper`` for the method).

One link per edge, in tree order (parents first), plus a virtual link of length 0 at each
branching node (the node's own frame, so that the branches share the parent's half edge
instead of each counting it). Each link carries the data the kernels need: its parent, end
nodes, length, rest frame relative to the parent's, mass and section inertia, and the
joint stiffness diag(G J, E I_y, E I_z) / lambda_e of the rod length its joint stands for.

``build_chain`` refuses (``InputError``, with the fix) what the method cannot represent:
loops (closed chains of rods, or a rod clamped at two places), parts with no clamped
node, ``fix: position`` or ``fix: rotation`` constraints and trees of more than
``MAX_TREE_EDGES`` edges.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rodsim.errors import InputError
from rodsim.fem.sections import section_properties
from rodsim.geometry.graph import RodGraph

METHOD = "modal_chain"
MAX_TREE_EDGES = 1000  # dense joint-space eigenproblem per tree: (3 E)^2 memory, (3 E)^3 time


@dataclass(frozen=True, eq=False)
class RodChain:
    """A rod graph as a forest of rigid links, in tree order (parents first).

    A link per free node (the graph edge to its parent node) and a virtual link of length
    0 at each branching node (the node's own frame: its joint takes the parent's half
    edge, which all the branches share).

    Attributes (E links, N nodes, T trees):
        node_count: N.
        edge_source: (E,) the graph edge of each link, -1 for virtual ones;
            edge_reversed: (E,) bool, True where the link runs from the graph edge's node 1
            to its node 0.
        start, end: (E,) int64 the link's parent-side and child-side nodes.
        parent: (E,) int64 the link whose end is this one's start, -1 at a clamp.
        length: (E,) m.
        rest_frame: (E, 3, 3) columns: the link's local x (along it), y, z in world axes.
        relative: (E, 3, 3) C_e, the rest frame in the parent's rest frame (world at a
            clamp).
        joint_length: (E,) lambda_e, m; joint_stiffness: (E, 3) (G J, E I_y, E I_z) /
            lambda_e, N m / rad.
        edge_mass: (E,) kg; section_inertia: (E, 2) the weights of the local y and z axes'
            rates in the kinetic energy, rho I_z l and rho I_y l, kg m^2.
        tree_edges: (T + 1,) tree t owns links tree_edges[t]:tree_edges[t + 1].
        incoming: (N,) int64 the link that carries each node's loads and frame (the one
            ending there, the virtual one at a branching node), -1 at clamped nodes.
        first_child: (N,) int64 the one link starting at a node that is neither clamped
            nor branching, else -1.
        load_end: (E,) int64 the node whose loads each link carries, -1 for none (a real
            link ending at a branching node leaves them to the virtual one).
        rest_position: (N, 3) m; clamped: (N,) bool.
    """

    node_count: int
    edge_source: np.ndarray
    edge_reversed: np.ndarray
    start: np.ndarray
    end: np.ndarray
    parent: np.ndarray
    length: np.ndarray
    rest_frame: np.ndarray
    relative: np.ndarray
    joint_length: np.ndarray
    joint_stiffness: np.ndarray
    edge_mass: np.ndarray
    section_inertia: np.ndarray
    tree_edges: np.ndarray
    incoming: np.ndarray
    first_child: np.ndarray
    load_end: np.ndarray
    rest_position: np.ndarray
    clamped: np.ndarray

    @property
    def edge_count(self) -> int:
        return int(self.start.size)

    @property
    def tree_count(self) -> int:
        return int(self.tree_edges.size - 1)


def refuse(what: str) -> InputError:
    """The error of a graph ``modal_chain`` cannot take."""
    return InputError(f"method {METHOD}: {what}")


def _breadth_first(node_count: int, a: np.ndarray, b: np.ndarray,
                   root: int) -> tuple[np.ndarray, np.ndarray]:
    """(order, predecessor) of a breadth-first search from ``root`` over the undirected
    edges a[i]-b[i] of a graph of ``node_count`` nodes, each node's neighbours in the order
    of their indices: the nodes reached (int64), and (node_count,) each one's predecessor
    (-1: the root and the nodes not reached). Plain Python: at most a few thousand links
    reach this (``MAX_TREE_EDGES``), and scipy's import costs 0.2 s of a run's start."""
    ends, others = np.concatenate([a, b]), np.concatenate([b, a])
    sorter = np.lexsort((others, ends))
    neighbours = others[sorter].tolist()
    bounds = np.searchsorted(ends[sorter], np.arange(node_count + 1)).tolist()
    predecessor = [-1] * node_count
    seen = [False] * node_count
    seen[root] = True
    order = [root]
    for node in order:  # the list grows as it is read: the queue
        for other in neighbours[bounds[node]:bounds[node + 1]]:
            if not seen[other]:
                seen[other] = True
                predecessor[other] = node
                order.append(other)
    return np.array(order, dtype=np.int64), np.array(predecessor, dtype=np.int64)


def build_chain(graph: RodGraph, fixed_dof: np.ndarray) -> RodChain:
    """The forest of ``graph`` rooted at its clamped nodes (``fixed_dof`` (N, 6) all True).

    Raises ``InputError`` for what the method cannot represent (see the module docstring).
    """
    node_count = graph.node_count
    clamped = fixed_dof.all(axis=1)
    partial = fixed_dof.any(axis=1) & ~clamped
    if partial.any():
        raise refuse(f"node {int(np.flatnonzero(partial)[0])} is fixed in position or "
                      "rotation only; clamp it (fix: all) or use method modal_warping")
    if not clamped.any():
        raise refuse("the graph has no clamped node (fix: all) to hang its rods from; add "
                      "a constraint or use method modal_warping")
    edges = graph.edge_nodes.astype(np.int64)
    moving = np.flatnonzero(~(clamped[edges[:, 0]] & clamped[edges[:, 1]]))
    roots = np.flatnonzero(clamped)
    # A virtual node N joined to every clamped node: the rod graph is a forest hanging
    # from the clamps exactly when this graph is a tree.
    rows = np.concatenate([edges[moving, 0], np.full(roots.size, node_count)])
    cols = np.concatenate([edges[moving, 1], roots])
    order, predecessor = _breadth_first(node_count + 1, rows, cols, node_count)
    unreached = np.setdiff1d(np.arange(node_count), order)
    if unreached.size:
        raise refuse(f"node {int(unreached[0])} is on a part of the graph with no clamped "
                      "node; clamp a node of every part or use method modal_warping")
    a, b = edges[moving, 0], edges[moving, 1]
    is_tree = (predecessor[a] == b) | (predecessor[b] == a)
    if moving.size != node_count - roots.size or not is_tree.all():
        loop = int(moving[np.flatnonzero(~is_tree)[0]]) if not is_tree.all() else int(
            moving[0])
        u, v = edges[loop]
        raise refuse(f"the rods form a closed loop (edge {loop}, nodes {u}-{v}, closes it; "
                      "a rod clamped at both ends is one too); it handles lines and trees "
                      "only: use method modal_warping")
    # Links: one per free node, from its predecessor; order by tree, then breadth first.
    rank = np.empty(node_count + 1, dtype=np.int64)
    rank[order] = np.arange(order.size)
    free = np.flatnonzero(~clamped)
    child = free[np.argsort(rank[free], kind="stable")]
    start = predecessor[child].astype(np.int64)
    # Each free node's tree is that of its branch's top, the free node hung from a clamp.
    top = np.arange(node_count)
    for node in child.tolist():  # parents first
        above = int(predecessor[node])
        if not clamped[above]:
            top[node] = top[above]
    _, label = np.unique(top[free], return_inverse=True)
    node_tree = np.full(node_count, -1, dtype=np.int64)
    node_tree[free] = label
    # Trees numbered by their first link; links stay breadth first inside a tree.
    first_rank = np.full(label.max() + 1, np.iinfo(np.int64).max)
    np.minimum.at(first_rank, label, rank[free])
    renumber = np.empty_like(first_rank)
    renumber[np.argsort(first_rank, kind="stable")] = np.arange(first_rank.size)
    tree_of_child = renumber[node_tree[child]]
    # The graph edge of each real link and its orientation.
    key = np.minimum(edges[:, 0], edges[:, 1]) * node_count + np.maximum(edges[:, 0],
                                                                          edges[:, 1])
    sorter = np.argsort(key)
    wanted = np.minimum(start, child) * node_count + np.maximum(start, child)
    real_source = sorter[np.searchsorted(key, wanted, sorter=sorter)]
    # A virtual link of length 0 at each branching node: its joint stands for the parent's
    # half edge, shared by all the branches (a joint per branch would count it once each).
    children = np.bincount(start, minlength=node_count)
    branching = (children >= 2) & ~clamped
    hub = np.flatnonzero(branching)
    is_virtual = np.concatenate([np.zeros(child.size, bool), np.ones(hub.size, bool)])
    start = np.concatenate([start, hub])
    end = np.concatenate([child, hub])
    tree_of = np.concatenate([tree_of_child, renumber[node_tree[hub]]])
    arrangement = np.lexsort((rank[end] + 0.5 * is_virtual, tree_of))
    start, end, tree_of, is_virtual = (start[arrangement], end[arrangement],
                                       tree_of[arrangement], is_virtual[arrangement])
    source = np.full(end.size, -1, dtype=np.int64)
    source[~is_virtual] = np.concatenate([real_source, np.zeros(hub.size, np.int64)])[
        arrangement][~is_virtual]
    tree_edges = np.searchsorted(tree_of, np.arange(first_rank.size + 1))
    sizes = np.diff(tree_edges)
    if sizes.max() > MAX_TREE_EDGES:
        raise refuse(f"a tree of {int(sizes.max())} rods is more than the {MAX_TREE_EDGES} "
                      "it solves for its modes; use method modal_warping")
    edge_count = end.size
    index = np.arange(edge_count)
    real_incoming = np.full(node_count, -1, dtype=np.int64)
    real_incoming[end[~is_virtual]] = index[~is_virtual]
    incoming = real_incoming.copy()  # the link that carries each node's loads
    incoming[end[is_virtual]] = index[is_virtual]
    parent = np.where(is_virtual, real_incoming[start], incoming[start])
    has_parent = parent >= 0
    reversed_ = np.zeros(edge_count, bool)
    reversed_[~is_virtual] = edges[source[~is_virtual], 0] != start[~is_virtual]
    frame = np.empty((edge_count, 3, 3))
    frame[~is_virtual] = np.transpose(graph.edge_frame[source[~is_virtual]], (0, 2, 1))
    # A link running against its edge: turn the frame half a turn about local z.
    frame[reversed_, :, :2] *= -1.0
    frame[is_virtual] = frame[parent[is_virtual]]  # parents come first: already set
    relative = frame.copy()
    relative[has_parent] = np.einsum("eji,ejk->eik", frame[parent[has_parent]],
                                     frame[has_parent])
    length = np.linalg.norm(graph.node_position[end] - graph.node_position[start], axis=1)
    first_child = np.full(node_count, -1, dtype=np.int64)
    single = ~is_virtual & (children[start] == 1) & ~clamped[start]
    first_child[start[single]] = index[single]
    leaf = ~is_virtual & (children[end] == 0)
    # Joint lengths: the half edges beside each joint; the last half edge of a free end
    # goes to the joint before it.
    joint_length = np.where(is_virtual, 0.0, 0.5 * length) + np.where(leaf, 0.5 * length,
                                                                        0.0)
    shares_parent = has_parent & (is_virtual | ~branching[start])
    joint_length[shares_parent] += 0.5 * length[parent[shares_parent]]
    section = section_properties(graph.section)
    material = graph.material
    rigidity = [material.shear_modulus * section.torsion_constant,
                material.youngs_modulus * section.second_moment_y,
                material.youngs_modulus * section.second_moment_z]
    joint_stiffness = np.outer(1.0 / joint_length, rigidity)
    density = material.density
    inertia = np.outer(length, [density * section.second_moment_z,
                                density * section.second_moment_y])
    # A junction's own section inertia (half its parent edge's): without it, turning the
    # virtual link one way and every branch back about its own axis would move nothing.
    inertia[is_virtual] = 0.5 * inertia[parent[is_virtual]]
    load_end = np.where(is_virtual | ~branching[end], end, -1)
    return RodChain(
        node_count=node_count, edge_source=source, edge_reversed=reversed_, start=start,
        end=end, parent=parent, length=length, rest_frame=np.ascontiguousarray(frame),
        relative=np.ascontiguousarray(relative), joint_length=joint_length,
        joint_stiffness=joint_stiffness, edge_mass=density * section.area * length,
        section_inertia=inertia, tree_edges=tree_edges.astype(np.int64), incoming=incoming,
        first_child=first_child, load_end=load_end.astype(np.int64),
        rest_position=np.ascontiguousarray(graph.node_position, dtype=np.float64),
        clamped=clamped)
