"""The reduced basis of ``modal_chain``: theta = Theta q per tree, the chain's lowest
vibration modes linearized at rest plus the static shapes of the scenario's loads (a Ritz
basis, re-diagonalized). See ``rodsim.methods.chain.stepper``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rodsim.methods.chain.structure import RodChain

_DEGENERATE = 1e-6  # relative eigenvalue gap below which two modes are one degenerate pair
_RITZ_DROP = 1e-6  # static shapes already in the span of the modes (relative M-norm)
_UNCOUPLED = 1e-12  # twist-bending mass coupling (relative) that is rounding: a straight rod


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


def _rest_state(chain: RodChain, theta: np.ndarray, tree_modes: np.ndarray, kinematics):
    """pose() outputs at q = 0."""
    edges, nodes = chain.edge_count, chain.node_count
    out = (np.empty((nodes, 3)), np.empty((edges, 3, 3)), np.empty((edges, 3, 3)),
           np.empty((edges, 3, 3)), np.empty((edges, 3)), np.empty((edges, 5)))
    kinematics.pose(chain.parent, chain.start, chain.end, chain.length, chain.relative, theta,
                 chain.tree_edges, tree_modes, np.zeros(int(tree_modes[-1])),
                 chain.rest_position, *out)
    return out


def _canonical_signs(vectors: np.ndarray) -> np.ndarray:
    """Columns with their largest entry positive (modes that do not flip between runs)."""
    index = np.argmax(np.abs(vectors), axis=0)
    return vectors * np.sign(vectors[index, np.arange(vectors.shape[1])])


def chain_modes(chain: RodChain, mode_count: int | None, *,
                load_patterns: tuple[np.ndarray, ...] = (), kinematics,
                mechanics) -> ChainBasis:
    """The reduced basis of the module docstring.

    ``mode_count``: vibration modes per tree (None: every joint DOF, no reduction).
    ``load_patterns``: (N, 6) nodal loads (force N, moment N m) in world axes at rest whose
    static shapes join the basis. ``kinematics``, ``mechanics``: those kernel modules, as
    ``chain.kernels.kernel_modules`` gives them (compiled, ahead of time or interpreted).
    """
    theta, tree_modes = _joint_space(chain)
    position, frame, base, joint, rotation, coefficient = _rest_state(chain, theta, tree_modes,
                                                                      kinematics)
    trees, width = chain.tree_count, theta.shape[2]
    axis = np.zeros((chain.edge_count, 3, width))
    omega = np.zeros_like(axis)
    node_jacobian = np.zeros((chain.node_count, 3, width))
    frame_jacobian = np.zeros((chain.edge_count, 2, 3, width))
    mechanics.jacobian(chain.parent, chain.start, chain.end, chain.length, theta,
                     chain.tree_edges, tree_modes, frame, joint, axis, omega, node_jacobian,
                     frame_jacobian)
    # J0^T M J0 by BLAS (3 E joint coordinates: the kernels' plain loops would be slow)
    rows = mechanics.mass_rows(chain.start, chain.end, chain.edge_mass, chain.section_inertia,
                               node_jacobian, frame_jacobian)
    mass = np.zeros((trees, width, width))
    for tree in range(trees):
        size = int(tree_modes[tree + 1] - tree_modes[tree])
        part = rows[15 * chain.tree_edges[tree]:15 * chain.tree_edges[tree + 1], :size]
        mass[tree, :size, :size] = part.T @ part
    statics = []
    moment_sum, force_sum = np.empty((chain.edge_count, 3)), np.empty((chain.edge_count, 3))
    for pattern in load_patterns:
        generalized = np.empty(int(tree_modes[-1]))
        mechanics.generalized(chain.parent, chain.start, chain.end, chain.load_end, theta,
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
        extra = [s[tree_modes[tree]:tree_modes[tree + 1]] / k_diag for s in statics]
        extra = [shape for shape in extra if np.any(shape)]
        groups = _uncoupled_twist(m_tree)
        if groups is None:
            basis, eigenvalue_t, count = _tree_basis(k_diag, m_tree, extra, mode_count)
        else:
            basis, eigenvalue_t, count = _split_basis(k_diag, m_tree, extra, mode_count,
                                                      groups)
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


def _tree_basis(k_diag: np.ndarray, mass: np.ndarray, shapes: list[np.ndarray],
                mode_count: int | None) -> tuple[np.ndarray, np.ndarray, int]:
    """(basis (n, r), eigenvalues (r,), vibration count) of one tree: its lowest modes
    (a degenerate pair cut by the count kept whole) plus ``shapes`` by Rayleigh-Ritz."""
    size = k_diag.size
    eigenvalue, vectors = _generalized_eigh(k_diag, mass)
    count = _count(eigenvalue, mode_count)
    if shapes and count < size:
        basis, values = _ritz(vectors[:, :count], shapes, k_diag, mass)
        return basis, values, count
    return vectors[:, :count], eigenvalue[:count], count


def _count(eigenvalue: np.ndarray, mode_count: int | None) -> int:
    """How many of the ascending ``eigenvalue`` to keep for ``mode_count`` (None: all)."""
    size = eigenvalue.size
    count = size if mode_count is None else min(int(mode_count), size)
    while count < size and eigenvalue[count] <= eigenvalue[count - 1] * (1 + _DEGENERATE):
        count += 1  # keep a degenerate pair (a round rod's two bending planes) whole
    return count


def _uncoupled_twist(mass: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(twist joint DOFs, bending joint DOFs) of a tree whose rest mass does not couple
    them (a straight rod: K is diagonal, so then neither does the eigenproblem), else None.
    The coupling there is rounding at most (exactly 0 along a world axis); it is zeroed in
    ``mass`` (in place)."""
    twist = np.arange(0, mass.shape[0], 3)
    bending = np.setdiff1d(np.arange(mass.shape[0]), twist)
    if not twist.size or not bending.size:
        return None
    diagonal = np.sqrt(np.diag(mass))
    coupling = mass[np.ix_(twist, bending)]
    if np.any(np.abs(coupling) > _UNCOUPLED * np.outer(diagonal[twist], diagonal[bending])):
        return None
    mass[np.ix_(twist, bending)] = 0.0
    mass[np.ix_(bending, twist)] = 0.0
    return twist, bending


def _split_basis(k_diag: np.ndarray, mass: np.ndarray, shapes: list[np.ndarray],
                 mode_count: int | None, groups) -> tuple[np.ndarray, np.ndarray, int]:
    """``_tree_basis`` of a tree whose twist and bending DOFs are uncoupled (``groups``):
    each group's modes and static shapes apart, so that every column is pure twist or
    pure bending, exactly. Computed together, the eigensolver and the Ritz step mix them
    by 1e-12 (measured on the paper rod), enough to start the bending of a rod under an
    axial end torque beyond the one it buckles at (3 turns: growth 26/s measured) from
    rounding; the straight rod of the full model stays straight there, as a perfect rod
    does. The columns are merged in ascending order of their eigenvalues."""
    size = k_diag.size
    values, vectors, owner = [], [], []
    for group, index in enumerate(groups):
        eigenvalue, vector = _generalized_eigh(k_diag[index], mass[np.ix_(index, index)])
        full = np.zeros((size, index.size))
        full[index] = vector
        values.append(eigenvalue)
        vectors.append(full)
        owner.append(np.full(index.size, group))
    order = np.argsort(np.concatenate(values), kind="stable")
    eigenvalue = np.concatenate(values)[order]
    vectors = np.hstack(vectors)[:, order]
    owner = np.concatenate(owner)[order]
    count = _count(eigenvalue, mode_count)
    if not shapes or count == size:
        return vectors[:, :count], eigenvalue[:count], count
    bases, results = [], []
    for group, index in enumerate(groups):
        kept = owner[:count] == group
        modes = vectors[:, :count][:, kept]
        parts = []
        for shape in shapes:
            part = np.zeros(size)
            part[index] = shape[index]
            if np.any(part):
                parts.append(part)
        if parts and modes.shape[1] < index.size:
            basis, value = _ritz(modes, parts, k_diag, mass)
        else:
            basis, value = modes, eigenvalue[:count][kept]
        bases.append(basis)
        results.append(value)
    order = np.argsort(np.concatenate(results), kind="stable")
    return np.hstack(bases)[:, order], np.concatenate(results)[order], count


def _generalized_eigh(k_diag: np.ndarray, mass: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """K x = lambda M x for K = diag(k_diag) and M (n, n) SPD: (eigenvalues (n,) ascending,
    M-orthonormal vectors (n, n)), by M = L L^T and the standard problem of L^-1 K L^-T
    (LAPACK's sygv reduction, in numpy: scipy.linalg's import costs 0.2 s of a run)."""
    lower = np.linalg.cholesky(mass)
    inverse = np.linalg.solve(lower, np.eye(lower.shape[0]))
    eigenvalue, vectors = np.linalg.eigh((inverse * k_diag) @ inverse.T)
    return eigenvalue, inverse.T @ vectors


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
