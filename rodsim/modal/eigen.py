"""The lowest eigenpairs of K phi = lambda M phi by shift-invert Lanczos on a sparse Cholesky.

K is symmetric positive semi-definite, M symmetric positive definite. With a shift
sigma <= 0, K - sigma M is positive definite even for free structures (rigid modes at
lambda = 0), so it has a Cholesky factor; ARPACK's Lanczos (``scipy.sparse.linalg.eigsh``,
mode 3 with M inner products) then runs on (K - sigma M)^-1 M, whose largest eigenvalues
1 / (lambda - sigma) are the lowest lambda.

Factorization backends: CHOLMOD (scikit-sparse; supernodal, nested-dissection-class
ordering), or SuperLU from scipy with a minimum-degree ordering of A^T + A and no
pivoting (SymmetricMode), which on mesh graphs fills in far less than scipy's default
COLAMD. ``backend="auto"`` takes CHOLMOD when it is installed.

Both matrices are first scaled by D = diag(M)^-1/2 (Jacobi): displacements and rotations
then have comparable units, which improves the conditioning, and the canonical bases and
residuals below are computed in these unit-free coordinates.

Spectra wider than double precision. The assembled K is accurate to ~eps lambda_max
(rounding of its entries and of its factor), so lambda_1 is accurate only to about
1e-2 eps lambda_max / lambda_1 relative: for an Euler-Bernoulli rod lambda_max / lambda_1
grows as (L / h)^4, and at 10,000 nodes on the paper rod (elements 20 um, the section
4 mm) it is 3e17, past 1 / eps: Lanczos then returns a first frequency 32% off. Given the
stiffness's square root G (K = G^T G, ``rodsim.fem.assembly.strain_operator``), such
models (eps lambda_scale / lambda_ref > ``REFINE_SPREAD``, lambda_scale = max K_ii / M_ii,
lambda_ref the first eigenvalue past the expected rigid modes) are refined: subspace
iteration on (K - sigma M)^-1 M, every solve by conjugate gradients on
G^T G - sigma M preconditioned by the Cholesky factor of the assembled matrix, and
Rayleigh-Ritz with |G x|^2, accurate to ~eps sqrt(lambda lambda_max). The zero threshold
of a refined solve is ``zero_tolerance`` scaled to that rounding (see
``refined_zero_tolerance``) and its residuals are energy-norm ones (``EigenResult``).
Where refinement is not possible (no G; rigid modes, whose shift would be far above
lambda_1; a solve or the iteration that does not settle) ``PrecisionLimit`` is raised.

Determinism: a fixed start vector (a seeded normal vector), eigenvectors M-normalized,
and within each (numerically) degenerate cluster a canonical basis: the first vector is
the one of the cluster's span with the largest component at the DOF where the span is
largest, made positive, and so on in the M-orthogonal complement. A simple mode is thus
signed so that its largest-magnitude component is positive.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rodsim.blas_threads import one_blas_thread
from rodsim.modal.refine import (
    EPS,
    REFINE_SPREAD,
    PrecisionLimit,
    SquareRootPencil,
    energy_residuals,
    refine,
    refined_zero_tolerance,
)

if TYPE_CHECKING:  # scipy is imported where it is used: the cache check must not pay for it
    import scipy.sparse as sp

BACKENDS = ("auto", "cholmod", "scipy")
PIVOT_TIE = 1e-6  # row norms within this relative gap count as tied: lowest DOF index wins
DENSE_SIZE = 400  # up to this many DOFs a dense generalized eigh is faster than Lanczos


class NotPositiveDefinite(ArithmeticError):
    """K - sigma M has a non-positive pivot: a mechanism, or sigma too close to zero."""


def cholmod_available() -> bool:
    """Whether scikit-sparse's CHOLMOD can be imported (checked without importing scipy,
    so that ``rodsim modes`` on an up-to-date cache stays fast)."""
    import importlib.util

    try:
        return importlib.util.find_spec("sksparse.cholmod") is not None
    except ImportError:
        return False


def resolve_backend(backend: str) -> str:
    """The backend "auto" stands for here: "cholmod" when importable, else "scipy"."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown eigen backend {backend!r}; use one of {BACKENDS}")
    if backend == "auto":
        return "cholmod" if cholmod_available() else "scipy"
    return backend


@dataclass(frozen=True, eq=False)
class Factorization:
    """A factorized symmetric positive definite matrix A: ``solve(b)`` returns A^-1 b."""

    solve: Callable[[np.ndarray], np.ndarray]
    backend: str
    factor_nonzeros: int | None  # None where the backend does not expose it cheaply
    seconds: float


def factorize(matrix: sp.spmatrix, *, backend: str = "auto") -> Factorization:
    """Sparse Cholesky (or symmetric-mode LU) of a symmetric positive definite ``matrix``.

    Raises ``NotPositiveDefinite`` when a pivot is not positive.
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    backend = resolve_backend(backend)
    start = time.perf_counter()
    matrix = sp.csc_matrix(matrix)
    if backend == "cholmod":
        from sksparse.cholmod import CholmodNotPositiveDefiniteError, cholesky

        try:
            factor = cholesky(matrix)
        except CholmodNotPositiveDefiniteError as error:
            raise NotPositiveDefinite(str(error)) from None
        # The factor's size is not exposed without copying it out (L(), ~0.3 s on
        # blub_fish): report it as unknown rather than pay for it on every run.
        return Factorization(factor.solve_A, backend, None, time.perf_counter() - start)
    lu = spla.splu(matrix, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                   options={"SymmetricMode": True})
    pivots = lu.U.diagonal()
    if not np.all(pivots > 0):
        raise NotPositiveDefinite(f"pivot {pivots.min():.3g} <= 0 in symmetric-mode LU")
    nonzeros = int(lu.L.nnz + lu.U.nnz - matrix.shape[0])
    return Factorization(lu.solve, backend, nonzeros, time.perf_counter() - start)


@dataclass(frozen=True, eq=False)
class EigenResult:
    """The ``count`` lowest eigenpairs.

    Attributes:
        eigenvalue: (count,) ascending, 1/s^2 when K and M are in SI units.
        vector: (n, count) M-orthonormal eigenvectors (columns), canonical signs/bases.
        residual: (count,) |K phi - lambda M phi| / max(|K phi|, lambda_ref |M phi|) with
            each DOF's row scaled by M_ii^-1/2 (so that force and moment rows, N and N m,
            are comparable: the norms do not depend on units); lambda_ref is the first
            eigenvalue above ``zero_tolerance``, so that zero modes are measured against
            the elastic scale rather than against rounding. After refinement
            (``refined``) the energy-norm residual |phi - (lambda - sigma) A^-1 M phi|_A /
            |phi|_A, A = K - sigma M, instead: K phi's rounding (~eps lambda_max |phi|)
            then exceeds lambda_1 M phi, and the max-norm residual of exact modes reads ~1.
        shift: sigma used.
        backend: "cholmod", "scipy" or "dense" (small problems).
        factor_nonzeros: nonzeros of the factor (None: not known, CHOLMOD).
        factorization_s, solve_s: wall times.
        operator_applications: how many (K - sigma M)^-1 solves Lanczos used.
        zero_tolerance: the threshold below which |lambda| counts as zero (the argument,
            or ``refined_zero_tolerance`` of it after refinement).
        refined: subspace iterations of the refinement with G (0: not refined).
        spread: lambda_scale / lambda_ref, the spectrum's span that decides refinement.
    """

    eigenvalue: np.ndarray
    vector: np.ndarray
    residual: np.ndarray
    shift: float
    backend: str
    factor_nonzeros: int | None
    factorization_s: float
    solve_s: float
    operator_applications: int
    zero_tolerance: float = 0.0
    refined: int = 0
    spread: float = 0.0


def lowest_eigenpairs(stiffness: sp.spmatrix, mass: sp.spmatrix, count: int, *,
                      shift: float, zero_tolerance: float, backend: str = "auto",
                      seed: int = 0, tolerance: float = 0.0,
                      on_solve: Callable[[], None] | None = None,
                      strain: Callable[[], sp.spmatrix] | None = None,
                      rigid_count: int = 0) -> EigenResult:
    """The ``count`` lowest eigenpairs of the pencil (K, M), both (n, n) sparse symmetric.

    Args:
        shift: sigma <= 0; K - sigma M must be positive definite.
        zero_tolerance: eigenvalues with |lambda| below it form one (zero) cluster.
        strain: returns G (r, n) with K = G^T G on the same DOFs; called only where the
            spectrum is too wide for the assembled K (see the module's docstring).
        rigid_count: zero modes the constraints leave (lambda_ref is the next one).
        backend: "auto", "cholmod" or "scipy".
        seed: seed of the fixed start vector.
        tolerance: ARPACK's relative tolerance on the Ritz values (0: machine precision).
        on_solve: called after every operator application (progress display).
    """
    with one_blas_thread():
        return _lowest_eigenpairs(stiffness, mass, count, shift=shift,
                                  zero_tolerance=zero_tolerance, backend=backend, seed=seed,
                                  tolerance=tolerance, on_solve=on_solve, strain=strain,
                                  rigid_count=rigid_count)


def _lowest_eigenpairs(stiffness, mass, count, *, shift, zero_tolerance, backend, seed,
                       tolerance, on_solve, strain, rigid_count) -> EigenResult:
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    size = stiffness.shape[0]
    wanted = min(count, size)
    # One mode more than asked for, so that a degenerate pair cut by the count is complete
    # when its canonical basis is chosen (the extra mode is dropped at the end).
    count = min(wanted + 1, size)
    # Jacobi scaling by M's diagonal: rotations and displacements get comparable units,
    # which takes orders of magnitude off the conditioning of both matrices.
    scaling = sp.diags(1.0 / np.sqrt(mass.diagonal()))
    stiffness = sp.csr_matrix(scaling @ stiffness @ scaling)
    mass = sp.csr_matrix(scaling @ mass @ scaling)
    if size <= DENSE_SIZE or 2 * count >= size:  # dense LAPACK: exact, fast, deterministic
        import scipy.linalg

        start = time.perf_counter()
        values, vectors = scipy.linalg.eigh(stiffness.toarray(), mass.toarray(),
                                            subset_by_index=(0, count - 1))
        factor = Factorization(lambda b: b, "dense", size * (size + 1) // 2, 0.0)
        applications = 0
    else:
        factor = factorize(stiffness - shift * mass, backend=backend)
        applications = 0

        def apply_inverse(vector: np.ndarray) -> np.ndarray:
            nonlocal applications
            applications += 1
            if on_solve is not None:
                on_solve()
            return factor.solve(vector)

        start = time.perf_counter()
        operator = spla.LinearOperator((size, size), matvec=apply_inverse, dtype=np.float64)
        start_vector = np.random.default_rng(seed).standard_normal(size)
        lanczos_vectors = min(size, max(2 * count + 1, count + 24))
        try:
            values, vectors = spla.eigsh(
                sp.csr_matrix(stiffness), k=count, M=sp.csr_matrix(mass), sigma=shift,
                which="LM", OPinv=operator, v0=start_vector, ncv=lanczos_vectors,
                tol=tolerance, maxiter=max(300, 10 * count))
        except spla.ArpackNoConvergence as error:
            raise ArithmeticError(f"Lanczos did not converge: {error}") from None
    order = np.argsort(values, kind="stable")
    values, vectors = values[order], vectors[:, order]
    scale = float(stiffness.diagonal().max())  # lambda_scale: max K_ii / M_ii
    reference = float(np.abs(values[min(rigid_count, values.size - 1)]))
    spread = scale / reference if reference > 0 else np.inf
    refined = 0
    if EPS * spread > REFINE_SPREAD:
        if strain is None or rigid_count:
            why = ("no stiffness square root was given" if strain is None else
                   f"{rigid_count} rigid motion(s) need a shift far above lambda_1")
            raise PrecisionLimit(f"it cannot be refined: {why}", spread)
        if factor.backend == "dense":
            factor = factorize(stiffness - shift * mass, backend=backend)
        refined_operator = SquareRootPencil(sp.csr_matrix(strain() @ scaling), mass,
                                             factor, shift=shift, spread=spread)
        values, vectors, refined = refine(refined_operator, vectors, count, seed=seed)
        # lambda_ref: the first value above the largest possible refined threshold
        magnitude = np.abs(values)
        elastic = magnitude[magnitude > refined_zero_tolerance(zero_tolerance, scale,
                                                               float(magnitude.max()))]
        if elastic.size:  # else every value is zero (mechanisms): the threshold stays
            zero_tolerance = refined_zero_tolerance(zero_tolerance, scale, float(elastic.min()))
    vectors = _canonical(values, vectors, mass, zero_tolerance=zero_tolerance)
    values, vectors = values[:wanted], vectors[:, :wanted]
    solve_s = time.perf_counter() - start
    if refined:
        residual = energy_residuals(refined_operator, values, vectors, mass, shift=shift)
    else:
        residual = _residuals(stiffness, mass, values, vectors, zero_tolerance=zero_tolerance)
    vectors = scaling @ vectors
    return EigenResult(eigenvalue=values, vector=vectors, residual=residual, shift=shift,
                       backend=factor.backend, factor_nonzeros=factor.factor_nonzeros,
                       factorization_s=factor.seconds, solve_s=solve_s,
                       operator_applications=applications, zero_tolerance=zero_tolerance,
                       refined=refined, spread=spread)


def clusters(values: np.ndarray, *, zero_tolerance: float, rtol: float = 1e-8
             ) -> list[np.ndarray]:
    """Index groups of ascending ``values`` that are numerically equal (zeros together)."""
    groups: list[list[int]] = []
    for index, value in enumerate(values):
        if groups:
            previous = values[groups[-1][-1]]
            both_zero = abs(previous) <= zero_tolerance and abs(value) <= zero_tolerance
            if both_zero or abs(value - previous) <= rtol * max(abs(value), zero_tolerance):
                groups[-1].append(index)
                continue
        groups.append([index])
    return [np.array(group) for group in groups]


def _canonical(values: np.ndarray, vectors: np.ndarray, mass: sp.spmatrix, *,
               zero_tolerance: float) -> np.ndarray:
    """M-orthonormal vectors with a canonical basis in each degenerate cluster."""
    out = np.empty_like(vectors)
    for group in clusters(values, zero_tolerance=zero_tolerance):
        basis = vectors[:, group]
        gram = basis.T @ (mass @ basis)
        basis = np.linalg.solve(np.linalg.cholesky(gram), basis.T).T  # M-orthonormal
        for position in range(len(group)):
            norms = np.linalg.norm(basis, axis=1)
            pivot = int(np.flatnonzero(norms >= (1.0 - PIVOT_TIE) * norms.max())[0])
            direction = basis[pivot] / norms[pivot]
            out[:, group[position]] = basis @ direction
            if position + 1 < len(group):
                # An orthonormal basis of the coefficients orthogonal to ``direction``.
                reflector = _householder_vector(direction)
                householder = np.eye(len(direction)) - 2.0 * np.outer(reflector, reflector)
                basis = basis @ householder[:, 1:]
    return out


def _householder_vector(direction: np.ndarray) -> np.ndarray:
    """Unit v with (I - 2 v v^T) direction = e_0 (direction is a unit vector)."""
    target = np.zeros_like(direction)
    target[0] = 1.0
    difference = direction - target
    norm = np.linalg.norm(difference)
    return difference / norm if norm > 1e-15 else np.zeros_like(direction)


def _residuals(stiffness, mass, values, vectors, *, zero_tolerance: float) -> np.ndarray:
    stiff = np.asarray(stiffness @ vectors)
    inertial = np.asarray(mass @ vectors)
    elastic = values[values > zero_tolerance]
    reference = elastic[0] if elastic.size else zero_tolerance
    numerator = np.linalg.norm(stiff - inertial * values, axis=0)
    denominator = np.maximum(np.linalg.norm(stiff, axis=0),
                             reference * np.linalg.norm(inertial, axis=0))
    return numerator / denominator


@dataclass(frozen=True, eq=False)
class BlockEigenResult:
    """The ``count`` lowest eigenpairs of every diagonal block of a block-diagonal pencil.

    Attributes:
        eigenvalue: (B, count) ascending per block (1/s^2 in SI units).
        vector: (B, size, count) M-orthonormal, canonical signs and bases (as
            ``EigenResult``), on each block's DOFs (the rows of its ``dofs``).
        residual: (B, count) as ``EigenResult.residual``, per block.
        iterations: subspace iterations (0: every block was solved densely).
        backend: the factorization's backend, or "dense".
        factorization_s, solve_s: wall times.
        converged: whether the wanted Ritz values settled within ``max_iterations``.
    """

    eigenvalue: np.ndarray
    vector: np.ndarray
    residual: np.ndarray
    iterations: int
    backend: str
    factorization_s: float
    solve_s: float
    converged: bool


def _batched_pencil(stiffness: np.ndarray, mass: np.ndarray):
    """Eigenpairs of the dense pencils (B, p, p): values (B, p) ascending and
    M-orthonormal vectors (B, p, p), by Cholesky of M and a batched symmetric eigh."""
    factor = np.linalg.cholesky(mass)
    half = np.linalg.solve(factor, stiffness)
    standard = np.linalg.solve(factor, np.swapaxes(half, 1, 2))
    standard = 0.5 * (standard + np.swapaxes(standard, 1, 2))
    values, vectors = np.linalg.eigh(standard)
    return values, np.linalg.solve(np.swapaxes(factor, 1, 2), vectors)


def _diagonal_blocks(matrix, dofs: np.ndarray) -> np.ndarray:
    """(B, size, size) dense diagonal blocks of a block-diagonal sparse ``matrix`` on the
    DOFs ``dofs`` (B, size) of each block."""
    import scipy.sparse as sp

    block_count, size = dofs.shape
    picked = sp.coo_matrix(sp.csr_matrix(matrix)[dofs.ravel()][:, dofs.ravel()])
    owner = picked.row // size
    keep = owner == picked.col // size
    dense = np.zeros((block_count, size, size))
    dense[owner[keep], picked.row[keep] % size, picked.col[keep] % size] = picked.data[keep]
    return dense


def block_eigenpairs(stiffness: sp.spmatrix, mass: sp.spmatrix, dofs: np.ndarray,
                     count: int, *, shift: float, zero_tolerance,
                     backend: str = "auto", seed: int = 0, tolerance: float = 1e-12,
                     max_iterations: int = 200) -> BlockEigenResult:
    """The ``count`` lowest eigenpairs of each diagonal block of block-diagonal (K, M).

    ``dofs`` (B, size): the DOFs (rows of K and M) of each of B blocks of equal size,
    e.g. hair strands of equal node count; no entry of K or M may couple two blocks.
    Small blocks are solved densely, all at once (batched Cholesky and eigh). Larger ones
    by subspace iteration on all blocks together: one sparse factorization of K - sigma M
    (block-diagonal, so it fills in within blocks only), each iteration one solve with p
    right-hand sides for every block at once and a batched Rayleigh-Ritz step on each
    block's p-dimensional subspace. Mode j converges as ((lambda_j - sigma) /
    (lambda_p+1 - sigma))^iterations; p = 2 count + 2 makes that ratio small for rods
    (their eigenvalues grow like the fourth power of the mode number). Both matrices are
    Jacobi-scaled first and the bases made canonical, as in ``lowest_eigenpairs``.
    ``zero_tolerance``: a scalar or (B,) per block (their stiffness scales may differ);
    ``tolerance``: the relative change of the wanted Ritz values that ends the iteration
    (or a change that stalls below 1e-6: rounding).
    """
    with one_blas_thread():
        return _block_eigenpairs(stiffness, mass, dofs, count, shift=shift,
                                 zero_tolerance=zero_tolerance, backend=backend, seed=seed,
                                 tolerance=tolerance, max_iterations=max_iterations)


def _block_residuals(stiff, inertial, values, *, zero_tolerance):
    """(B, k) residuals of ``values`` (B, k) with K phi (B, d, k) and M phi (B, d, k)."""
    zero = np.asarray(zero_tolerance)[:, None]
    elastic = np.where(values > zero, values, np.inf).min(axis=1, keepdims=True)
    reference = np.where(np.isfinite(elastic), elastic, zero)
    numerator = np.linalg.norm(stiff - inertial * values[:, None, :], axis=1)
    denominator = np.maximum(np.linalg.norm(stiff, axis=1),
                             reference * np.linalg.norm(inertial, axis=1))
    return numerator / np.maximum(denominator, 1e-300)


def _block_eigenpairs(stiffness, mass, dofs, count, *, shift, zero_tolerance, backend, seed,
                      tolerance, max_iterations) -> BlockEigenResult:
    import scipy.sparse as sp

    block_count, size = dofs.shape
    zero_tolerance = np.broadcast_to(np.asarray(zero_tolerance, dtype=np.float64),
                                     (block_count,))
    wanted = min(count, size)
    count = min(wanted + 1, size)  # one more, so a degenerate pair cut by count is whole
    scaling = 1.0 / np.sqrt(mass.diagonal())
    diagonal = sp.diags(scaling)
    stiffness = sp.csr_matrix(diagonal @ stiffness @ diagonal)
    mass = sp.csr_matrix(diagonal @ mass @ diagonal)
    subspace = min(size, 2 * count + 2)
    iterations, converged, factor_s = 0, True, 0.0
    backend_used = "dense"
    start = time.perf_counter()
    if size <= 2 * subspace or size <= 48:
        values, vectors = _batched_pencil(_diagonal_blocks(stiffness, dofs),
                                          _diagonal_blocks(mass, dofs))
        values, vectors = values[:, :count], vectors[:, :, :count]
    else:
        factor = factorize(stiffness - shift * mass, backend=backend)
        factor_s, backend_used = factor.seconds, factor.backend
        start = time.perf_counter()
        rows = dofs.ravel()
        guess = np.zeros((stiffness.shape[0], subspace))
        guess[rows] = np.random.default_rng(seed).standard_normal((rows.size, subspace))
        converged = False
        previous = np.full((block_count, count), np.inf)
        last_change, stalled = np.inf, 0
        for iterations in range(1, max_iterations + 1):  # noqa: B007 (reported)
            solved = factor.solve(mass @ guess)
            stiff, inertial = stiffness @ solved, mass @ solved
            block = solved[rows].reshape(block_count, size, subspace)
            block_stiff = stiff[rows].reshape(block_count, size, subspace)
            block_inertial = inertial[rows].reshape(block_count, size, subspace)
            reduced_k = np.einsum("bdp,bdq->bpq", block, block_stiff)
            reduced_m = np.einsum("bdp,bdq->bpq", block, block_inertial)
            values, ritz = _batched_pencil(0.5 * (reduced_k + np.swapaxes(reduced_k, 1, 2)),
                                           0.5 * (reduced_m + np.swapaxes(reduced_m, 1, 2)))
            vectors = block @ ritz
            guess[rows] = vectors.reshape(-1, subspace)
            # Converged when the wanted Ritz values stop moving (like ARPACK's test): the
            # residuals themselves level off at rounding, ~eps times the conditioning.
            # On thin rods (axial stiffness ~1e9 times the bending) the lowest values then
            # jitter at ~1e-8, rounding of the solves: stagnation below 1e-6 also ends it.
            scale_now = np.maximum(np.abs(values[:, :count]), zero_tolerance[:, None])
            change = float(np.max(np.abs(values[:, :count] - previous) / scale_now))
            previous = values[:, :count].copy()
            stalled = stalled + 1 if change > 0.5 * last_change else 0
            last_change = min(last_change, change)
            if change <= tolerance or (stalled >= 3 and last_change <= 1e-6):
                converged = True
                break
        values, vectors = values[:, :count], vectors[:, :, :count]
    for index in range(block_count):  # canonical bases of degenerate clusters, signs
        vectors[index] = _canonical(values[index], vectors[index],
                                    mass[dofs[index]][:, dofs[index]],
                                    zero_tolerance=float(zero_tolerance[index]))
    values, vectors = values[:, :wanted], np.ascontiguousarray(vectors[:, :, :wanted])
    solve_s = time.perf_counter() - start
    full = np.zeros((stiffness.shape[0], wanted))
    full[dofs.ravel()] = vectors.reshape(-1, wanted)
    gather = dofs.ravel()
    residual = _block_residuals(
        (stiffness @ full)[gather].reshape(block_count, size, wanted),
        (mass @ full)[gather].reshape(block_count, size, wanted), values,
        zero_tolerance=zero_tolerance)
    vectors = vectors * scaling[dofs][:, :, None]
    return BlockEigenResult(eigenvalue=values, vector=vectors, residual=residual,
                            iterations=iterations, backend=backend_used,
                            factorization_s=factor_s, solve_s=solve_s, converged=converged)
