"""Modal warping's per-node work in vectorized numpy: no compile, few numpy calls a step.

For graphs small enough that a numpy call's fixed cost (~1 us) outweighs its per-node
work, this is as fast as the compiled kernels of ``block_pass`` and costs no compile at
all (on the paper rod, 32 nodes: ~60 us a step against ~50 us compiled and 1-4 minutes of
compiling on a new machine). ``rodsim.methods.warping.stepper`` uses it below
``SMALL_NODES`` nodes, and for any size without numba or with a moving support.

``NodeTurns`` holds, at modal amplitudes q, what every node's part needs: its rotation
vector w_i = Psi_i q (rad), the coefficients a, b, c of ``rodsim.rotations`` at |w_i|,
and the skew matrices [w_i]x and w_i w_i^T, from which

- ``force``: f = sum_i Phi_i^T diag(R_i^T, R_i^T) F_i of world loads F_i (G_i = R_i^T F_i
  is F_i @ R_i, R_i = I + a [w]x + b [w]x^2), and its Jacobian df/dq = sum_i Left_i^T
  Right_i with Left_i = -([G_t,i]x Phi_t,i + [G_r,i]x Phi_r,i), Right_i = J_r(w_i) Psi_i
  (as ``kernels.rotated_force_numpy``);
- ``positions``: x_i = x0_i + R~(w_i) U_i q and velocities R(w_i) U_i q'.

Shapes: n nodes, m modes; ``phi`` (n, 6, m) node-major DOFs, ``psi`` (n, 3, m).
"""

from __future__ import annotations

import numpy as np

from rodsim.rotations import _SERIES_A, _SERIES_B, _SERIES_C, SERIES_ANGLE

SMALL_NODES = 512  # below this many nodes modal warping steps in numpy (see the docstring)

# (3, 9): (w @ _LEVI).reshape(3, 3) is the cross-product matrix [w]x.
_LEVI = np.zeros((3, 9))
for _k, (_i, _j, _sign) in enumerate(((0, 1, -1), (0, 2, 1), (1, 0, 1), (1, 2, -1),
                                       (2, 0, -1), (2, 1, 1))):
    _LEVI[(2, 1, 2, 0, 1, 0)[_k], 3 * _i + _j] = _sign
_POWERS = np.arange(_SERIES_A.size, dtype=np.float64)
_SERIES = np.stack([_SERIES_A, _SERIES_B, _SERIES_C], axis=1)  # (terms, 3)
_EYE = np.eye(3)


def skew_matrices(v: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) cross-product matrices, one matrix product."""
    return (v.reshape(-1, 3) @ _LEVI).reshape(*v.shape[:-1], 3, 3)


def rotation_terms(t2: np.ndarray) -> np.ndarray:
    """(n, 3) the coefficients (a, b, c) of ``rodsim.rotations`` at t^2 = ``t2`` (n,):
    their Taylor series below ``SERIES_ANGLE``, sin and cos above."""
    terms = (t2[:, None] ** _POWERS) @ _SERIES
    if t2.size and t2.max() >= SERIES_ANGLE * SERIES_ANGLE:
        big = t2 >= SERIES_ANGLE * SERIES_ANGLE
        x2 = t2[big]
        t = np.sqrt(x2)
        s, co = np.sin(t), np.cos(t)
        terms[big] = np.stack([s / t, (1.0 - co) / x2, (t - s) / (x2 * t)], axis=1)
    return terms


class NodeTurns:
    """The node rotations at modal amplitudes ``q`` (m,): ``w`` (n, 3) rad, ``terms``
    (n, 3) (a, b, c), ``skew`` (n, 3, 3) [w]x and ``outer`` (n, 3, 3) w w^T, for
    ``psi_rows`` (3 n, m) the rotational rows of n nodes' modes."""

    __slots__ = ("q", "w", "t2", "terms", "skew", "outer")

    def __init__(self, psi_rows: np.ndarray, q: np.ndarray) -> None:
        self.q = q
        w = (psi_rows @ q).reshape(-1, 3)
        self.w = w
        self.t2 = np.einsum("ij,ij->i", w, w)
        self.terms = rotation_terms(self.t2)
        self.skew = skew_matrices(w)
        self.outer = w[:, :, None] * w[:, None, :]

    def matrices(self, first: int, second: int) -> np.ndarray:
        """(n, 3, 3) I + x [w]x + y [w]x^2 with (x, y) the terms ``first``, ``second``
        (0, 1: the rotation R; 1, 2: the left Jacobian R~), [w]x^2 = w w^T - t^2 I."""
        x, y = self.terms[:, first, None, None], self.terms[:, second, None, None]
        out = x * self.skew + y * self.outer
        out += (1.0 - self.terms[:, second] * self.t2)[:, None, None] * _EYE
        return out


def force(turns: NodeTurns, phi_rows: np.ndarray, phi: np.ndarray, psi: np.ndarray,
          loads: np.ndarray, with_jacobian: bool):
    """(m,) modal force of world loads ``loads`` (n, 2, 3) (force, moment per node) turned
    into the node frames, and its (m, m) Jacobian or None. ``phi_rows`` (6 n, m) is ``phi``
    reshaped."""
    rotated = loads @ turns.matrices(0, 1)  # rows of R^T F
    value = rotated.reshape(-1) @ phi_rows
    if not with_jacobian:
        return value, None
    n, m = phi.shape[0], phi.shape[2]
    cross = skew_matrices(rotated)  # (n, 2, 3, 3)
    left = -(cross.transpose(0, 2, 1, 3).reshape(n, 3, 6) @ phi)
    right = np.swapaxes(turns.matrices(1, 2), 1, 2) @ psi  # J_r(w) Psi = R~(w)^T Psi
    return value, left.reshape(3 * n, m).T @ right.reshape(3 * n, m)


def positions(turns: NodeTurns, rest: np.ndarray, translation_rows: np.ndarray,
              velocity_q: np.ndarray | None = None):
    """(n, 3) warped positions x0 + R~(w) U q (m) and, with ``velocity_q``, velocities
    R(w) U q' (n, 3) m/s, else None; ``translation_rows`` (3 n, m) U."""
    u = (translation_rows @ turns.q).reshape(-1, 3)
    x = rest + np.einsum("nij,nj->ni", turns.matrices(1, 2), u)
    if velocity_q is None:
        return x, None
    ud = (translation_rows @ velocity_q).reshape(-1, 3)
    return x, np.einsum("nij,nj->ni", turns.matrices(0, 1), ud)
