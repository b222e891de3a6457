"""The reduced basis of ``modal_exact``: rotation-strain fields (``stitch.Fields``).

Columns, in this order:

- the modes file's vibration modes (rigid ones excluded: a free part's rigid motion is its
  own coordinate, ``stitch``'s mean shift and rotation field), as fields: W = psi,
  S_e = u_j - u_i - wbar_e x d_e (the chord strain left after the edge's mean rotation),
  U = u;
- the static shapes K^-1 f of the scenario's load patterns (and, with a moving support,
  of its uniform accelerations), so that the linear static response of every load is in
  the basis;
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
and K_r = diag(eigenvalue). Columns the others already span (relative M-norm below
``RITZ_DROP``) are dropped.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.sparse as sp

from rodsim.fem.elements import frame_element_matrices
from rodsim.fem.sections import section_properties
from rodsim.geometry.graph import RodGraph
from rodsim.methods.exact.stitch import Fields, StitchMap, _factorized

RITZ_DROP = 1e-9  # relative M-norm of a column left after the others are removed


@dataclass(frozen=True, eq=False)
class ReducedBasis:
    """The Ritz basis: ``fields`` (k columns), ``eigenvalue`` (k,) 1/s^2 of K_r (M_r = I),
    and how many columns came from each source: ``counts`` {"modes", "static",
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
    """Solves K_ff z = f on the free DOFs (CHOLMOD or SuperLU), for (6N,) or (6N, r)."""

    def __init__(self, stiffness: sp.spmatrix, free: np.ndarray) -> None:
        self.free = free
        self.size = free.size
        matrix = sp.csc_matrix(stiffness)[free][:, free]
        self._solve = _factorized(sp.csc_matrix(0.5 * (matrix + matrix.T)))

    def __call__(self, load: np.ndarray) -> np.ndarray:
        out = np.zeros(load.shape)
        out[self.free] = self._solve(load[self.free])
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
    # Drop columns the others span: an M-orthonormal basis of the span first.
    scale = 1.0 / np.sqrt(np.maximum(np.diag(m_r), 1e-300))
    values, vectors = np.linalg.eigh(scale[:, None] * m_r * scale[None, :])
    keep = values > RITZ_DROP * values.max()
    transform = scale[:, None] * vectors[:, keep] / np.sqrt(values[keep])
    k_o = transform.T @ k_r @ transform
    eigenvalue, rotation = scipy.linalg.eigh(0.5 * (k_o + k_o.T))
    transform = transform @ rotation
    turned = Fields(*(np.ascontiguousarray(getattr(fields, name) @ transform)
                      for name in ("rotation", "strain", "displacement")))
    return turned, eigenvalue
