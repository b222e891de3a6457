"""The kinematic map of ``modal_exact``: reduced coordinates q -> node positions and rotations.

Rotation-strain coordinates. A basis column holds a rotation vector per node (W, rad) and
a chord strain per edge (S, m, in the edge's turned frame). At q the node rotations and
the edge chords are

    R_i = exp([w_i]),  w = W q;      c_e = exp([wbar_e]) (d_e + eps_e),  eps = S q,

wbar_e the mean of the edge's two node rotation vectors and d_e its rest chord. The node
positions are the least-squares fit of x_j - x_i = c_e over all edges (one sparse graph
Laplacian, factorized once), nodes of fixed position held at rest. A part that nothing
holds is fitted with its first node held and then shifted so that its mass-weighted mean
displacement is T q (T: the basis columns' mean node displacement), so rigid translation
is a coordinate like any other.

Why this map. A rigid rotation of any part is a uniform w: exact at any angle. On a tree
the fit integrates the chords edge by edge, so every configuration of the full model is
reachable with the right (w, eps). Around a loop the chords close only if (w, eps) is
compatible; a linear space of fields is compatible only to first order, and a misfit
becomes chord strain, which the exact (full model's) energy punishes through the axial
stiffness: the locking that the basis's dislocation correctors remove (``basis``).

Derivatives, for the reduced (Lagrangian) dynamics: ``jacobian`` (dX/dq: positions and
*spatial* rotation increments, delta R R^T), ``apply`` (J dq), ``transpose`` (J^T r for
node forces and moments r) and ``curvature`` (d^2 X / ds^2 along q + s v: the J' q' term of
the accelerations). For a rotation exp(w + s a) the spatial rate is Omega = J_l(w) a and

    Omega' = (w . a) [(b'/t) w x a + (c'/t) w x (w x a)] + c a x (w x a),

with b = (1 - cos t) / t^2, c = (t - sin t) / t^3 the left Jacobian's coefficients (series
below ``SERIES_ANGLE``). All arrays are float64; positions in m, rotations in rad.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from rodsim.rotations import (
    SERIES_ANGLE,
    apply_left_jacobian,
    exp_map,
    rotate,
    rotation_coefficients,
)

# Taylor coefficients of b'(t)/t = sum (-1)^k 2k / (2k+2)! t^(2k-2) and
# c'(t)/t = sum (-1)^k 2k / (2k+3)! t^(2k-2), k = 1..8 (t < 0.5: the next term < 1e-20).
_FACT = np.cumprod(np.r_[1.0, np.arange(1.0, 22.0)])
_DB = np.array([(-1) ** k * 2 * k / _FACT[2 * k + 2] for k in range(1, 9)])
_DC = np.array([(-1) ** k * 2 * k / _FACT[2 * k + 3] for k in range(1, 9)])


def _horner(coefficients: np.ndarray, t2: np.ndarray) -> np.ndarray:
    out = np.full_like(t2, coefficients[-1])
    for value in coefficients[-2::-1]:
        out = out * t2 + value
    return out


def rotation_rate_derivative(w: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Omega' (..., 3): d/ds [J_l(w + s a) a] at s = 0 (see the module docstring)."""
    t2 = np.einsum("...i,...i->...", w, w)
    t = np.sqrt(t2)
    small = t < SERIES_ANGLE
    s = np.where(small, 1.0, t)
    sin, cos = np.sin(s), np.cos(s)
    db = np.where(small, _horner(_DB, t2), (s * sin - 2.0 * (1.0 - cos)) / s**4)
    dc = np.where(small, _horner(_DC, t2), ((1.0 - cos) * s - 3.0 * (s - sin)) / s**5)
    _, _, c = rotation_coefficients(w)
    wa = np.cross(w, a)
    dot = np.einsum("...i,...i->...", w, a)[..., None]
    return dot * (db[..., None] * wa + dc[..., None] * np.cross(w, wa)) \
        + c[..., None] * np.cross(a, wa)


@dataclass(frozen=True, eq=False)
class Fields:
    """Rotation-strain fields of k basis columns: ``rotation`` W (N, 3, k) rad, ``strain``
    S (E, 3, k) m, ``displacement`` U (N, 3, k) m (the columns' node displacements at
    linear order; only their mass-weighted means are used, for parts that float)."""

    rotation: np.ndarray
    strain: np.ndarray
    displacement: np.ndarray

    @property
    def count(self) -> int:
        return int(self.rotation.shape[-1])


@dataclass(frozen=True, eq=False)
class LocalPose:
    """The map at one q: node rotation vectors w (N, 3), rotations R (N, 3, 3), edge mean
    rotation vectors wbar (E, 3), chords c (E, 3) and node positions x (N, 3)."""

    q: np.ndarray
    w: np.ndarray
    rotation: np.ndarray
    wbar: np.ndarray
    chord: np.ndarray
    position: np.ndarray


class StitchMap:
    """The map of the module docstring for one graph and basis.

    Args:
        rest: (N, 3) rest positions, m.
        edge_nodes: (E, 2) node indices.
        anchored: (N,) bool, nodes whose position is fixed (held at ``rest``).
        fields: the basis (``Fields``).
        node_mass: (N,) kg, weights of a floating part's mean.
    """

    def __init__(self, rest: np.ndarray, edge_nodes: np.ndarray, anchored: np.ndarray,
                 fields: Fields, node_mass: np.ndarray) -> None:
        self.rest = np.asarray(rest, dtype=np.float64)
        self.edges = np.asarray(edge_nodes, dtype=np.int64)
        self.fields = fields
        n, e = self.rest.shape[0], self.edges.shape[0]
        self.rest_chord = self.rest[self.edges[:, 1]] - self.rest[self.edges[:, 0]]
        rows = np.repeat(np.arange(e), 2)
        incidence = sp.csr_matrix((np.tile([-1.0, 1.0], e), (rows, self.edges.ravel())),
                                  shape=(e, n))
        laplacian = (incidence.T @ incidence).tocsr()
        held = np.asarray(anchored, dtype=bool).copy()
        _, label = csgraph.connected_components(laplacian, directed=False)
        self.floating: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        for part in np.unique(label):
            members = np.flatnonzero(label == part)
            if not held[members].any():
                held[members[0]] = True  # provisional: the part is shifted after the fit
                weight = node_mass[members] / node_mass[members].sum()
                mean = np.einsum("n,nik->ik", weight, fields.displacement[members])
                self.floating.append((members, weight, mean))
        self.free = np.flatnonzero(~held)
        self._incidence_t = incidence.T.tocsr()[self.free]
        self._incidence = incidence[:, self.free].tocsc()
        self._held_rhs = (incidence.T.tocsr()[self.free] @ incidence[:, held]
                          @ self.rest[held])
        reduced = laplacian[self.free][:, self.free].tocsc()
        self._solve = factorized(reduced) if self.free.size else None
        self._edge_w = 0.5 * (fields.rotation[self.edges[:, 0]]
                              + fields.rotation[self.edges[:, 1]])  # (E, 3, k)

    # -- the map ------------------------------------------------------------------------
    def pose(self, q: np.ndarray) -> LocalPose:
        """The configuration at q (k,)."""
        f = self.fields
        w = f.rotation @ q
        wbar = self._edge_w @ q
        chord = rotate(wbar, self.rest_chord + f.strain @ q)
        position = self.rest.copy()
        position[self.free] = self._fit(chord, self._held_rhs)
        for members, weight, mean in self.floating:
            position[members] += (self.rest[members].T @ weight + mean @ q
                                  - position[members].T @ weight)
        return LocalPose(q=q, w=w, rotation=exp_map(w), wbar=wbar, chord=chord,
                         position=position)

    def _fit(self, chords: np.ndarray, offset: np.ndarray | float = 0.0) -> np.ndarray:
        """(n_free, 3, ...) positions fitted to chords (E, 3, ...)."""
        shape = chords.shape
        rhs = self._incidence_t @ chords.reshape(shape[0], -1)
        if not np.isscalar(offset):
            rhs = rhs - offset.reshape(rhs.shape)
        return self._solve(rhs).reshape((self.free.size,) + shape[1:])

    def _shift(self, out: np.ndarray, columns: np.ndarray | None) -> None:
        """Floating parts: replace the fitted mean (of ``out`` (N, 3, ...)) by T columns."""
        for members, weight, mean in self.floating:
            correction = -np.einsum("n,ni...->i...", weight, out[members])
            if columns is not None:
                correction = correction + (mean @ columns)
            out[members] += correction

    def jacobian(self, pose: LocalPose) -> np.ndarray:
        """(N, 6, k) dX/dq: position rows (m) and spatial rotation rows (rad)."""
        f = self.fields
        k = f.count
        out = np.zeros((self.rest.shape[0], 6, k))
        out[:, 3:] = _apply_jl(pose.w, f.rotation)
        spin = _apply_jl(pose.wbar, self._edge_w)  # (E, 3, k)
        dchord = (np.cross(spin, pose.chord[:, :, None], axisa=1, axisb=1, axisc=1)
                  + _rotate_columns(pose.wbar, f.strain))
        if self.free.size:
            out[self.free, :3] = self._fit(dchord)
        self._shift(out[:, :3], np.eye(k))
        return out

    def apply(self, pose: LocalPose, dq: np.ndarray) -> np.ndarray:
        """(N, 6) J dq."""
        f = self.fields
        out = np.zeros((self.rest.shape[0], 6))
        out[:, 3:] = apply_left_jacobian(pose.w, f.rotation @ dq)
        spin = apply_left_jacobian(pose.wbar, self._edge_w @ dq)
        dchord = np.cross(spin, pose.chord) + rotate(pose.wbar, f.strain @ dq)
        if self.free.size:
            out[self.free, :3] = self._fit(dchord)
        self._shift(out[:, :3], dq)
        return out

    def curvature(self, pose: LocalPose, v: np.ndarray) -> np.ndarray:
        """(N, 6) d^2 X / ds^2 at s = 0 along q + s v: positions and the derivative of the
        spatial angular velocity (the accelerations' J' q' for q' = v)."""
        f = self.fields
        out = np.zeros((self.rest.shape[0], 6))
        a = f.rotation @ v
        out[:, 3:] = rotation_rate_derivative(pose.w, a)
        abar = self._edge_w @ v
        spin = apply_left_jacobian(pose.wbar, abar)
        rate = rotation_rate_derivative(pose.wbar, abar)
        turned = rotate(pose.wbar, f.strain @ v)
        second = (np.cross(rate, pose.chord)
                  + np.cross(spin, np.cross(spin, pose.chord) + 2.0 * turned))
        if self.free.size:
            out[self.free, :3] = self._fit(second)
        self._shift(out[:, :3], None)
        return out

    def transpose(self, pose: LocalPose, load: np.ndarray) -> np.ndarray:
        """(k,) J^T r for node forces and moments ``load`` (N, 6) (N, N m)."""
        f = self.fields
        force = load[:, :3]
        if self.floating:  # the shift moves every member of a part by the same vector
            force = force.copy()
            for members, weight, _ in self.floating:
                force[members] -= np.outer(weight, force[members].sum(axis=0))
        gradient = np.zeros((self.rest.shape[0], 3))
        if self.free.size:
            gradient[self.free] = self._solve(force[self.free])
        g_chord = gradient[self.edges[:, 1]] - gradient[self.edges[:, 0]]  # dE/dc (E, 3)
        g_spin = apply_left_jacobian(-pose.wbar, np.cross(pose.chord, g_chord))  # J_l^T
        g_strain = rotate(-pose.wbar, g_chord)
        g_rot = apply_left_jacobian(-pose.w, load[:, 3:])
        out = (np.einsum("nik,ni->k", f.rotation, g_rot)
               + np.einsum("eik,ei->k", self._edge_w, g_spin)
               + np.einsum("eik,ei->k", f.strain, g_strain))
        for members, _, mean in self.floating:
            out += mean.T @ load[members, :3].sum(axis=0)
        return out


def _apply_jl(w: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """J_l(w_i) applied to each column: w (n, 3), columns (n, 3, k) -> (n, 3, k)."""
    _, b, c = rotation_coefficients(w)
    wa = np.cross(w[:, :, None], columns, axisa=1, axisb=1, axisc=1)
    wwa = np.cross(w[:, :, None], wa, axisa=1, axisb=1, axisc=1)
    return columns + b[:, None, None] * wa + c[:, None, None] * wwa


def _rotate_columns(w: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """exp([w_e]) applied to each column: (n, 3), (n, 3, k) -> (n, 3, k)."""
    return exp_map(w) @ columns


def factorized(matrix: sp.csc_matrix):
    """A solve with the SPD ``matrix`` for (n,) or (n, r) right-hand sides: CHOLMOD where
    installed, SuperLU otherwise."""
    from rodsim.modal.eigen import cholmod_available

    if cholmod_available():
        from sksparse.cholmod import cholesky

        factor = cholesky(matrix)
        return factor.solve_A
    from scipy.sparse.linalg import splu

    return splu(matrix).solve
