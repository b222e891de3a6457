"""Bending frequencies of a spinning cantilever (a blade on a hub), by Rayleigh-Ritz.

A uniform Euler-Bernoulli cantilever of length L, bending stiffness E I and mass per
length rho A is clamped at radius r (the hub radius; 0: on the axis) to a hub that spins
at the constant rate Omega about an axis normal to the rod. Seen in the hub's frame, the
centrifugal force stretches the rod with the tension

    T(x) = rho A Omega^2 (r (L - x) + (L^2 - x^2) / 2),   x from the clamp,

and small bending about that steady state obeys, per unit length,

    flapwise (w out of the rotation plane, along the axis):
        rho A w'' + E I w'''' - (T w')' = 0
    lagwise (v in the rotation plane, normal to the rod):
        rho A v'' + E I v'''' - (T v')' - rho A Omega^2 v = 0

with w(0) = w'(0) = 0 and a free end. The lagwise term -rho A Omega^2 v is the
centrifugal softening: a point pushed sideways in the plane moves away from the axis, so
the centrifugal force pulls it further. (Axial stretch and the Coriolis coupling of v
with it are left out: the rod is axially rigid, as in the classical blade problem.) In
the dimensionless arc length xi = x / L, with lambda^2 = omega^2 rho A L^4 / (E I),
nu^2 = Omega^2 rho A L^4 / (E I) and delta = r / L, the Rayleigh quotients are

    lambda^2 = (int w''^2 + nu^2 int tau w'^2 [- nu^2 int w^2]) / int w^2,
    tau(xi) = delta (1 - xi) + (1 - xi^2) / 2,

the bracket for lagwise motion only. Ritz basis: the n functions whose second derivative is
the shifted Legendre polynomial P_k(2 xi - 1), k = 0..n-1, integrated twice from the
clamp (so w(0) = w'(0) = 0; the free-end conditions are natural). Their bending matrix
int w_j'' w_k'' = delta_jk / (2 k + 1) is diagonal, the mass and geometric matrices are
integrated exactly by Gauss-Legendre quadrature (polynomial integrands), and the
generalized eigenproblem (B + nu^2 G [- nu^2 M]) a = lambda^2 M a (solved the other way
round, for 1 / lambda^2: M is ill conditioned) gives upper bounds that converge
exponentially in n (to round-off by n ~ 12 for the first modes). Since the
lagwise operator is the flapwise one less nu^2 M, lagwise lambda^2 = flapwise lambda^2 -
nu^2 exactly, mode by mode, with the same shapes.

Southwell: omega_n^2 = omega_n0^2 + K_n Omega^2, i.e. f^2 = f0^2 + K (Omega / 2 pi)^2.
``southwell_coefficients`` gives K_n = d lambda_n^2 / d nu^2 at nu = 0, the Rayleigh
quotient int tau w_n'^2 / int w_n^2 of the non-rotating mode (by Hellmann-Feynman), which
is the usual definition (a first-order, small-spin expansion). It is flapwise by default;
lagwise K_n is flapwise K_n - 1. The exact lambda_n^2(nu^2) is concave, so at a finite
spin the Southwell line overestimates omega_n^2 (the first mode, r = 0, in omega:
flapwise 0.03%, 0.30%, 1.42% and lagwise 0.04%, 0.55%, 4.85% at Omega = 0.5, 1 and 2
omega_10); ``rotating_frequencies`` solves that spin exactly (to the Ritz convergence),
which is what a simulation must match. For r = 0 the first flapwise K_1 = 1.1933364
(lagwise 0.1933364), K_2 = 6.478225, K_3 = 17.859520, converged to 1e-10 from 8, 10
and 12 functions on. SI units: m, N m^2, kg/m, rad/s in; Hz out.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numpy.polynomial import Legendre
from scipy.linalg import eigh

from rodsim.errors import InputError
from rodsim.reference._checks import count, non_negative, positive

MOTIONS = ("flapwise", "lagwise")
# Ritz functions by default: the first three modes reach round-off from about 12 (see
# tests/test_reference_rotating_beam.py); more only cost time (``_largest`` keeps them exact).
DEFAULT_BASIS_SIZE = 16


@lru_cache(maxsize=32)
def ritz_matrices(basis_size: int, hub_ratio: float = 0.0):
    """Dimensionless Ritz matrices (B, M, G), each (basis_size, basis_size), symmetric.

    B = int w_j'' w_k'' (bending), M = int w_j w_k (mass), G = int tau w_j' w_k'
    (centrifugal tension, per nu^2), over xi in [0, 1], for the basis of the module
    docstring and hub radius r = ``hub_ratio`` L. Read-only arrays (cached).
    """
    size = count("basis_size", basis_size)
    delta = non_negative("hub_ratio", hub_ratio)
    # Integrands are polynomials of degree <= 2 (size + 1) + 1: size + 3 Gauss points suffice.
    nodes, weights = np.polynomial.legendre.leggauss(size + 3)
    xi, weights = 0.5 * (nodes + 1.0), 0.5 * weights
    shapes = [Legendre.basis(k, domain=[0.0, 1.0]).integ(2, lbnd=0.0) for k in range(size)]
    value = np.array([shape(xi) for shape in shapes])  # (size, points)
    slope = np.array([shape.deriv()(xi) for shape in shapes])
    tension = delta * (1.0 - xi) + 0.5 * (1.0 - xi**2)
    bending = np.diag(1.0 / (2.0 * np.arange(size) + 1.0))
    mass = (value * weights) @ value.T
    geometric = (slope * weights * tension) @ slope.T
    for matrix in (bending, mass, geometric):
        matrix.setflags(write=False)
    return bending, mass, geometric


def _motion(motion: str) -> str:
    if motion not in MOTIONS:
        raise InputError(f"motion = {motion!r} must be one of {', '.join(MOTIONS)}")
    return motion


def _modes(mode_count: int, basis_size: int) -> tuple[int, int]:
    modes, size = count("mode_count", mode_count), count("basis_size", basis_size)
    if size < modes:
        raise InputError(f"basis_size = {size} must be at least mode_count = {modes}")
    return modes, size


def _largest(mass: np.ndarray, stiffness: np.ndarray, modes: int, **options):
    """The ``modes`` largest eigenvalues mu = 1 / lambda^2 of M a = mu S a (descending, so
    lambda ascending), and their vectors unless eigvals_only. Posed this way round because
    S (nearly B, diagonal) is well conditioned and M is not (its condition number grows
    about tenfold per added function): the lowest lambda, the largest mu, then keep their
    accuracy to ~1e-12 for any basis size, where eigh(S, M) loses digits from n ~ 16 on."""
    size = mass.shape[0]
    result = eigh(mass, stiffness, subset_by_index=[size - modes, size - 1], **options)
    if options.get("eigvals_only"):
        return result[::-1]
    values, vectors = result
    return values[::-1], vectors[:, ::-1]


def rotating_eigenvalues(mode_count: int, spin: float, *, motion: str = "flapwise",
                         hub_ratio: float = 0.0,
                         basis_size: int = DEFAULT_BASIS_SIZE) -> np.ndarray:
    """(mode_count,) the lowest lambda_n = omega_n sqrt(rho A L^4 / (E I)), ascending.

    Args:
        spin: nu = Omega sqrt(rho A L^4 / (E I)), the dimensionless spin rate (>= 0).
        motion: "flapwise" (out of the rotation plane) or "lagwise" (in it).
        hub_ratio: r / L.
        basis_size: Ritz functions (>= mode_count; the highest few Ritz values of a
            basis are far from converged).
    Lagwise lambda_1^2 stays positive at any spin (for r = 0 it tends to the bending
    part alone as the spin grows: the hinged blade's lag frequency is 0, its flap
    frequency Omega); ``InputError`` if round-off ever made it <= 0.
    """
    modes, size = _modes(mode_count, basis_size)
    nu2 = non_negative("spin", spin) ** 2
    bending, mass, geometric = ritz_matrices(size, float(hub_ratio))
    stiffness = bending + nu2 * geometric
    if _motion(motion) == "lagwise":
        stiffness = stiffness - nu2 * mass
    squared = 1.0 / _largest(mass, stiffness, modes, eigvals_only=True)
    if squared[0] <= 0.0:
        raise InputError(f"{motion} motion at spin {spin} has lambda^2 = {squared[0]:.3g} <= 0: "
                         "no oscillation")
    return np.sqrt(squared)


def southwell_coefficients(mode_count: int, *, motion: str = "flapwise",
                           hub_ratio: float = 0.0,
                           basis_size: int = DEFAULT_BASIS_SIZE) -> np.ndarray:
    """(mode_count,) Southwell coefficients K_n = d(omega_n^2) / d(Omega^2) at Omega = 0.

    The Rayleigh quotient int tau w_n'^2 / int w_n^2 of the n-th non-rotating Ritz mode
    (less 1 for lagwise motion), so omega_n^2 ~ omega_n0^2 + K_n Omega^2 for small spins.
    Dimensionless; depends only on the mode, the motion and r / L.
    """
    modes, size = _modes(mode_count, basis_size)
    bending, mass, geometric = ritz_matrices(size, float(hub_ratio))
    _, vectors = _largest(mass, bending, modes)
    coefficients = np.einsum("in,ij,jn->n", vectors, geometric, vectors) / np.einsum(
        "in,ij,jn->n", vectors, mass, vectors)
    return coefficients - 1.0 if _motion(motion) == "lagwise" else coefficients


def _frequency_scale(length: float, bending_stiffness: float, mass_per_length: float) -> float:
    """sqrt(E I / (rho A L^4)), rad/s: omega = lambda times this."""
    return math.sqrt(positive("bending_stiffness", bending_stiffness)
                     / positive("mass_per_length", mass_per_length)) / positive(
        "length", length) ** 2


def rotating_frequencies(mode_count: int, length: float, bending_stiffness: float,
                         mass_per_length: float, rate: float, *, motion: str = "flapwise",
                         hub_radius: float = 0.0,
                         basis_size: int = DEFAULT_BASIS_SIZE) -> np.ndarray:
    """(mode_count,) bending frequencies f_n of the cantilever spinning at ``rate``, Hz.

    Args:
        length: L, m.
        bending_stiffness: E I for bending in the plane of ``motion``, N m^2.
        mass_per_length: rho A, kg/m.
        rate: Omega, rad/s (its sign does not matter).
        motion: "flapwise" or "lagwise" (module docstring).
        hub_radius: r, m: the clamp's distance from the spin axis.
        basis_size: Ritz functions.
    Measured in the hub's frame (what a probe on the hub sees). Rate 0 gives
    ``rodsim.reference.beam.bending_frequencies``.
    """
    scale = _frequency_scale(length, bending_stiffness, mass_per_length)
    spin = abs(float(rate)) / scale
    ratio = non_negative("hub_radius", hub_radius) / length
    return rotating_eigenvalues(mode_count, spin, motion=motion, hub_ratio=ratio,
                                basis_size=basis_size) * scale / (2.0 * math.pi)


def southwell_frequencies(mode_count: int, length: float, bending_stiffness: float,
                          mass_per_length: float, rate: float, *, motion: str = "flapwise",
                          hub_radius: float = 0.0,
                          basis_size: int = DEFAULT_BASIS_SIZE) -> np.ndarray:
    """(mode_count,) f_n = sqrt(f_n0^2 + K_n (Omega / 2 pi)^2), Hz: the Southwell line
    (small-spin expansion) with ``southwell_coefficients``; arguments as
    ``rotating_frequencies``, which gives the exact (Ritz-converged) spin."""
    scale = _frequency_scale(length, bending_stiffness, mass_per_length)
    ratio = non_negative("hub_radius", hub_radius) / length
    still = rotating_eigenvalues(mode_count, 0.0, hub_ratio=ratio, basis_size=basis_size)
    coefficients = southwell_coefficients(mode_count, motion=motion, hub_ratio=ratio,
                                          basis_size=basis_size)
    omega0 = still * scale
    return np.sqrt(omega0**2 + coefficients * float(rate) ** 2) / (2.0 * math.pi)
