"""``modal_chain``: a geometrically exact reduced method for lines and trees of rods.

Why: modal warping solves a linear model in the nodes' frames, so its bending moments use
the undeformed lever arms; no mode count fixes that (about 5.5% of the length at the
paper rod's tip under 9.8 m/s^2). Here the kinematics are exact and only the strains are
small.

The model. The rod graph, cut into a forest at its clamped nodes (``fix: all``), is a
tree of rigid links, one per edge, hinged at the nodes (plus a virtual link of length 0 at
each branching node, the node's own frame, so that the branches share the parent's half
edge instead of each counting it). Each link carries the rotation vector theta_e of its
frame relative to its parent's (times the rest-state relative rotation; see
``rodsim.chain_kernels``), so positions follow by forward kinematics along the tree:
lengths are exact and large rotations cost nothing in accuracy. Energies:

- elastic: 1/2 sum_e theta_e^T diag(G J, E I_y, E I_z) theta_e / lambda_e in the link's
  principal axes, lambda_e the rod length the joint stands for: the half edges beside it,
  plus the last half edge at a free end (quadratic in theta: the joint rotation vector is
  the same in both adjacent frames);
- kinetic: each link's exact rigid-body energy: its mass rho A l spread evenly
  (m/6 [[2, 1], [1, 2]] on its two nodes) plus the rotary inertia of its section about
  all three axes (twist rho I_p l; the bending part is the Rayleigh correction, tiny);
- loads: world node forces and moments (gravity as the link weights on their nodes, the
  consistent nodal load without its moments), follower loads turned by the frame of the
  link that carries the node; Rayleigh damping C = mass M(q) + stiffness K.

Reduction. theta = Theta q with, per tree, the lowest ``mode_count`` vibration modes of
the chain linearized at rest (K Theta = M0 Theta Lambda in joint space, M0 = J0^T M J0;
a degenerate pair cut by the count is kept whole; by default the modes file's count)
plus the static shapes K^-1 J0^T F of the scenario's load patterns (a Ritz basis,
re-diagonalized), so the linear static response of every load is in the basis. The
reduced stiffness stays the constant diagonal Lambda; the mass M(q) = J(q)^T M J(q), the
velocity terms and the loads are exact. Measured on the paper rod: 8 modes plus gravity's
shape settle as close to the elastica as every joint DOF (93) does, 5e-4 L.

Time stepping: generalized-alpha (Chung and Hulbert) on the reduced coordinates with the
spectral radius ``solver.spectral_radius`` (0.5 by default: the modes dt does not resolve
are damped out; 1 is the energy-conserving average-acceleration rule). Each step solves
for its acceleration by Newton iterations on the exact residual (``solver.tolerance``;
at most ``solver.iterations`` updates, ``iterations_per_step`` counts the residual
evaluations), from the acceleration extrapolated from the last two steps
(``State.previous_q_ddot``). The matrix holds the inertia, damping, gyroscopic, elastic
and geometric terms and is renewed while convergence is slow (an update shrinking the
residual less than tenfold, ``REFRESH``); between renewals it is carried from step
to step (inverted, in ``State.solver_matrix``, so that a resumed run repeats the
uninterrupted one) and corrected by Broyden's secant updates; updates are shortened where
they would turn a joint far or fail to lower the residual; a step that still does not
converge is redone as two half steps (down to dt / 2^MAX_SPLIT; measured: needed only by
the joint-space and 16-mode variants under sudden tip loads, never by the default basis
on the paper cases). Under loads constant in time the steps are computed up to
``BLOCK_STEPS`` (within ``BLOCK_BYTES``) at a time in one compiled call, the same
arithmetic as one call per step (what costs is then the Newton iterations, not the Python
around them). The settled state solves the static equations exactly, so it does not
depend on dt. ``State.q``, ``q_dot`` and ``q_ddot`` hold the reduced coordinates, their
rates and the generalized-alpha acceleration, each (mode_count,).

Refused (``InputError``, with the fix): graphs with loops (closed chains of rods, or a
rod clamped at two places), parts with no clamped node, ``fix: position`` or
``fix: rotation`` constraints, moving supports and trees of more than
``MAX_TREE_EDGES`` edges: use ``modal_warping`` for those.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg
from scipy import sparse
from scipy.sparse import csgraph

from rodsim import chain_kernels as kernels
from rodsim.dynamics import State
from rodsim.errors import InputError
from rodsim.graph import RodGraph
from rodsim.rotations import exp_map, log_map
from rodsim.sections import section_properties

METHOD = "modal_chain"
MAX_TREE_EDGES = 1000  # dense joint-space eigenproblem per tree: (3 E)^2 memory, (3 E)^3 time
_DEGENERATE = 1e-6  # relative eigenvalue gap below which two modes are one degenerate pair
_RITZ_DROP = 1e-6  # static shapes already in the span of the modes (relative M-norm)
REFRESH = 0.1  # renew the Newton matrix when an iteration shrinks the residual less than
# tenfold (a renewal costs ~20 residuals; paper rod, 10 s at dt = 1/30: 0.057 renewals and
# 3.64 residuals a step, 5% faster than 20-fold: 0.093 and 3.49)
MAX_TURN = 0.5  # rad: the largest joint turn of one Newton update
MAX_SPLIT = 4  # a step that does not converge is split in halves down to dt / 2^MAX_SPLIT
BLOCK_STEPS = 32  # steps computed ahead in one compiled call (constant loads)
BLOCK_BYTES = 16 * 2**20  # and no more than fit in this (states, matrices, positions)


# -- the tree ---------------------------------------------------------------------------------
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


def _refuse(what: str) -> InputError:
    return InputError(f"method {METHOD}: {what}")


def build_chain(graph: RodGraph, fixed_dof: np.ndarray) -> RodChain:
    """The forest of ``graph`` rooted at its clamped nodes (``fixed_dof`` (N, 6) all True).

    Raises ``InputError`` for what the method cannot represent (see the module docstring).
    """
    node_count = graph.node_count
    clamped = fixed_dof.all(axis=1)
    partial = fixed_dof.any(axis=1) & ~clamped
    if partial.any():
        raise _refuse(f"node {int(np.flatnonzero(partial)[0])} is fixed in position or "
                      "rotation only; clamp it (fix: all) or use method modal_warping")
    if not clamped.any():
        raise _refuse("the graph has no clamped node (fix: all) to hang its rods from; add "
                      "a constraint or use method modal_warping")
    edges = graph.edge_nodes.astype(np.int64)
    moving = np.flatnonzero(~(clamped[edges[:, 0]] & clamped[edges[:, 1]]))
    roots = np.flatnonzero(clamped)
    # A virtual node N joined to every clamped node: the rod graph is a forest hanging
    # from the clamps exactly when this graph is a tree.
    rows = np.concatenate([edges[moving, 0], np.full(roots.size, node_count)])
    cols = np.concatenate([edges[moving, 1], roots])
    adjacency = sparse.coo_matrix((np.ones(rows.size), (rows, cols)),
                                  shape=(node_count + 1, node_count + 1)).tocsr()
    order, predecessor = csgraph.breadth_first_order(adjacency, node_count, directed=False,
                                                     return_predecessors=True)
    unreached = np.setdiff1d(np.arange(node_count), order)
    if unreached.size:
        raise _refuse(f"node {int(unreached[0])} is on a part of the graph with no clamped "
                      "node; clamp a node of every part or use method modal_warping")
    a, b = edges[moving, 0], edges[moving, 1]
    is_tree = (predecessor[a] == b) | (predecessor[b] == a)
    if moving.size != node_count - roots.size or not is_tree.all():
        loop = int(moving[np.flatnonzero(~is_tree)[0]]) if not is_tree.all() else int(
            moving[0])
        u, v = edges[loop]
        raise _refuse(f"the rods form a closed loop (edge {loop}, nodes {u}-{v}, closes it; "
                      "a rod clamped at both ends is one too); it handles lines and trees "
                      "only: use method modal_warping")
    # Links: one per free node, from its predecessor; order by tree, then breadth first.
    rank = np.empty(node_count + 1, dtype=np.int64)
    rank[order] = np.arange(order.size)
    free = np.flatnonzero(~clamped)
    child = free[np.argsort(rank[free], kind="stable")]
    start = predecessor[child].astype(np.int64)
    tree_graph = sparse.coo_matrix(
        (np.ones(child.size), (child, start)), shape=(node_count, node_count)).tocsr()
    tree_graph = tree_graph[~clamped][:, ~clamped]
    _, label = csgraph.connected_components(tree_graph, directed=False)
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
        raise _refuse(f"a tree of {int(sizes.max())} rods is more than the {MAX_TREE_EDGES} "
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


# -- the reduced basis ----------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ChainBasis:
    """theta = Theta q per tree.

    Attributes:
        theta: (E, 3, m_max) joint rotation (rad) per unit reduced coordinate; edge e of
            tree t uses its first m_t columns, the coordinates tree_modes[t]:
            tree_modes[t + 1].
        eigenvalue: (M,) 1/s^2, the reduced stiffness (mass-normalized at rest).
        tree_modes: (T + 1,) int64.
        vibration_count: (T,) how many of each tree's coordinates are vibration modes (the
            rest are the loads' static shapes, re-diagonalized with them).
    """

    theta: np.ndarray
    eigenvalue: np.ndarray
    tree_modes: np.ndarray
    vibration_count: np.ndarray

    @property
    def mode_count(self) -> int:
        return int(self.eigenvalue.size)


def _joint_space(chain: RodChain) -> tuple[np.ndarray, np.ndarray]:
    """(theta (E, 3, 3 E_max), tree_modes): every joint DOF a coordinate, tree by tree."""
    sizes = np.diff(chain.tree_edges)
    width = 3 * int(sizes.max())
    theta = np.zeros((chain.edge_count, 3, width))
    local = np.arange(chain.edge_count) - np.repeat(chain.tree_edges[:-1], sizes)
    for axis in range(3):
        theta[np.arange(chain.edge_count), axis, 3 * local + axis] = 1.0
    return theta, np.concatenate([[0], np.cumsum(3 * sizes)]).astype(np.int64)


def _rest_state(chain: RodChain, theta: np.ndarray, tree_modes: np.ndarray):
    """pose() outputs at q = 0."""
    edges, nodes = chain.edge_count, chain.node_count
    out = (np.empty((nodes, 3)), np.empty((edges, 3, 3)), np.empty((edges, 3, 3)),
           np.empty((edges, 3, 3)), np.empty((edges, 3)), np.empty((edges, 5)))
    kernels.pose(chain.parent, chain.start, chain.end, chain.length, chain.relative, theta,
                 chain.tree_edges, tree_modes, np.zeros(int(tree_modes[-1])),
                 chain.rest_position, *out)
    return out


def _canonical_signs(vectors: np.ndarray) -> np.ndarray:
    """Columns with their largest entry positive (modes that do not flip between runs)."""
    index = np.argmax(np.abs(vectors), axis=0)
    return vectors * np.sign(vectors[index, np.arange(vectors.shape[1])])


def chain_modes(chain: RodChain, mode_count: int | None, *,
                load_patterns: tuple[np.ndarray, ...] = ()) -> ChainBasis:
    """The reduced basis of the module docstring.

    ``mode_count``: vibration modes per tree (None: every joint DOF, no reduction).
    ``load_patterns``: (N, 6) nodal loads (force N, moment N m) in world axes at rest whose
    static shapes join the basis.
    """
    theta, tree_modes = _joint_space(chain)
    position, frame, base, joint, rotation, coefficient = _rest_state(chain, theta, tree_modes)
    trees, width = chain.tree_count, theta.shape[2]
    axis = np.zeros((chain.edge_count, 3, width))
    omega = np.zeros_like(axis)
    node_jacobian = np.zeros((chain.node_count, 3, width))
    frame_jacobian = np.zeros((chain.edge_count, 2, 3, width))
    kernels.jacobian(chain.parent, chain.start, chain.end, chain.length, theta,
                     chain.tree_edges, tree_modes, frame, joint, axis, omega, node_jacobian,
                     frame_jacobian)
    mass = np.zeros((trees, width, width))
    kernels.mass_matrix(chain.start, chain.end, chain.edge_mass, chain.section_inertia,
                        chain.tree_edges, tree_modes, node_jacobian, frame_jacobian, mass)
    statics = []
    moment_sum, force_sum = np.empty((chain.edge_count, 3)), np.empty((chain.edge_count, 3))
    for pattern in load_patterns:
        generalized = np.empty(int(tree_modes[-1]))
        kernels.generalized(chain.parent, chain.start, chain.end, chain.load_end, theta,
                            chain.tree_edges, tree_modes, position, frame, joint,
                            np.ascontiguousarray(pattern[:, :3]),
                            np.zeros((chain.edge_count, 2, 3)),
                            np.ascontiguousarray(pattern[:, 3:]), generalized, force_sum,
                            moment_sum)
        statics.append(generalized)
    stiffness = chain.joint_stiffness  # (E, 3): joint space K is diagonal
    blocks, values, vibration = [], [], []
    for tree in range(trees):
        edges = slice(chain.tree_edges[tree], chain.tree_edges[tree + 1])
        size = 3 * (edges.stop - edges.start)
        k_diag = stiffness[edges].ravel()
        m_tree = mass[tree, :size, :size]
        eigenvalue, vectors = scipy.linalg.eigh(np.diag(k_diag), m_tree)
        count = size if mode_count is None else min(int(mode_count), size)
        while count < size and eigenvalue[count] <= eigenvalue[count - 1] * (1 + _DEGENERATE):
            count += 1  # keep a degenerate pair (a round rod's two bending planes) whole
        basis = vectors[:, :count]
        extra = [s[tree_modes[tree]:tree_modes[tree + 1]] / k_diag for s in statics]
        extra = [shape for shape in extra if np.any(shape)]
        if extra and count < size:
            basis, eigenvalue_t = _ritz(basis, extra, k_diag, m_tree)
        else:
            eigenvalue_t = eigenvalue[:count]
        basis = _canonical_signs(basis)
        blocks.append(basis.reshape(edges.stop - edges.start, 3, -1))
        values.append(eigenvalue_t)
        vibration.append(count)
    sizes = np.array([block.shape[2] for block in blocks])
    out = np.zeros((chain.edge_count, 3, int(sizes.max())))
    for tree, block in enumerate(blocks):
        out[chain.tree_edges[tree]:chain.tree_edges[tree + 1], :, :block.shape[2]] = block
    return ChainBasis(theta=out, eigenvalue=np.concatenate(values),
                      tree_modes=np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
                      vibration_count=np.array(vibration))


def _ritz(modes: np.ndarray, shapes: list[np.ndarray], k_diag: np.ndarray,
          mass: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rayleigh-Ritz on span(modes, shapes) with ``modes`` (n, m) M-orthonormal: (basis
    (n, r) M-orthonormal and K-diagonal, its eigenvalues (r,) ascending). Each shape is
    M-orthogonalized against what comes before it (twice, for rounding) and dropped when
    less than _RITZ_DROP of it is left."""
    basis = [modes[:, k] for k in range(modes.shape[1])]
    for shape in shapes:
        size = math.sqrt(shape @ mass @ shape)
        vector = shape / size
        for _ in range(2):
            for other in basis:
                vector = vector - (other @ mass @ vector) * other
        left = math.sqrt(max(vector @ mass @ vector, 0.0))
        if left > _RITZ_DROP:
            basis.append(vector / left)
    orthonormal = np.column_stack(basis)
    reduced = orthonormal.T @ (k_diag[:, None] * orthonormal)
    eigenvalue, mixing = np.linalg.eigh(0.5 * (reduced + reduced.T))
    return orthonormal @ mixing, eigenvalue


# -- what a state looks like ------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ChainPose:
    """The chain at one state: node positions (N, 3) m, link frames (E, 3, 3) (columns),
    joint rotation vectors (E, 3) rad, and the kernels' joint data; node velocities (N, 3)
    m/s and the links' axis rates (E, 2, 3) 1/s when asked for."""

    position: np.ndarray
    frame: np.ndarray
    rotation: np.ndarray
    base: np.ndarray
    joint: np.ndarray
    coefficient: np.ndarray
    node_velocity: np.ndarray | None = None
    frame_velocity: np.ndarray | None = None


def node_rotations(chain: RodChain, pose: ChainPose) -> np.ndarray:
    """(N, 3) rotation vectors of the node frames, rad: identity at clamped nodes, the
    rotation of the incoming link at free ends and of the virtual link at branching nodes,
    halfway through the joint to the next link elsewhere (Q_c exp(-theta_c / 2) Q_c0^T)."""
    rotation = np.zeros((chain.node_count, 3))
    free = ~chain.clamped
    child = chain.first_child
    inner = free & (child >= 0)
    tip = free & (child < 0)  # free ends, and branching nodes (their virtual link)
    if inner.any():
        c = child[inner]
        turn = pose.frame[c] @ exp_map(-0.5 * pose.rotation[c]) @ np.swapaxes(
            chain.rest_frame[c], 1, 2)
        rotation[inner] = log_map(turn)
    if tip.any():
        e = chain.incoming[tip]
        rotation[tip] = log_map(pose.frame[e] @ np.swapaxes(chain.rest_frame[e], 1, 2))
    return rotation


# -- the stepper ------------------------------------------------------------------------------
def generalized_alpha(spectral_radius: float) -> tuple[float, float, float, float]:
    """(alpha_m, alpha_f, beta, gamma) of Chung and Hulbert's method for rho_inf."""
    rho = float(spectral_radius)
    alpha_m = (2.0 * rho - 1.0) / (rho + 1.0)
    alpha_f = rho / (rho + 1.0)
    gamma = 0.5 - alpha_m + alpha_f
    return alpha_m, alpha_f, 0.25 * (1.0 - alpha_m + alpha_f) ** 2, gamma


class ChainStepper:
    """``modal_chain`` bound to one model (a ``dynamics.Model`` with its ``graph``).

    ``mode_count``: vibration modes per tree (default: the modal basis' count);
    ``joint_space=True`` keeps every joint DOF instead. ``static_shapes``: add the loads'
    static shapes to the basis.
    """

    method = METHOD

    def __init__(self, model, *, mode_count: int | None = None, joint_space: bool = False,
                 static_shapes: bool = True) -> None:
        graph = getattr(model, "graph", None)
        if graph is None:
            raise ValueError(f"{METHOD} needs the model's graph")
        forcing = model.forcing
        if forcing.motion is not None:
            raise _refuse("moving supports are not supported; drop support: or use method "
                          "modal_warping")
        self.model = model
        self.dt = float(model.dt)
        self.chain = chain = build_chain(graph, model.basis.fixed_dof)
        # Gravity acts as the links' weights on their nodes: the consistent load's forces
        # without its (Hermite) end moments, which rigid links do not have.
        world_values = np.array(forcing.world_values, dtype=np.float64)
        load = forcing.gravity_load
        if np.any(forcing.gravity) and world_values.shape[0] and np.array_equal(
                world_values[0], load[forcing.world_nodes]):
            world_values[0, :, 3:] = 0.0
        gravity_load = load.copy()
        gravity_load[:, 3:] = 0.0
        self.forcing = replace(forcing, gravity_load=gravity_load)  # for the gravity energy
        self.world_values = world_values
        self.rest = chain.rest_position
        patterns = []
        for nodes, values in ((forcing.world_nodes, world_values),
                              (forcing.node_nodes, forcing.node_values)):
            for pattern in values:
                full = np.zeros((chain.node_count, 6))
                np.add.at(full, nodes, pattern)
                full[chain.clamped] = 0.0
                if np.any(full):
                    patterns.append(full)
        count = None if joint_space else (model.basis.mode_count if mode_count is None
                                          else mode_count)
        self.basis = chain_modes(chain, count,
                                 load_patterns=tuple(patterns) if static_shapes else ())
        self.mode_count = self.basis.mode_count
        self.alpha_m, self.alpha_f, self.beta, self.gamma = generalized_alpha(
            model.solver.spectral_radius)
        self.solver = model.solver
        self.damping = model.damping
        self._has_follower = forcing.node_values.shape[0] > 0
        self._load_key = self._load_value = None
        self._cache_key = self._cache_value = None
        # The block of steps computed ahead: (state before, state after, positions after,
        # residual evaluations, matrices built) per step; the next to hand out; the last
        # state; the steps simulate still plans (0: unknown) and the next unplanned size.
        self._block, self._block_index, self._block_last = None, 0, None
        self._planned, self._block_size = 0, 1
        self._kinetic = None
        self.block_steps = BLOCK_STEPS  # 1: step by step (the reference the tests compare with)
        self.unconverged_steps = 0
        self.iteration_count = 0
        self.refresh = REFRESH
        self.max_turn = MAX_TURN
        basis = self.basis
        self._structure = (chain.parent, chain.start, chain.end, chain.load_end, chain.length,
                           chain.relative, chain.rest_frame, basis.theta, chain.tree_edges,
                           basis.tree_modes, basis.eigenvalue, chain.edge_mass,
                           chain.section_inertia, chain.rest_position)
        self._work = np.empty(kernels.work_size(chain.node_count, chain.edge_count,
                                                self.mode_count))
        width = basis.theta.shape[2]
        # Stand-ins of the same types for an absent matrix and positions (one compiled step).
        self._no_matrix = np.zeros((chain.tree_count, width, width))
        self._no_position = np.zeros((chain.node_count, 3))
        self._no_acceleration = np.zeros(self.basis.mode_count)
        self.matrix_count = 0
        values = {"alpha_m": self.alpha_m, "alpha_f": self.alpha_f, "beta": self.beta,
                  "gamma": self.gamma, "mass_damping": self.damping.mass,
                  "stiffness_damping": self.damping.stiffness,
                  "tolerance": self.solver.tolerance, "refresh": self.refresh,
                  "max_turn": self.max_turn}
        self.settings = np.array([values[name] for name in kernels.SETTINGS])
        self._steady_loads = forcing.steady  # the loads are then computed once

    # -- loads ----------------------------------------------------------------------------------
    def loads(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(force (N, 3) N and moment (N, 3) N m in world axes, follower loads (N, 6) in
        the node frames) at time t."""
        if self._steady_loads and self._load_value is not None:
            return self._load_value
        world_c, node_c = self.forcing.coefficients(t)
        key = (tuple(world_c), tuple(node_c))
        if key == self._load_key:
            return self._load_value
        node_count = self.chain.node_count
        world = np.zeros((node_count, 6))
        if world_c.size:
            world[self.forcing.world_nodes] = np.tensordot(world_c, self.world_values, axes=1)
        follower = np.zeros((node_count, 6))
        if node_c.size:
            follower[self.forcing.node_nodes] = np.tensordot(node_c, self.forcing.node_values,
                                                             axes=1)
        value = (np.ascontiguousarray(world[:, :3]), np.ascontiguousarray(world[:, 3:]),
                 follower)
        self._load_key, self._load_value = key, value
        self._turning_loads = bool(self._has_follower or np.any(value[1]))
        return value

    def _world_loads(self, frame: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(force, moment) (N, 3) in world axes at time t, follower loads turned by
        ``frame`` (E, 3, 3)."""
        force, moment, follower = self.loads(t)
        force_out, moment_out = np.empty_like(force), np.empty_like(moment)
        kernels.world_loads(self.chain.load_end, self.chain.rest_frame, frame, force, moment,
                            follower, self._has_follower, force_out, moment_out)
        return force_out, moment_out

    # -- kinematics -----------------------------------------------------------------------------
    def pose(self, q: np.ndarray, rate: np.ndarray | None = None) -> ChainPose:
        """The chain at reduced coordinates ``q`` (M,), with point velocities for the
        coordinate rates ``rate`` (M,) when given."""
        chain, basis = self.chain, self.basis
        edges, nodes = chain.edge_count, chain.node_count
        out = (np.empty((nodes, 3)), np.empty((edges, 3, 3)), np.empty((edges, 3, 3)),
               np.empty((edges, 3, 3)), np.empty((edges, 3)), np.empty((edges, 5)))
        kernels.pose(chain.parent, chain.start, chain.end, chain.length, chain.relative,
                     basis.theta, chain.tree_edges, basis.tree_modes,
                     np.ascontiguousarray(q, dtype=np.float64), chain.rest_position, *out)
        position, frame, base, joint, rotation, coefficient = out
        node_velocity = frame_velocity = None
        if rate is not None:
            node_velocity, frame_velocity = np.empty((nodes, 3)), np.empty((edges, 2, 3))
            rate = np.ascontiguousarray(rate, dtype=np.float64)
            kernels.motion(chain.parent, chain.start, chain.end, chain.length, basis.theta,
                           chain.tree_edges, basis.tree_modes, frame, base, joint, rotation,
                           coefficient, rate, np.zeros_like(rate), node_velocity,
                           frame_velocity, np.empty((nodes, 3)), np.empty((edges, 2, 3)))
        return ChainPose(position=position, frame=frame, rotation=rotation, base=base,
                         joint=joint, coefficient=coefficient, node_velocity=node_velocity,
                         frame_velocity=frame_velocity)

    def _generalized(self, pose: ChainPose, node_load, frame_load, node_moment) -> np.ndarray:
        """(M,) J^T of point loads (see ``chain_kernels.generalized``)."""
        chain, basis = self.chain, self.basis
        out = np.empty(basis.mode_count)
        edges = chain.edge_count
        kernels.generalized(chain.parent, chain.start, chain.end, chain.load_end, basis.theta,
                            chain.tree_edges, basis.tree_modes, pose.position, pose.frame,
                            pose.joint, np.ascontiguousarray(node_load),
                            np.ascontiguousarray(frame_load), np.ascontiguousarray(node_moment),
                            out, np.empty((edges, 3)), np.empty((edges, 3)))
        return out

    def _mass_matrix(self, pose: ChainPose) -> np.ndarray:
        """(T, m_max, m_max) J^T M J of each tree at ``pose``."""
        chain, basis = self.chain, self.basis
        width = basis.theta.shape[2]
        edges, nodes = chain.edge_count, chain.node_count
        axis, omega = np.zeros((edges, 3, width)), np.zeros((edges, 3, width))
        node_jacobian = np.zeros((nodes, 3, width))
        frame_jacobian = np.zeros((edges, 2, 3, width))
        kernels.jacobian(chain.parent, chain.start, chain.end, chain.length, basis.theta,
                         chain.tree_edges, basis.tree_modes, pose.frame, pose.joint, axis,
                         omega, node_jacobian, frame_jacobian)
        mass = np.zeros((chain.tree_count, width, width))
        kernels.mass_matrix(chain.start, chain.end, chain.edge_mass, chain.section_inertia,
                            chain.tree_edges, basis.tree_modes, node_jacobian, frame_jacobian,
                            mass)
        return mass

    def _apply_mass(self, node_value, frame_value) -> tuple[np.ndarray, np.ndarray]:
        chain = self.chain
        node_out, frame_out = np.empty_like(node_value), np.empty_like(frame_value)
        kernels.consistent_mass(chain.start, chain.end, chain.edge_mass, chain.section_inertia,
                                np.ascontiguousarray(node_value),
                                np.ascontiguousarray(frame_value), node_out, frame_out)
        return node_out, frame_out

    def _per_tree(self, blocks: np.ndarray, vector: np.ndarray) -> np.ndarray:
        """Solve each tree's block of ``blocks`` (T, m, m) against ``vector`` (M,)."""
        out = np.empty_like(vector)
        starts = self.basis.tree_modes
        for tree in range(self.chain.tree_count):
            part = slice(starts[tree], starts[tree + 1])
            size = part.stop - part.start
            out[part] = np.linalg.solve(blocks[tree, :size, :size], vector[part])
        return out

    # -- set-up ---------------------------------------------------------------------------------
    def initial_state(self, velocity: np.ndarray) -> State:
        """State at t = 0 at the rest shape: DOF velocities (N, 6) (m/s, rad/s) projected
        on the reduced coordinates (least squares in the kinetic energy's norm; a link's
        axes turn with the mean angular velocity of its nodes), and the acceleration the
        equations of motion give."""
        chain, basis = self.chain, self.basis
        q = np.zeros(basis.mode_count)
        rate = np.zeros(basis.mode_count)
        pose = self.pose(q)
        mass = self._mass_matrix(pose)
        if np.any(velocity[~chain.clamped]):
            spin = 0.5 * (velocity[chain.start, 3:] + velocity[chain.end, 3:])
            frame_target = np.cross(spin[:, None, :], np.swapaxes(pose.frame[:, :, 1:], 1, 2))
            node_target = np.array(velocity[:, :3], dtype=np.float64)
            node_target[chain.clamped] = 0.0
            node_m, frame_m = self._apply_mass(node_target, frame_target)
            projected = self._generalized(pose, node_m, frame_m, np.zeros_like(node_m))
            rate = self._per_tree(mass, projected)
        moving = self.pose(q, rate)
        nodes, edges = chain.node_count, chain.edge_count
        node_acc, frame_acc = np.empty((nodes, 3)), np.empty((edges, 2, 3))
        kernels.motion(chain.parent, chain.start, chain.end, chain.length, basis.theta,
                       chain.tree_edges, basis.tree_modes, moving.frame, moving.base,
                       moving.joint, moving.rotation, moving.coefficient, rate,
                       self.damping.mass * rate, np.empty((nodes, 3)), np.empty((edges, 2, 3)),
                       node_acc, frame_acc)
        node_m, frame_m = self._apply_mass(node_acc, frame_acc)
        force, moment = self._world_loads(pose.frame, 0.0)
        residual = self._generalized(pose, node_m - force, frame_m, -moment)
        residual += basis.eigenvalue * (q + self.damping.stiffness * rate)
        return State(time=0.0, q=q, q_dot=rate, q_ddot=-self._per_tree(mass, residual))

    # -- stepping -------------------------------------------------------------------------------
    def plan_steps(self, count: int) -> None:
        """``simulate`` says that ``count`` steps follow (each from the state the one before
        returned): no block computed ahead runs past them. Without a plan the blocks grow
        1, 2, 4, ... ``BLOCK_STEPS`` along a run."""
        self._planned = max(int(count), 1)

    def step(self, state: State) -> State:
        """The state one step later. A step whose Newton iterations do not converge is
        done again as two half steps, and so on down to dt / 2^MAX_SPLIT. The Newton
        matrix (inverted) travels in ``State.solver_matrix``: the step is a function of the
        state alone, so a resumed run repeats it bit for bit.

        Under loads constant in time the steps are computed ``block_steps`` at a time in
        one compiled call (``chain_kernels.chain_steps``, the same arithmetic) and handed
        out while each state passed in is the one handed out before (or the block's
        start); any other state starts a new block from itself."""
        planned = self._planned
        self._planned = max(planned - 1, 0)
        block = self._block
        if block is not None:
            index = self._block_index
            if index < len(block) and state is block[index][0]:
                self._block_index = index + 1
                return self._serve(block[index])
            for index, entry in enumerate(block):
                if state is entry[0]:
                    self._block_index = index + 1
                    return self._serve(entry)
            if state is not self._block_last:
                self._block_size = 1  # not a continuation: start small again
        self._block = None
        if self._steady_loads and self.block_steps > 1:
            return self._start_block(state, planned)
        return self._single_step(state)

    def _single_step(self, state: State) -> State:
        position0 = self._cache_value if state.q is self._cache_key else None
        q1, v1, a1, position, work, converged, inverse = self._advance(
            state.q, state.q_dot, state.q_ddot, state.solver_matrix, position0, state.time,
            self.dt, 0, state.previous_q_ddot)
        self.unconverged_steps += not converged
        self._cache_key, self._cache_value = q1, position
        return State(time=state.time + self.dt, q=q1, q_dot=v1, q_ddot=a1,
                     work=state.work + work, solver_matrix=inverse,
                     previous_q_ddot=state.q_ddot)

    def _serve(self, entry) -> State:
        """Hand out a step of the block: its statistics count now, as one step's would."""
        _, after, position, used, renewed = entry
        self.iteration_count += used
        self.matrix_count += renewed
        self._cache_key, self._cache_value = after.q, position
        return after

    def _start_block(self, state: State, planned: int) -> State:
        """Compute the steps from ``state`` ahead, up to the first that does not converge
        (dropped: asked for, it starts a block of its own, whose first step that is), and
        hand out the first. A first step that does not converge is redone as two half
        steps, as ``_advance`` does."""
        modes, width = self.basis.mode_count, self._no_matrix.shape[1]
        trees, nodes = self.chain.tree_count, self.chain.node_count
        most = max(1, min(self.block_steps, BLOCK_BYTES // (
            8 * (3 * modes + trees * width * width + 3 * nodes + 4))))
        size = min(planned, most) if planned > 0 else min(self._block_size, most)
        self._block_size = min(2 * self._block_size, most)
        force, moment, follower = self.loads(state.time + (1.0 - self.alpha_f) * self.dt)
        states = np.empty((size, 3, modes))
        inverses = np.empty((size, trees, width, width))
        positions = np.empty((size, nodes, 3))
        works = np.empty(size)
        used = np.empty(size, dtype=np.int64)
        renewed = np.empty(size, dtype=np.int64)
        converged = np.empty(size, dtype=np.bool_)
        held = np.empty(size, dtype=np.bool_)
        inverse = state.solver_matrix
        position0 = self._cache_value if state.q is self._cache_key else None
        count = kernels.chain_steps(
            self._structure, state.q, state.q_dot, state.q_ddot, self.dt, self.settings,
            self.solver.iterations, force, moment, follower, self._has_follower,
            self._turning_loads, state.time == 0.0,
            self._no_matrix if inverse is None else inverse, inverse is not None,
            self._no_position if position0 is None else position0, position0 is not None,
            self._work, size, states, inverses, positions, works, used, renewed, converged,
            held, self._no_acceleration if state.previous_q_ddot is None
            else state.previous_q_ddot, state.previous_q_ddot is not None)
        if not converged[0]:
            self.iteration_count += int(used[0])
            self.matrix_count += int(renewed[0])
            q1, v1, a1, position, work, ok = self._split(
                state.q, state.q_dot, state.q_ddot, state.time, self.dt, 0)
            self.unconverged_steps += not ok
            self._cache_key, self._cache_value = q1, position
            return State(time=state.time + self.dt, q=q1, q_dot=v1, q_ddot=a1,
                         work=state.work + work, solver_matrix=None,
                         previous_q_ddot=state.q_ddot)
        count -= not converged[count - 1]
        entries = []
        current = state
        # Python scalars and row views at once (the same values and memory; indexing
        # numpy arrays one step at a time costs more than the step's Python).
        works, used, renewed, held = (works.tolist(), used.tolist(), renewed.tolist(),
                                      held.tolist())
        qs, vs, accelerations = list(states[:, 0]), list(states[:, 1]), list(states[:, 2])
        inverses, positions = list(inverses), list(positions)
        for i in range(count):
            after = State(time=current.time + self.dt, q=qs[i], q_dot=vs[i],
                          q_ddot=accelerations[i], work=current.work + works[i],
                          solver_matrix=inverses[i] if held[i] else None,
                          previous_q_ddot=current.q_ddot)
            entries.append((current, after, positions[i], used[i], renewed[i]))
            current = after
        self._block, self._block_index, self._block_last = entries, 1, current
        return self._serve(entries[0])

    def _advance(self, q, v, a, inverse, position0, time: float, dt: float, depth: int,
                 a_before: np.ndarray | None = None):
        """(q1, v1, a1, positions (N, 3), work J, converged, inverse Newton matrices) after
        ``dt`` from ``time``; ``inverse`` from the step before or None, ``position0`` the
        positions at q or None, ``a_before`` the acceleration a step before or None."""
        t_alpha = time + (1.0 - self.alpha_f) * dt
        force, moment, follower = self.loads(t_alpha)
        jump = time == 0.0 or depth > 0
        if not jump and not self._steady_loads:
            before = self.forcing.coefficients(t_alpha - dt)
            now = self.forcing.coefficients(t_alpha)
            jump = not (np.array_equal(before[0], now[0]) and np.array_equal(before[1], now[1]))
        out = np.empty((3, self.basis.mode_count))
        position = np.empty((self.chain.node_count, 3))
        inverse_out = np.empty_like(self._no_matrix)
        used, converged, work, renewed = kernels.chain_step(
            self._structure, q, v, a, dt, self.settings, self.solver.iterations, force,
            moment, follower, self._has_follower, self._turning_loads, jump,
            self._no_matrix if inverse is None else inverse, inverse is not None,
            self._no_position if position0 is None else position0, position0 is not None,
            self._work, out, inverse_out, position,
            self._no_acceleration if a_before is None else a_before, a_before is not None)
        self.iteration_count += used
        self.matrix_count += renewed
        if not renewed and inverse is None:
            inverse_out = None
        q1, v1, a1 = out
        if converged or depth >= MAX_SPLIT:
            return q1, v1, a1, position, float(work), bool(converged), inverse_out
        return (*self._split(q, v, a, time, dt, depth), None)

    def _split(self, q, v, a, time: float, dt: float, depth: int):
        """(q1, v1, a1, positions, work, converged) of the step done as two half steps;
        they renew their matrices (jump), and so does the next step."""
        half = 0.5 * dt
        q1, v1, a1, _, first, ok, _ = self._advance(q, v, a, None, None, time, half, depth + 1)
        q1, v1, a1, position, second, ok2, _ = self._advance(q1, v1, a1, None, None,
                                                             time + half, half, depth + 1)
        return q1, v1, a1, position, first + second, ok and ok2

    # -- what a state looks like ----------------------------------------------------------------
    def positions(self, state: State) -> np.ndarray:
        """(N, 3) node positions, m."""
        if state.q is self._cache_key:
            return self._cache_value
        for _, after, position, _, _ in self._block or ():
            if state.q is after.q:
                return position
        return self.pose(state.q).position

    def rotations(self, state: State) -> np.ndarray:
        """(N, 3) rotation vectors of the node frames, rad (``node_rotations``)."""
        return node_rotations(self.chain, self.pose(state.q))

    def velocities(self, state: State) -> np.ndarray:
        """(N, 3) node velocities, m/s."""
        return self.pose(state.q, state.q_dot).node_velocity

    def positions_and_velocities(self, state: State, *, with_velocity: bool):
        if not with_velocity:
            return self.positions(state), None
        pose = self.pose(state.q, state.q_dot)
        return pose.position, pose.node_velocity

    def kinetic_energy(self, state: State) -> float:
        """1/2 q'^T M(q) q' (J): the links' motion and their sections' rotation."""
        chain, basis = self.chain, self.basis
        if self._kinetic is None:  # scratch for the one compiled call (the check's cost)
            edges, nodes = chain.edge_count, chain.node_count
            self._kinetic = (np.empty((nodes, 3)), np.empty((edges, 3, 3)),
                             np.empty((edges, 3, 3)), np.empty((edges, 3, 3)),
                             np.empty((edges, 3)), np.empty((edges, 5)), np.empty((nodes, 3)),
                             np.empty((edges, 2, 3)), np.empty((nodes, 3)),
                             np.empty((edges, 2, 3)), np.empty((nodes, 3)),
                             np.empty((edges, 2, 3)))
        out = self._kinetic
        kernels.kinetic_parts(chain.parent, chain.start, chain.end, chain.length,
                              chain.relative, basis.theta, chain.tree_edges, basis.tree_modes,
                              chain.rest_position, chain.edge_mass, chain.section_inertia,
                              np.ascontiguousarray(state.q, dtype=np.float64),
                              np.ascontiguousarray(state.q_dot, dtype=np.float64), *out)
        node_velocity, frame_velocity, node_m, frame_m = out[6], out[7], out[10], out[11]
        return 0.5 * float(np.sum(node_m * node_velocity) + np.sum(frame_m * frame_velocity))

    def strain_energy(self, state: State) -> float:
        """1/2 q^T Lambda q (J), the joints' elastic energy."""
        return 0.5 * float(self.basis.eigenvalue @ (state.q * state.q))

    def energy_scale(self, duration: float) -> Callable[[float], float]:
        """The divergence check's energy scale: that of the model's modal basis."""
        from rodsim.dynamics import _energy_scale, _modal_slices

        basis = self.model.basis
        return _energy_scale(_modal_slices(basis)[0], self.model.forcing, basis.eigenvalue,
                             duration)
