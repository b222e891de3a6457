"""The first-order stiffness a moving support's Euler and centrifugal loads add: the
geometric (stress) stiffness of the prestress they cause, and the change of the loads
with the displacement (the centrifugal softening), in modal space.

A support spinning at omega_b loads the rod, per unit mass, with the field
A (x - p) (``rodsim.scene.supports``: A = |omega_b|^2 I - omega_b omega_b^T - [alpha_b]x
in body axes, a sum of 12 basis fields with the coefficients 3..14 of
``MotionState.body_coefficients``). Linearized about the rest shape, the rod sees

- the load on the displacement u: the field A u, whose consistent load is M (A u) (this
  is the centrifugal softening of an in-plane, lagwise motion: -rho A Omega^2 v);
- the geometric stiffness of the axial forces N that the loads on the rest shape cause:
  the static solution of K u_k = P_k (P_k the inertial pattern, ``inertial_patterns``),
  N = E A x.(u_1 - u_0) / L per element, and the Hermite element's consistent geometric
  stiffness N / (30 L) [[36, 3L, -36, 3L], [3L, 4L^2, -3L, -L^2], ...] in both bending
  planes: the -(T w')' of a spinning blade (Southwell's stiffening).

Both are linear in the 12 coefficients c_k, so they are 12 sparse matrices K_G,k - S_k
built once (``full_spin_stiffness``; ``spin_stiffness``: their (m, m) modal projections),
the added stiffness sum_k c_k (K_G,k - S_k). Left out (each second order or small
for a rod): the geometric stiffness of the bending moments, shear and torque of the
prestress (only N is kept), the prestress of the uniform loads (gravity and the support's
translational acceleration, as for a fixed support), the twist's rotary inertia in the
softening, and N's variation along an element (its mean is used: O(h^2)).

The field A u has, at a node of rotation theta, the rotation of the skew part of
A [theta]x: 1/2 ((tr A) I - A) theta for a symmetric A (exact for the in-plane motion
of a rod normal to the spin axis, where it is Omega^2 theta), theta x alpha / 2 for the
Euler field.
"""

from __future__ import annotations

import numpy as np

from rodsim.scene.loads import DOF_PER_NODE

FIRST = 3  # the first inertial pattern with a stiffness: Euler 3..5, centrifugal 6..14
COUNT = 12


def field_maps() -> np.ndarray:
    """(12, 6, 6) the nodal DOF maps (u, theta) -> (A u, rot(A [theta]x)) of the 12
    basis fields A_k of patterns 3..14 (``rodsim.scene.supports.inertial_patterns``):
    Euler -(e_k x .), centrifugal e_j e_l^T."""
    maps = np.zeros((COUNT, DOF_PER_NODE, DOF_PER_NODE))
    eye = np.eye(3)
    for index in range(COUNT):
        if index < 3:
            a = -np.cross(eye[index], eye)  # -(e_k x v) = a @ v; rows: e_i . (-(e_k x v))
            a = a.T
        else:
            j, l = divmod(index - 3, 3)
            a = np.outer(eye[j], eye[l])
        maps[index, :3, :3] = a
        for column in range(3):  # rotation theta = e_c: the skew part of A [e_c]x
            b = a @ np.cross(eye[column], eye).T  # [e_c]x as a matrix (columns e_c x e_i)
            skew = 0.5 * (b - b.T)
            maps[index, 3:, 3 + column] = (skew[2, 1], skew[0, 2], skew[1, 0])
    return maps


def geometric_element_stiffness(length: np.ndarray, axial: np.ndarray) -> np.ndarray:
    """(E, 12, 12) local consistent geometric stiffness of Hermite frame elements under
    the axial forces ``axial`` (E,) N (tension positive), DOFs as ``fem.elements``."""
    L = length[:, None, None]
    base = np.array([[36.0, 3.0, -36.0, 3.0], [3.0, 4.0, -3.0, -1.0],
                     [-36.0, -3.0, 36.0, -3.0], [3.0, -1.0, -3.0, 4.0]])
    power = np.array([[0, 1, 0, 1], [1, 2, 1, 2], [0, 1, 0, 1], [1, 2, 1, 2]])
    xy = base * L**power / (30.0 * L)
    xz = xy * np.where(power == 1, -1.0, 1.0)  # psi_y = -du_z/dx flips the odd terms
    out = np.zeros((length.size, 12, 12))
    out[:, np.array([1, 5, 7, 11])[:, None], np.array([1, 5, 7, 11])] = xy
    out[:, np.array([2, 4, 8, 10])[:, None], np.array([2, 4, 8, 10])] = xz
    return out * axial[:, None, None]


def _prestress(graph, patterns: np.ndarray, fixed_dof: np.ndarray) -> np.ndarray:
    """(12, E) the axial forces N (tension positive) of the static solutions of K u = P_k
    of the inertial ``patterns`` (15, N, 6) on the DOFs not in ``fixed_dof`` (N, 6): a
    sparse Cholesky of K (``rodsim.modal.eigen.factorize``: CHOLMOD where installed)."""
    from rodsim.fem.assembly import assemble, template_scalars
    from rodsim.modal.eigen import factorize

    stiffness, _ = assemble(graph)
    free = ~fixed_dof.ravel()
    solve = factorize(stiffness.tocsr()[free][:, free]).solve
    loads = patterns[FIRST:FIRST + COUNT].reshape(COUNT, -1)[:, free]
    static = np.zeros((COUNT, graph.node_count * DOF_PER_NODE))
    static[:, free] = np.asarray(solve(np.ascontiguousarray(loads.T))).T
    static = static.reshape(COUNT, graph.node_count, DOF_PER_NODE)
    a, b = graph.edge_nodes[:, 0], graph.edge_nodes[:, 1]
    axial_stiffness = template_scalars(graph, ("stiffness",))["stiffness"][:, 0]  # E A / L
    stretch = np.einsum("ej,kej->ke", graph.edge_frame[:, 0], static[:, b, :3] - static[:, a, :3])
    return axial_stiffness * stretch


def _unit_geometric(graph) -> tuple[np.ndarray, np.ndarray]:
    """((E, 12, 12) each element's geometric stiffness under a unit axial force in world
    axes, T^T K_G T with T = diag(F, F, F, F); (E, 12) its DOFs, node-major)."""
    frame = graph.edge_frame  # (E, 3, 3), rows the local axes
    a, b = graph.edge_nodes[:, 0], graph.edge_nodes[:, 1]
    length = graph.edge_length
    unit = geometric_element_stiffness(length, np.ones_like(length))
    turn = np.zeros((length.size, 12, 12))
    for block in range(4):
        turn[:, 3 * block:3 * block + 3, 3 * block:3 * block + 3] = frame
    world = np.einsum("eji,ejk,ekl->eil", turn, unit, turn, optimize=True)
    dofs = np.concatenate([6 * a[:, None] + np.arange(6), 6 * b[:, None] + np.arange(6)],
                          axis=1)
    return world, dofs


def full_spin_stiffness(graph, mass, patterns: np.ndarray, fixed_dof: np.ndarray):
    """(12,) sparse (6 N, 6 N) K_G,k - S_k, world axes, node-major, of a graph under the
    inertial ``patterns`` (15, N, 6) of its support (``fixed_dof`` (N, 6): where the
    prestress is solved for): the first-order stiffness of the basis fields, ``S_k`` the
    consistent load M A_k of the field on the DOFs (symmetrized for the symmetric
    centrifugal fields), ``K_G,k`` the geometric stiffness of the axial forces of the
    static solution of K u = P_k. None when no DOF is fixed (a free body's prestress is
    not a static solution). ``linear_full``'s; the modal methods take ``spin_stiffness``,
    which projects without assembling these."""
    import scipy.sparse as sp

    if not fixed_dof.any():
        return None
    node_count = graph.node_count
    mass = mass.tocsr() if hasattr(mass, "tocsr") else sp.csr_matrix(mass)
    axial = _prestress(graph, patterns, fixed_dof)
    world, dofs = _unit_geometric(graph)
    rows = np.repeat(dofs, 12, axis=1).ravel()
    columns = np.tile(dofs, (1, 12)).ravel()
    maps = field_maps()
    size = node_count * DOF_PER_NODE
    out = []
    for k in range(COUNT):
        values = (axial[k][:, None, None] * world).ravel()
        geometric = sp.csr_matrix((values, (rows, columns)), shape=(size, size))
        softening = mass @ sp.kron(sp.identity(node_count), maps[k], format="csr")
        if k >= 3:
            softening = 0.5 * (softening + softening.T)
        out.append((geometric - softening).tocsr())
    return out


def spin_stiffness(graph, mass_modes: np.ndarray, patterns: np.ndarray,
                   basis_matrix: np.ndarray, fixed_dof: np.ndarray) -> np.ndarray | None:
    """(12, m, m) Phi^T (K_G,k - S_k) Phi (``full_spin_stiffness``) of the modes
    ``basis_matrix`` (6 N, m), ``mass_modes`` = M Phi, or None: element by element
    (Phi_e^T K_G,e Phi_e, once, scaled by each field's axial forces) and
    (M Phi)^T (I x A_k) Phi, without assembling the sparse matrices (blub_fish: 26 s with
    them, most of it SuperLU and assembly; 3.6 s so, 2.6 s of it the prestress)."""
    if not fixed_dof.any():
        return None
    axial = _prestress(graph, patterns, fixed_dof)
    world, dofs = _unit_geometric(graph)
    modes = basis_matrix.shape[1]
    local = basis_matrix[dofs]  # (E, 12, m)
    per_element = np.einsum("eim,eij,ejn->emn", local, world, local, optimize=True)
    geometric = np.einsum("ke,emn->kmn", axial, per_element)
    nodal = basis_matrix.reshape(graph.node_count, DOF_PER_NODE, modes)
    out = np.empty((COUNT, modes, modes))
    for k, field in enumerate(field_maps()):
        mapped = np.einsum("ij,njm->nim", field, nodal).reshape(-1, modes)
        softening = mass_modes.T @ mapped
        if k >= 3:
            softening = 0.5 * (softening + softening.T)
        out[k] = geometric[k] - softening
    return out
