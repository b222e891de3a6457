"""The global sparse system over the free DOFs: pattern, scatter, linear solves, Newton.

DOFs are node-major, (x, y, z, phi_x, phi_y, phi_z) per node (``assembly``'s layout), the
rotation DOFs spatial increments. ``Scatter`` finds, once, where every entry of the
element blocks (E, 12, 12) and node blocks (N, 6, 6) lands in the CSR matrix of the free
DOFs (entries in a fixed row or column are dropped); each assembly is then one
``np.bincount`` over those positions, no Python loop over elements. ``SparseSolver``
factorizes with CHOLMOD (symbolic analysis once, numeric factorization in place each
call) when the matrix is symmetric and CHOLMOD is installed, and with SuperLU otherwise,
or when CHOLMOD finds the matrix not positive definite (which it records: past a limit
point of a static path, the tangent is indefinite). ``newton`` is the shared iteration.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from rodsim.errors import SimulationError
from rodsim.modal.eigen import cholmod_available


class Scatter:
    """Assembly of element and node blocks into the (n_free, n_free) CSR matrix.

    Args:
        edge_nodes: (E, 2) node indices.
        free: (6N,) bool, the DOFs that are unknowns.
    """

    def __init__(self, edge_nodes: np.ndarray, free: np.ndarray) -> None:
        node_count = free.size // 6
        index = np.full(free.size, -1, dtype=np.int64)
        index[free] = np.arange(int(free.sum()))
        self.free = free
        self.size = int(free.sum())
        self.element_dofs = (6 * edge_nodes[:, :, None] + np.arange(6)).reshape(-1, 12)
        node_dofs = (6 * np.arange(node_count)[:, None] + np.arange(6))
        parts = []
        for dofs in (self.element_dofs, node_dofs):
            rows = index[dofs][:, :, None]
            cols = index[dofs][:, None, :]
            rows, cols = np.broadcast_arrays(rows, cols)
            keep = ((rows >= 0) & (cols >= 0)).ravel()
            parts.append((np.flatnonzero(keep), rows.ravel()[keep] * self.size
                          + cols.ravel()[keep]))
        keys = np.concatenate([key for _, key in parts])
        unique, inverse = np.unique(keys, return_inverse=True)
        split = parts[0][1].size
        self._element_take, self._element_slot = parts[0][0], inverse[:split]
        self._node_take, self._node_slot = parts[1][0], inverse[split:]
        rows, cols = np.divmod(unique, self.size)
        # The pattern is structurally symmetric: A^T's data is A's data in this order.
        self.transpose = np.searchsorted(unique, cols * self.size + rows)
        self.indices = cols.astype(np.int32)
        self.indptr = np.zeros(self.size + 1, dtype=np.int32)
        np.cumsum(np.bincount(rows, minlength=self.size), out=self.indptr[1:])
        self.nnz = int(unique.size)
        self._node_count = node_count

    def matrix(self, element_blocks: np.ndarray | None,
               node_blocks: np.ndarray | None = None) -> sp.csr_matrix:
        """CSR (n_free, n_free) of the summed blocks: ``element_blocks`` (E, 12, 12) on
        each edge's DOFs, ``node_blocks`` (N, 6, 6) on each node's (either may be None)."""
        data = np.zeros(self.nnz)
        if element_blocks is not None:
            data += np.bincount(self._element_slot,
                                weights=element_blocks.reshape(-1)[self._element_take],
                                minlength=self.nnz)
        if node_blocks is not None:
            data += np.bincount(self._node_slot,
                                weights=node_blocks.reshape(-1)[self._node_take],
                                minlength=self.nnz)
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.size, self.size))

    def symmetric_part(self, matrix: sp.csr_matrix) -> sp.csr_matrix:
        """(A + A^T) / 2 of a matrix assembled here, with the same pattern."""
        data = 0.5 * (matrix.data + matrix.data[self.transpose])
        return sp.csr_matrix((data, self.indices, self.indptr), shape=matrix.shape)

    def gather(self, element_vectors: np.ndarray) -> np.ndarray:
        """(N, 6) nodal sums of element vectors (E, 12)."""
        summed = np.bincount(self.element_dofs.ravel(), weights=element_vectors.ravel(),
                             minlength=6 * self._node_count)
        return summed.reshape(-1, 6)


class SparseSolver:
    """Factorizes the Newton matrices of one ``Scatter`` pattern and solves with them.

    Symmetric matrices: CHOLMOD where installed (the symbolic factorization is done once
    and reused), SuperLU otherwise or when CHOLMOD finds the matrix not positive definite
    (``positive_definite`` records which: None when not known). Non-symmetric matrices
    (dynamics, follower loads): GMRES preconditioned by CHOLMOD on the symmetric part
    (the skew part is a few percent of it, so GMRES converges in a few iterations to
    ``GMRES_TOLERANCE``); SuperLU where that fails or CHOLMOD is missing. Measured on the
    170-node lattice: CHOLMOD 1.3 ms a factorization against SuperLU's 6 ms.
    """

    SUPERNODAL_SIZE = 20000
    GMRES_TOLERANCE = 1e-10  # relative; ~9 iterations (20-fold each) on the lattice
    GMRES_ITERATIONS = 40

    def __init__(self, scatter: Scatter, *, use_cholmod: bool | None = None) -> None:
        self.scatter = scatter
        self.use_cholmod = cholmod_available() if use_cholmod is None else use_cholmod
        self._symbolic = None
        self._solve: Callable[[np.ndarray], np.ndarray] | None = None
        self.positive_definite: bool | None = None
        self.factorizations = 0  # matrices factorized (Newton statistics)

    def _cholesky(self, matrix: sp.csr_matrix):
        """(CHOLMOD's solve, positive definite) for a symmetric matrix of the pattern;
        (None, False) when CHOLMOD refuses it. Simplicial LDL^T below ``SUPERNODAL_SIZE``
        DOFs (definite iff D > 0; it factorizes indefinite matrices too), supernodal LL^T
        above (it refuses indefinite ones)."""
        from sksparse.cholmod import CholmodNotPositiveDefiniteError, analyze

        # A symmetric CSR matrix's arrays are its CSC arrays.
        csc = sp.csc_matrix((matrix.data, matrix.indices, matrix.indptr), shape=matrix.shape)
        supernodal = matrix.shape[0] >= self.SUPERNODAL_SIZE
        if self._symbolic is None:
            self._symbolic = analyze(csc, mode="supernodal" if supernodal else "simplicial")
        try:
            self._symbolic.cholesky_inplace(csc)
        except CholmodNotPositiveDefiniteError:
            return None, False
        definite = supernodal or bool(self._symbolic.D().min() > 0)
        return self._symbolic.solve_A, definite

    def factorize(self, matrix: sp.csr_matrix, *, symmetric: bool) -> None:
        """Prepare ``solve`` for the (n, n) CSR ``matrix`` of the pattern."""
        self.positive_definite = None
        self._solve = None
        self.factorizations += 1
        if self.use_cholmod:
            base = matrix if symmetric else self.scatter.symmetric_part(matrix)
            cholesky, definite = self._cholesky(base)
            if symmetric:
                self.positive_definite = definite
                # Indefinite (past a limit point): SuperLU, which pivots.
                self._solve = cholesky if definite else None
            elif cholesky is not None:
                self._solve = self._gmres(matrix, cholesky)
        if self._solve is None:
            self._solve = spla.splu(matrix.tocsc()).solve

    def _gmres(self, matrix, preconditioner):
        def solve(rhs: np.ndarray) -> np.ndarray:
            x = gmres(matrix, preconditioner, rhs, tolerance=self.GMRES_TOLERANCE,
                      iterations=self.GMRES_ITERATIONS)
            if x is None:  # not converged: factorize the matrix itself from now on
                self._solve = spla.splu(matrix.tocsc()).solve
                return self._solve(rhs)
            return x

        return solve

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """x (n,) with the last factorized matrix A: A x = rhs (n,)."""
        return self._solve(rhs)


def gmres(matrix: sp.csr_matrix, preconditioner: Callable[[np.ndarray], np.ndarray],
          rhs: np.ndarray, *, tolerance: float, iterations: int) -> np.ndarray | None:
    """x with |rhs - A x| <= tolerance |rhs|, by right-preconditioned GMRES (one cycle of at
    most ``iterations`` Arnoldi vectors, Gram-Schmidt twice, Givens rotations), or None.

    Right preconditioning keeps the true residual; written out because scipy's general
    ``gmres`` took twice as long on the lattice's Newton matrix (1.2 against 0.66 ms).
    """
    size = float(np.linalg.norm(rhs))
    if size == 0.0:
        return np.zeros_like(rhs)
    basis = np.empty((iterations + 1, rhs.size))
    hessenberg = np.zeros((iterations + 1, iterations))
    cosine, sine = np.zeros(iterations), np.zeros(iterations)
    target = np.zeros(iterations + 1)
    basis[0], target[0] = rhs / size, size
    for j in range(iterations):
        w = matrix @ preconditioner(basis[j])
        h = basis[:j + 1] @ w
        w -= h @ basis[:j + 1]
        again = basis[:j + 1] @ w
        w -= again @ basis[:j + 1]
        column = np.append(h + again, np.linalg.norm(w))
        basis[j + 1] = w / column[-1]
        for i in range(j):  # the earlier rotations
            column[i], column[i + 1] = (cosine[i] * column[i] + sine[i] * column[i + 1],
                                        -sine[i] * column[i] + cosine[i] * column[i + 1])
        radius = float(np.hypot(column[j], column[j + 1]))
        cosine[j], sine[j] = column[j] / radius, column[j + 1] / radius
        column[j], column[j + 1] = radius, 0.0
        hessenberg[:j + 2, j] = column
        target[j + 1], target[j] = -sine[j] * target[j], cosine[j] * target[j]
        if abs(target[j + 1]) <= tolerance * size:
            y = scipy.linalg.solve_triangular(hessenberg[:j + 1, :j + 1], target[:j + 1])
            return preconditioner(y @ basis[:j + 1])
    return None


@dataclass(frozen=True)
class NewtonOutcome:
    """``point`` the last iterate, ``converged``, ``iterations`` (linear solves), the weighted
    residual ``norm`` and its ``scale``, ``reason`` (why it stopped, for messages) and
    ``error`` the last ``SimulationError`` a trial raised (None if none)."""

    point: object
    converged: bool
    iterations: int
    norm: float
    scale: float
    reason: str
    error: SimulationError | None = None


class Linearization:
    """What ``newton`` needs of r at one iterate: ``residual`` (n,), ``scale`` (the size
    of the forces that balance, N), ``symmetric`` (whether ``matrix()`` is), and
    ``matrix()`` the (n, n) CSR derivative dr/dz, computed only when asked for."""

    residual: np.ndarray
    scale: float
    symmetric: bool

    def matrix(self) -> sp.csr_matrix:
        raise NotImplementedError


LINE_SEARCH_HALVINGS = 5
REFRESH = 0.01  # keep the factorization while each correction shrinks 100-fold
# ``patience``: converging once the last update is below this fraction of the largest (the
# statics given up at 10 updates were at 4-11% of it; two at 1.4% and 1.7% converged later)
PROGRESS = 0.025
SLOW = (0.7, 4)  # damped Newton gives up after 4 slow updates in a row (see ``newton``)


def _stale_pays(rate: float, reduction: float, budget: int, left: int) -> bool:
    """Whether updates with the factorization at hand, contracting the residual by ``rate``
    each (the last update's), reach the ``reduction`` still needed in at most ``budget``
    updates (and within the ``left`` updates allowed): cheaper than a new matrix when a
    matrix costs more than ``budget`` residuals."""
    if budget <= 0 or not 0.0 < rate < 1.0 or reduction >= 1.0:
        return budget > 0 and reduction >= 1.0
    needed = np.log(reduction) / np.log(rate)
    return bool(needed <= min(budget, left))


def newton(evaluate: Callable[[object], Linearization], start: object, *,
           move: Callable[[object, np.ndarray, float], object], solver: SparseSolver,
           weights: np.ndarray, update_weights: np.ndarray, tolerance: float,
           iterations: int, increment: Callable[[object], float], rounding: float = 0.0,
           damped: bool = True, stale_updates: int = 0, patience: int = 0) -> NewtonOutcome:
    """Newton iterations on r(point) = 0 from ``start``, at most ``iterations`` updates.

    ``move(point, update, step)`` is the point moved by ``step`` times the update (n,)
    (additive for the time step's unknowns, multiplicative for rotations in statics);
    ``Linearization.matrix`` must be the derivative of r along that move at step 0.
    Converged when |W r| <= tolerance * scale (W = ``weights`` (n,): moments divided by
    a length so that they compare with forces), or when the next correction is at most
    ``tolerance`` times ``increment(point)`` (the size of the whole step, m, as |V u|)
    plus ``rounding`` (m, the positions' resolution): it is applied, and Newton's error
    is then about its square. The second test matters for stiff rods under soft loads, whose
    residual cannot fall below its rounding, about eps (E A / l) |x| per node (a steel
    pendulum: 2e-8 of its forces).

    Damping (``damped``): the natural monotonicity test (Deuflhard): a trial is accepted
    when its simplified correction A^-1 r(trial), with the factorization at hand, is
    smaller than the update that led to it (sizes |V u|, V = ``update_weights``:
    rotations times a length). A residual norm would reject the good first steps of
    stiff rods (a linear step stretches them: r grows a hundredfold while the
    configuration gets closer). Undamped, every valid trial is accepted (the time
    stepper's fallback is a shorter step; measured: fewer split steps than with the
    test). Rejected trials are halved, up to ``LINE_SEARCH_HALVINGS`` times; a trial
    that is not finite or turns an element past its limit (any ``SimulationError`` of
    ``evaluate``) is always rejected. The factorization is kept while the corrections shrink
    ``REFRESH``-fold per update (the simplified correction is then the next update) and
    renewed otherwise, or when a kept one fails the test. Undamped, with ``stale_updates``
    k > 0, it is also kept when the last update's contraction of the residual, repeated,
    reaches the tolerance in at most k more updates (modified Newton: cheaper where a
    matrix costs more than k residuals; the tolerance tests are the same).

    ``patience`` p > 0: give up after p updates unless converging by then (the last update
    below ``PROGRESS`` of the largest), for callers with a cheaper fallback than wandering
    on (statics halves the increment).
    """
    point = start
    try:
        current = evaluate(point)
    except SimulationError as error:
        return NewtonOutcome(point, False, 0, np.inf, 0.0, str(error), error)
    norm = float(np.linalg.norm(weights * current.residual))
    update, refactor, reused, slow, largest, size = None, True, False, 0, 0.0, 0.0
    for iteration in range(iterations + 1):
        if norm <= tolerance * current.scale:
            return NewtonOutcome(point, True, iteration, norm, current.scale, "converged")
        if iteration == iterations:
            break
        if patience and iteration >= patience and size > PROGRESS * largest:
            return NewtonOutcome(point, False, iteration, norm, current.scale,
                                 f"not converging after {iteration} updates (the last was "
                                 f"{size / largest:.1%} of the largest)")
        if refactor:
            solver.factorize(current.matrix(), symmetric=current.symmetric)
            refactor, reused = False, False
        if update is None:
            update = solver.solve(-current.residual)
        if not np.all(np.isfinite(update)):
            return NewtonOutcome(point, False, iteration + 1, norm, current.scale,
                                 "the Newton matrix is singular")
        size = float(np.linalg.norm(update_weights * update))
        if size <= tolerance * increment(point) + rounding:
            return NewtonOutcome(move(point, update, 1.0), True, iteration + 1, norm,
                                 current.scale, "converged (correction)")
        step, reason, accepted, correction, failure = 1.0, "", False, None, None
        for _ in range(1 if reused else LINE_SEARCH_HALVINGS + 1):
            trial = move(point, update, step)
            try:
                candidate = evaluate(trial)
                trial_norm = float(np.linalg.norm(weights * candidate.residual))
                if damped:
                    correction = solver.solve(-candidate.residual)
            except SimulationError as error:
                reason, failure = str(error), error
            else:
                if not damped:
                    accepted = bool(np.isfinite(trial_norm))
                elif np.isfinite(trial_norm):
                    change = float(np.linalg.norm(update_weights * correction))
                    accepted = trial_norm <= tolerance * candidate.scale or change < size
                if accepted:
                    break
            step *= 0.5
        if not accepted:
            if reused:  # a kept factorization failed: renew it here and retry
                update, refactor = None, True
                continue
            return NewtonOutcome(point, False, iteration + 1, norm, current.scale,
                                 reason or "no damped update passes the monotonicity test",
                                 failure)
        # Keep the factorization while convergence is fast: the simplified correction
        # (damped) or the residual (undamped) shrank REFRESH-fold.
        if damped:
            keep = step == 1.0 and change <= REFRESH * size
        else:
            keep = step == 1.0 and (trial_norm <= REFRESH * norm or _stale_pays(
                trial_norm / norm, tolerance * candidate.scale / trial_norm, stale_updates,
                iterations - iteration - 2))
        point, current, norm = trial, candidate, trial_norm
        largest = max(largest, size)
        if damped:
            slow = slow + 1 if step < 1.0 or change >= SLOW[0] * size else 0
            if slow == SLOW[1]:
                return NewtonOutcome(point, False, iteration + 1, norm, current.scale,
                                     f"{SLOW[1]} updates in a row were shortened or shrank "
                                     f"the correction by less than {1 - SLOW[0]:.0%}")
        update = correction if damped and keep else None
        refactor, reused = not keep, keep
    return NewtonOutcome(point, False, iterations, norm, current.scale,
                         f"the residual is {norm / max(current.scale, 1e-300):.2e} of the "
                         f"forces after {iterations} iterations")
