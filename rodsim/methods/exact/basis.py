"""The reduced basis of ``modal_exact``: rotation-strain fields (``stitch.Fields``).

Columns, in this order:

- the modes file's vibration modes as fields: W = psi, S_e = u_j - u_i - wbar_e x d_e (the
  chord strain left after the edge's mean rotation), U = u. A rigid mode has S = 0 and a
  uniform W, so the map turns it exactly at any angle;
- the rigid motions of every part that no node holds in position (``rigid_shapes``: three
  translations, and three rotations about its centre of mass where no node holds its
  rotation), whether or not the modes file kept them;
- the static shapes K^-1 f of the scenario's load patterns, so that the linear static
  response of every load is in the basis (a floating part: the self-equilibrated part of
  f, inertia relief, see ``FreeSolver``), and with gravity those of a unit acceleration
  along each axis: a part that turns sees its weight from another side (the square frame
  at 9.8 m/s^2, hanging folded from its corner: with them settled 0.77% of the largest
  displacement off nonlinear_full; without, its reduced equilibrium was a saddle, an
  eigenvalue of -8.4 1/s^2, and it drifted off to 40%);
- dislocation correctors, one set of three per independent loop of the stitch (a closing
  edge of a spanning forest grown from the held nodes). Why: around a loop a linear
  space of fields closes only to first order; at large rotations the chords miss each
  other by an amount of second order, which the fit turns into chord strain, and the exact
  energy charges it at the axial stiffness (the square frame at 2.45 m/s^2: 32% of the
  largest displacement off, statically). A corrector is the linear response of the
  structure to a unit eigen-displacement (a Volterra dislocation) across its closing edge:
  it moves that loop's gap at the cost of bending, not stretching, so the reduced
  equilibrium closes every loop at every amplitude (the frame: 0.6%; 0.11% at 1 m/s^2).

The columns are then re-diagonalized (a Ritz step): K_r = J0^T K J0 and M_r = J0^T M J0
with J0 the map's Jacobian at rest, so that the coordinates are the Ritz modes, M_r = I
and K_r = diag(eigenvalue). Columns the others already span (relative squared norm
below ``RITZ_DROP``: the paper rod's weight lies in its 8 modes' span to 3e-5) are
dropped, and so are combinations that move (almost) nothing at rest but strain the chords
around a loop (``MOTION_SHARE``, see ``ritz``). ``build_basis`` does all of it for one
run.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.sparse as sp

from rodsim.fem.assembly import assemble
from rodsim.fem.elements import frame_element_matrices
from rodsim.fem.sections import section_properties
from rodsim.geometry.graph import RodGraph
from rodsim.methods.exact.stitch import Fields, StitchMap, factorized
from rodsim.scene.loads import uniform_acceleration_load

RITZ_DROP = 1e-9  # relative squared norm (N) of a column left after the others are removed
ACCELERATION_SHAPES = True  # with gravity: the static shapes of unit accelerations
MOTION_SHARE = 1e-8  # the least share of motion (M_r) in a column's norm N (``ritz``)


@dataclass(frozen=True, eq=False)
class ReducedBasis:
    """The Ritz basis: ``fields`` (k columns), ``eigenvalue`` (k,) 1/s^2 of K_r (M_r = I),
    and how many columns came from each source: ``counts`` {"modes", "rigid", "static",
    "correctors"} before the Ritz step."""

    fields: Fields
    eigenvalue: np.ndarray
    counts: dict


def node_fields(graph: RodGraph, shapes: np.ndarray) -> Fields:
    """Fields of linear node fields ``shapes`` (N, 6, k): (u, psi) per node, world axes."""
    edges = graph.edge_nodes
    rest_chord = graph.node_position[edges[:, 1]] - graph.node_position[edges[:, 0]]
    u, psi = shapes[:, :3], shapes[:, 3:]
    wbar = 0.5 * (psi[edges[:, 0]] + psi[edges[:, 1]])
    strain = (u[edges[:, 1]] - u[edges[:, 0]]
              - np.cross(wbar, rest_chord[:, :, None], axisa=1, axisb=1, axisc=1))
    return Fields(rotation=np.ascontiguousarray(psi), strain=np.ascontiguousarray(strain),
                  displacement=np.ascontiguousarray(u))


def closing_edges(graph: RodGraph, anchored: np.ndarray) -> np.ndarray:
    """(L,) edges outside a breadth-first spanning forest grown from the ``anchored``
    nodes (all of them one root) and from the first node of every part without one;
    edges between two anchored nodes are left out (the fit does not see them)."""
    node_count = graph.node_count
    neighbours: list[list[tuple[int, int]]] = [[] for _ in range(node_count)]
    for index, (a, b) in enumerate(graph.edge_nodes):
        neighbours[a].append((int(b), index))
        neighbours[b].append((int(a), index))
    seen = np.asarray(anchored, dtype=bool).copy()
    in_tree = np.zeros(graph.edge_count, dtype=bool)
    queue = collections.deque(np.flatnonzero(seen).tolist())
    for start in [*np.flatnonzero(seen).tolist(), *range(node_count)]:
        if not seen[start]:
            seen[start] = True
            queue.append(start)
        while queue:
            node = queue.popleft()
            for other, index in neighbours[node]:
                if not seen[other]:
                    seen[other] = True
                    in_tree[index] = True
                    queue.append(other)
    both = np.asarray(anchored, dtype=bool)[graph.edge_nodes].all(axis=1)
    return np.flatnonzero(~in_tree & ~both)


def element_stiffness(graph: RodGraph, edges: np.ndarray) -> np.ndarray:
    """(L, 12, 12) world-axes stiffness of the given edges (the linear element)."""
    props = section_properties(graph.section)
    local, _ = frame_element_matrices(graph.edge_length[edges], props, graph.material)
    frame = graph.edge_frame[edges]  # rows: local axes in world
    turn = np.zeros((edges.size, 12, 12))
    for block in range(4):
        turn[:, 3 * block:3 * block + 3, 3 * block:3 * block + 3] = frame
    return np.swapaxes(turn, 1, 2) @ local @ turn


class FreeSolver:
    """Solves K_ff z = f on the free DOFs (CHOLMOD or SuperLU), for (6N,) or (6N, r).

    With ``rigid`` (6N, r) node fields of the motions K leaves free (floating parts), it
    solves (K + sigma M) z = P f instead, P f the load less its M-projection on the rigid
    motions (inertia relief), and returns z less its rigid part: the elastic response to
    the self-equilibrated load, off by sigma / lambda_1 (``shift``: sigma, 1/s^2)."""

    def __init__(self, stiffness: sp.spmatrix, free: np.ndarray, *, mass=None,
                 rigid: np.ndarray | None = None, shift: float = 0.0) -> None:
        self.free = free
        self.size = free.size
        matrix = sp.csc_matrix(stiffness)[free][:, free]
        self._rigid = None
        if rigid is not None and rigid.shape[1]:
            mass_ff = sp.csr_matrix(mass)[free][:, free]
            matrix = matrix + shift * mass_ff
            r = rigid[free]
            m_r = mass_ff @ r
            self._rigid = (r, m_r, np.linalg.inv(r.T @ m_r))
        self._solve = factorized(sp.csc_matrix(0.5 * (matrix + matrix.T)))

    def __call__(self, load: np.ndarray) -> np.ndarray:
        out = np.zeros(load.shape)
        rhs = load[self.free]
        if self._rigid is not None:
            r, m_r, inverse = self._rigid
            rhs = rhs - m_r @ (inverse @ (r.T @ rhs))
            z = self._solve(rhs)
            out[self.free] = z - r @ (inverse @ (m_r.T @ z))
        else:
            out[self.free] = self._solve(rhs)
        return out


def correctors(graph: RodGraph, solve: FreeSolver, edges: np.ndarray) -> Fields:
    """Three dislocation correctors (unit eigen-displacements along x, y, z) per edge of
    ``edges``: the node fields K^-1 K_e u0, their chord strain at the edge less the
    dislocation itself (so their chords open that loop by one unit)."""
    node_count = graph.node_count
    stiffness = element_stiffness(graph, edges)
    loads = np.zeros((6 * node_count, 3 * edges.size))
    for index, edge in enumerate(edges):
        a, b = graph.edge_nodes[edge]
        dofs = np.r_[6 * a:6 * a + 6, 6 * b:6 * b + 6]
        for axis in range(3):
            loads[dofs, 3 * index + axis] = stiffness[index][:, 6 + axis]
    shapes = solve(loads).reshape(node_count, 6, -1)
    fields = node_fields(graph, shapes)
    strain = fields.strain.copy()
    for index, edge in enumerate(edges):
        for axis in range(3):
            strain[edge, axis, 3 * index + axis] -= 1.0
    return Fields(fields.rotation, strain, fields.displacement)


def concatenate(parts: list[Fields]) -> Fields:
    parts = [p for p in parts if p.count]
    return Fields(*(np.concatenate([getattr(p, name) for p in parts], axis=-1)
                    for name in ("rotation", "strain", "displacement")))


def ritz(graph: RodGraph, fields: Fields, stiffness: sp.spmatrix, mass: sp.spmatrix,
         anchored: np.ndarray, node_mass: np.ndarray) -> tuple[Fields, np.ndarray]:
    """The Ritz re-diagonalization of the module docstring: (fields with M_r = I and
    K_r diagonal, eigenvalues (k,) ascending)."""
    stitch = StitchMap(graph.node_position, graph.edge_nodes, anchored, fields, node_mass)
    jacobian = stitch.jacobian(stitch.pose(np.zeros(fields.count)))
    flat = jacobian.reshape(-1, fields.count)
    m_r = flat.T @ (mass @ flat)
    k_r = flat.T @ (stiffness @ flat)
    m_r, k_r = 0.5 * (m_r + m_r.T), 0.5 * (k_r + k_r.T)
    # A combination of columns can move nothing at rest yet carry chord strain around a
    # loop (a corrector less the modes that span its motion): J0 does not see it, so M_r
    # would scale it up without bound, and at finite rotation that strain opens the
    # loop. Measure columns by motion and strain together, N = M_r + S^T m_e S (edge
    # masses m_e, kg), and drop what has (almost) no motion for its strain.
    edge_mass = (graph.material.density * section_properties(graph.section).area
                 * graph.edge_length)
    n_r = m_r + np.einsum("eik,e,eil->kl", fields.strain, edge_mass, fields.strain)
    scale = 1.0 / np.sqrt(np.maximum(np.diag(n_r), 1e-300))
    values, vectors = np.linalg.eigh(scale[:, None] * n_r * scale[None, :])
    keep = values > RITZ_DROP * values.max()  # columns the others span
    span = scale[:, None] * vectors[:, keep] / np.sqrt(values[keep])  # N-orthonormal
    motion, inside = np.linalg.eigh(span.T @ m_r @ span)  # in (0, 1]: motion's share
    moving = motion > MOTION_SHARE
    transform = span @ inside[:, moving] / np.sqrt(motion[moving])
    k_o = transform.T @ k_r @ transform
    eigenvalue, rotation = scipy.linalg.eigh(0.5 * (k_o + k_o.T))
    transform = transform @ rotation
    turned = Fields(*(np.ascontiguousarray(getattr(fields, name) @ transform)
                      for name in ("rotation", "strain", "displacement")))
    return turned, eigenvalue


def node_masses(graph: RodGraph) -> np.ndarray:
    """(N,) kg: half of every rod's mass at each of its nodes (the floating parts' weights)."""
    line_density = graph.material.density * section_properties(graph.section).area
    mass = np.zeros(graph.node_count)
    np.add.at(mass, graph.edge_nodes.ravel(),
              np.repeat(0.5 * line_density * graph.edge_length, 2))
    return mass


def rigid_shapes(graph: RodGraph, fixed: np.ndarray, node_mass: np.ndarray) -> np.ndarray:
    """(N, 6, r) linear rigid motions of the parts that no node holds in position: three
    translations each, and three rotations about the part's centre of mass where no node of
    it holds its rotation either (``fixed`` (N, 6) bool)."""
    from scipy.sparse import csgraph

    edges = graph.edge_nodes
    n = graph.node_count
    adjacency = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])),
                              shape=(n, n))
    _, label = csgraph.connected_components(adjacency, directed=False)
    columns = []
    for part in np.unique(label):
        members = np.flatnonzero(label == part)
        if fixed[members, :3].any():
            continue
        centre = node_mass[members] @ graph.node_position[members] / node_mass[members].sum()
        arm = graph.node_position[members] - centre
        for axis in range(3):
            shape = np.zeros((n, 6))
            shape[members, axis] = 1.0
            columns.append(shape)
        if not fixed[members, 3:].any():
            for axis in range(3):
                shape = np.zeros((n, 6))
                shape[members, :3] = np.cross(np.eye(3)[axis], arm)
                shape[members, 3 + axis] = 1.0
                columns.append(shape)
    return np.stack(columns, axis=-1) if columns else np.zeros((n, 6, 0))


def build_basis(graph: RodGraph, modes: np.ndarray, eigenvalue: np.ndarray, loads,
                fixed: np.ndarray) -> tuple[ReducedBasis, StitchMap]:
    """The basis of the module docstring and its map for one run.

    Args:
        graph: the rod graph.
        modes: (N, 6, m) the modes file's shapes (``ModalBasis.shape`` moved).
        eigenvalue: (m,) their eigenvalues, 1/s^2 (the inertia-relief shift's scale).
        loads: the scenario's ``LoadSet``: one static shape per pattern (at rest the node
            frame is the world's, so "node" loads take their values as given).
        fixed: (N, 6) bool fixed DOFs.
    """
    stiffness, mass = assemble(graph)
    fixed = np.asarray(fixed, dtype=bool)
    anchored = fixed[:, :3].all(axis=1)
    weight = node_masses(graph)
    rigid = rigid_shapes(graph, fixed, weight)
    free = np.flatnonzero(~fixed.ravel())
    elastic = eigenvalue[eigenvalue > 1e-6 * max(float(eigenvalue.max(initial=0.0)), 1.0)]
    shift = 1e-8 * float(elastic[0]) if elastic.size else 1e-8
    solve = FreeSolver(stiffness, free, mass=mass,
                       rigid=rigid.reshape(6 * graph.node_count, -1), shift=shift)
    parts = [node_fields(graph, modes), node_fields(graph, rigid)]
    shapes = []
    for pattern in loads.patterns:
        load = np.zeros((graph.node_count, 6))
        np.add.at(load, pattern.nodes, pattern.values)
        shapes.append(solve(load.reshape(-1)))
    if ACCELERATION_SHAPES and np.any(loads.gravity):
        for axis in range(3):  # the weight seen from turned parts: every direction
            shapes.append(solve(uniform_acceleration_load(mass, np.eye(3)[axis]).reshape(-1)))
    if shapes:
        parts.append(node_fields(graph, np.stack(shapes, axis=-1).reshape(
            graph.node_count, 6, -1)))
    closing = closing_edges(graph, anchored)
    if closing.size:
        parts.append(correctors(graph, solve, closing))
    counts = {"modes": modes.shape[-1], "rigid": rigid.shape[-1], "static": len(shapes),
              "correctors": 3 * closing.size}
    fields, values = ritz(graph, concatenate(parts), stiffness, mass, anchored, weight)
    stitch = StitchMap(graph.node_position, graph.edge_nodes, anchored, fields, weight)
    return ReducedBasis(fields=fields, eigenvalue=values, counts=counts), stitch
