"""World positions of the nodes from modal amplitudes: linear, warped, or stitched by edges.

With U (N, 3, m) the translational rows of the modes and Psi (N, 3, m) the rotational ones,
u_i = U_i q is node i's displacement in its local frame and w_i = Psi_i q its rotation
vector. Three reconstructions:

- ``linear_positions``: x_i = x0_i + u_i (small deformation);
- ``warped_positions``: x_i = x0_i + R~(w_i) u_i, the closed-form warp of SPEC §2 (exact for
  rigid motion, but it shortens strongly bent rods: a rod bent into a quarter circle by a
  tip moment comes out with its tip at (s/2, s/2) instead of (0.64 s, 0.64 s));
- ``EdgeStitcher``: every edge (i, j) is carried by the mean rotation of its nodes,
  w_e = (w_i + w_j) / 2, as a rigid chord plus the small strain left after removing that
  rotation: c_e = R(w_e) (d_e + u_j - u_i - w_e x d_e), with d_e the rest edge. The
  positions are the least-squares fit of x_j - x_i = c_e over all edges with the nodes of
  fixed position held at rest (floating parts are placed at the warp's mean), one sparse
  Laplacian factorized once. On a tree this is the exact edge-by-edge integration; pure
  bending keeps every edge length and gives the inscribed polygon of the bent arc.

The warp kernels (``rodsim.methods.warping.kernels``) are compiled with numba when available.
"""

from __future__ import annotations

import numpy as np

from rodsim.rotations import rotate


def linear_positions(rest: np.ndarray, translation: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(N, 3) x0 + U q in m, for ``rest`` (N, 3), ``translation`` (N, 3, m), ``q`` (m,)."""
    return rest + translation @ q


def warped_positions(rest: np.ndarray, translation: np.ndarray, rotation: np.ndarray,
                     q: np.ndarray, velocity_q: np.ndarray | None = None):
    """(N, 3) x0 + R~(Psi q) U q in m, and with ``velocity_q`` the velocities R(w) U q'
    (N, 3) m/s (the local velocities turned into the world, paper eq. 10), else None."""
    from rodsim.methods.warping.kernels import warp_positions  # numba's, when installed

    return warp_positions(rest, translation, rotation, q, velocity_q)


class EdgeStitcher:
    """Positions stitched from rotated edge chords (see the module docstring).

    Bound to one graph: ``rest`` (N, 3) m, ``edge_nodes`` (E, 2), ``anchored`` (N,) bool
    nodes whose position is fixed. The reduced graph Laplacian is factorized once.
    """

    def __init__(self, rest: np.ndarray, edge_nodes: np.ndarray, anchored: np.ndarray):
        import scipy.sparse as sp
        from scipy.sparse import csgraph
        from scipy.sparse.linalg import splu

        self.rest = np.asarray(rest, dtype=np.float64)
        self.edges = np.asarray(edge_nodes, dtype=np.int64)
        node_count, edge_count = self.rest.shape[0], self.edges.shape[0]
        self.rest_edge = self.rest[self.edges[:, 1]] - self.rest[self.edges[:, 0]]
        rows = np.repeat(np.arange(edge_count), 2)
        incidence = sp.csr_matrix((np.tile([-1.0, 1.0], edge_count), (rows, self.edges.ravel())),
                                  shape=(edge_count, node_count))
        self.incidence_t = incidence.T.tocsr()
        laplacian = (self.incidence_t @ incidence).tocsr()
        anchored = np.asarray(anchored, dtype=bool).copy()
        # Each connected part without a fixed node gets one provisional anchor (its first
        # node, at its warped position); the part is then shifted to the warp's mean.
        _, labels = csgraph.connected_components(laplacian, directed=False)
        self.floating: list[np.ndarray] = []
        for label in np.unique(labels):
            members = np.flatnonzero(labels == label)
            if not anchored[members].any():
                anchored[members[0]] = True
                self.floating.append(members)
        self.anchored = anchored
        self.free = ~anchored
        self._coupling = laplacian[self.free][:, anchored]
        reduced = laplacian[self.free][:, self.free]
        self._solve = splu(reduced.tocsc()).solve if reduced.shape[0] else None

    def positions(self, translation: np.ndarray, rotation: np.ndarray, q: np.ndarray,
                  warped: np.ndarray) -> np.ndarray:
        """(N, 3) stitched positions, m; ``warped`` (N, 3) are the closed-form positions
        (they place the anchors of floating parts and keep fixed nodes where they are)."""
        w = rotation @ q
        u = translation @ q
        first, second = self.edges[:, 0], self.edges[:, 1]
        mean = 0.5 * (w[first] + w[second])
        local = self.rest_edge + u[second] - u[first] - np.cross(mean, self.rest_edge)
        chords = rotate(mean, local)
        rhs = self.incidence_t @ chords
        result = warped.copy()
        if self._solve is not None:
            result[self.free] = self._solve(rhs[self.free] - self._coupling @ warped[self.anchored])
        for members in self.floating:
            result[members] += warped[members].mean(axis=0) - result[members].mean(axis=0)
        return result
