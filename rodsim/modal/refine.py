"""Eigenpairs of spectra wider than double precision, refined with the stiffness's square
root (``rodsim.modal.eigen`` calls this; its module docstring says when and why).

``SquareRootPencil``: A = G^T G - sigma M applied through G (K = G^T G,
``rodsim.fem.assembly.strain_operator``), solved by conjugate gradients preconditioned by
the assembled matrix's factor; ``refine``: subspace iteration on A^-1 M with
Rayleigh-Ritz on |G x|^2; ``energy_residuals``: their residuals in A's norm;
``refined_zero_tolerance``: the zero threshold at the refined rounding level.
``PrecisionLimit``: what cannot be refined.
"""

from __future__ import annotations

import numpy as np

EPS = float(np.finfo(np.float64).eps)
# Refine with K = G^T G where eps lambda_scale / lambda_ref exceeds this: the assembled K then
# limits lambda_1's relative accuracy to about 2e-3..1e-2 times that ratio (measured on the
# clamped paper rod: 1.6e-5 at 7e-3, 1,000 elements; 1.2e-3 at 0.12, 2,000; 0.32 at 1.1e2,
# 10,000). cgal_dino (8e-4) and cgal_diplodocus (4e-3) stay below it, unrefined.
REFINE_SPREAD = 1e-2
REFINE_MAX_ITERATIONS = 60  # subspace iterations (a 10,000-node rod settles in about 6)
SOLVE_MAX_ITERATIONS = 100  # preconditioned CG steps per solve (about 5 at 10,000 nodes)
SOLVE_TOLERANCE = 1e-12  # relative preconditioned residual that ends a CG solve


class PrecisionLimit(ArithmeticError):
    """The pencil's spectrum spans more than the solver can resolve in double precision.

    ``spread`` is lambda_scale / lambda_ref (the highest DOF's K_ii / M_ii over the first
    eigenvalue past the rigid modes).
    """

    def __init__(self, message: str, spread: float) -> None:
        super().__init__(message)
        self.spread = spread


def refined_zero_tolerance(zero_tolerance: float, scale: float, reference: float) -> float:
    """The zero threshold after refinement with G: ``zero_tolerance`` (a fraction of
    lambda_scale, the assembled K's rounding scale) times sqrt(lambda_ref / lambda_scale),
    i.e. the same fraction of sqrt(lambda_ref lambda_scale), the scale of a refined
    Rayleigh quotient's rounding; far above a null vector's |G x|^2 (~eps^2 lambda_scale)
    and far below lambda_ref while lambda_scale / lambda_ref < 1e26."""
    return zero_tolerance * float(np.sqrt(max(reference, 0.0) / scale))


class SquareRootPencil:
    """A = G^T G - sigma M (Jacobi-scaled) applied through G, and solves with A by
    conjugate gradients preconditioned by the assembled matrix's factor."""

    def __init__(self, strain, mass, factor, *, shift: float,
                 spread: float) -> None:
        self.strain, self.mass, self.factor = strain, mass, factor
        self.shift, self.spread = shift, spread
        self.scale = float(np.max(strain.multiply(strain).sum(axis=0)))  # max K_ii (= /M_ii)

    def energy(self, x: np.ndarray) -> np.ndarray:
        """(k,) x_j^T A x_j = |G x_j|^2 - sigma x_j^T M x_j, without cancellation in G."""
        strained = self.strain @ x
        return np.sum(strained * strained, axis=0) - self.shift * np.sum(
            x * (self.mass @ x), axis=0)

    def apply(self, x: np.ndarray) -> np.ndarray:
        return self.strain.T @ (self.strain @ x) - self.shift * (self.mass @ x)

    def solve(self, right: np.ndarray) -> np.ndarray:
        """A^-1 right (n, k) by block-diagonal preconditioned CG (each column its own)."""
        solution = self.factor.solve(right)
        residual = right - self.apply(solution)
        preconditioned = self.factor.solve(residual)
        direction = preconditioned.copy()
        rz = np.sum(residual * preconditioned, axis=0)
        initial = np.sum(right * solution, axis=0)  # |right|^2 in the preconditioner's norm
        limit = SOLVE_TOLERANCE**2 * initial
        for _step in range(SOLVE_MAX_ITERATIONS):
            if np.all(np.abs(rz) <= limit):
                return solution
            applied = self.apply(direction)
            curvature = np.sum(direction * applied, axis=0)
            if not np.all(curvature > 0):
                break
            alpha = rz / curvature
            solution += direction * alpha
            residual -= applied * alpha
            preconditioned = self.factor.solve(residual)
            rz_next = np.sum(residual * preconditioned, axis=0)
            direction = preconditioned + direction * (rz_next / rz)
            rz = rz_next
        worst = float(np.sqrt(np.max(np.abs(rz) / initial)))
        if worst <= 1e3 * SOLVE_TOLERANCE:  # rounding stalled it just short: good enough
            return solution
        raise PrecisionLimit("the assembled stiffness is too inaccurate to precondition the "
                             f"refinement (relative residual {worst:.2g} after "
                             f"{SOLVE_MAX_ITERATIONS} steps)", self.spread)


def refine(pencil: SquareRootPencil, start: np.ndarray, count: int, *, seed: int
            ) -> tuple[np.ndarray, np.ndarray, int]:
    """The ``count`` lowest eigenpairs by subspace iteration on A^-1 M from ``start``'s
    columns (plus seeded random ones up to 2 count + 2), Rayleigh-Ritz with |G x|^2; ends
    when the wanted values move by < 1e-12 relative, or by < 1e-9 and stall (rounding)."""
    import scipy.linalg

    size = start.shape[0]
    subspace = min(size, 2 * count + 2)
    extra = np.random.default_rng(seed + 1).standard_normal((size, subspace - start.shape[1]))
    basis = np.hstack([start, extra])
    previous, best, stalled = None, np.inf, 0
    for iteration in range(1, REFINE_MAX_ITERATIONS + 1):
        solved = pencil.solve(pencil.mass @ basis)
        strained = pencil.strain @ solved
        reduced_k = strained.T @ strained
        reduced_m = solved.T @ (pencil.mass @ solved)
        values, ritz = scipy.linalg.eigh(0.5 * (reduced_k + reduced_k.T),
                                         0.5 * (reduced_m + reduced_m.T))
        basis = solved @ ritz
        wanted = values[:count]
        if previous is not None:
            # relative, with zero modes (mechanisms) measured against the largest value
            floor = max(1e-9 * float(np.abs(wanted).max()), EPS * EPS * pencil.scale)
            change = float(np.max(np.abs(wanted - previous) / np.maximum(np.abs(wanted), floor)))
            stalled = stalled + 1 if change > 0.5 * best else 0
            best = min(best, change)
            if change <= 1e-12 or (stalled >= 2 and best <= 1e-9):
                return wanted, basis[:, :count], iteration
        previous = wanted
    raise PrecisionLimit(f"the refined eigenvalues did not settle in {REFINE_MAX_ITERATIONS} "
                         "iterations", pencil.spread)


def energy_residuals(pencil: SquareRootPencil, values: np.ndarray, vectors: np.ndarray,
                      mass, *, shift: float) -> np.ndarray:
    """(k,) |phi - (lambda - sigma) A^-1 M phi|_A / |phi|_A (0 for an exact eigenpair)."""
    error = vectors - pencil.solve(mass @ vectors) * (values - shift)
    return np.sqrt(np.abs(pencil.energy(error)) / pencil.energy(vectors))
