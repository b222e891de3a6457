"""The spinning cantilever's Rayleigh-Ritz reference (``rodsim.reference.rotating_beam``)
against the non-rotating beam, its own convergence, the literature and an independent
finite-element solve of the same eigenproblem written here."""

import math

import numpy as np
import pytest
from scipy.linalg import eigh

from rodsim.errors import InputError
from rodsim.reference import beam, rotating_beam

# The paper rod: 0.2 m, 4 mm diameter, rho 1100, E 11 MPa.
LENGTH = 0.2
BENDING = 11.0e6 * math.pi * 0.002**4 / 4.0
LINE_DENSITY = 1100.0 * math.pi * 0.002**2
OMEGA_1 = 2.0 * math.pi * beam.bending_frequencies(1, LENGTH, BENDING, LINE_DENSITY)[0]
# nu = Omega sqrt(rho A L^4 / E I) of Omega = 0.5 and 2 omega_1 (lambda_1 = 3.516...)
SPINS = (0.5 * 1.8751040687**2, 2.0 * 1.8751040687**2)


def _hermite_eigenvalues(spin: float, motion: str, hub_ratio: float, elements: int,
                         modes: int) -> np.ndarray:
    """lambda_n of the same problem by cubic Hermite beam elements (w, w' per node) on
    xi in [0, 1], all three matrices by 4-point Gauss quadrature (exact: polynomials of
    degree <= 6), the clamp by dropping node 0's DOFs."""
    h = 1.0 / elements
    points, weights = np.polynomial.legendre.leggauss(4)
    s, weights = 0.5 * (points + 1.0), 0.5 * weights * h
    value = np.array([1 - 3 * s**2 + 2 * s**3, h * (s - 2 * s**2 + s**3),
                      3 * s**2 - 2 * s**3, h * (-(s**2) + s**3)])
    slope = np.array([-6 * s + 6 * s**2, h * (1 - 4 * s + 3 * s**2),
                      6 * s - 6 * s**2, h * (-2 * s + 3 * s**2)]) / h
    curvature = np.array([-6 + 12 * s, h * (-4 + 6 * s), 6 - 12 * s, h * (-2 + 6 * s)]) / h**2
    size = 2 * (elements + 1)
    stiffness, mass = np.zeros((size, size)), np.zeros((size, size))
    for element in range(elements):
        xi = (element + s) * h
        tension = hub_ratio * (1 - xi) + 0.5 * (1 - xi**2)
        dofs = slice(2 * element, 2 * element + 4)
        element_mass = (value * weights) @ value.T
        stiffness[dofs, dofs] += (curvature * weights) @ curvature.T + spin**2 * (
            (slope * weights * tension) @ slope.T)
        if motion == "lagwise":
            stiffness[dofs, dofs] -= spin**2 * element_mass
        mass[dofs, dofs] += element_mass
    # As mu = 1 / lambda^2 of M a = mu K a, the largest: eigh(K, M) loses the lowest
    # modes to round-off (cond K ~ elements^4), 3e-7 of lambda_1 at 80 elements.
    size -= 2
    inverse = eigh(mass[2:, 2:], stiffness[2:, 2:], eigvals_only=True,
                   subset_by_index=[size - modes, size - 1])
    return 1.0 / np.sqrt(inverse[::-1])


def test_no_spin_gives_the_clamped_free_beam():
    """Omega = 0: lambda_n = (beta_n L)^2, so sqrt(lambda_1) = beta_1 L = 1.8751040687
    (measured to 1e-13), and the frequencies in Hz are beam.bending_frequencies'."""
    roots = beam.clamped_free_roots(3)
    lam = rotating_beam.rotating_eigenvalues(3, 0.0)
    assert math.sqrt(lam[0]) == pytest.approx(1.875104, abs=1e-6)
    np.testing.assert_allclose(np.sqrt(lam), roots, rtol=1e-12)
    for motion in rotating_beam.MOTIONS:
        np.testing.assert_allclose(
            rotating_beam.rotating_frequencies(3, LENGTH, BENDING, LINE_DENSITY, 0.0,
                                               motion=motion),
            beam.bending_frequencies(3, LENGTH, BENDING, LINE_DENSITY), rtol=1e-12)


@pytest.mark.parametrize("spin", (0.0, *SPINS))
def test_ritz_values_fall_with_the_basis_and_converge(spin):
    """Nested bases: every Ritz value is an upper bound that falls as functions are added,
    and the first mode converges exponentially: its relative distance to the 40-function
    value, measured at nu = 0 / 1.76 / 7.03, is 3e-4 / 6e-5 / 2e-3 with 3 functions,
    8e-11 / 2e-10 / 5e-7 with 6, 3e-16 / 5e-14 / 2e-11 with 8 and round-off from 12.
    K_1 is 1.19088 with 3 functions, 1.1933364 from 6 and 1.1933363741 from 8."""
    sizes = (1, 2, 3, 4, 6, 8, 12, 16, 24, 40)
    first = np.array([rotating_beam.rotating_eigenvalues(1, spin, basis_size=n)[0]
                      for n in sizes])
    assert np.all(np.diff(first) <= 1e-12 * first[-1])
    error = np.abs(first / first[-1] - 1.0)
    assert np.all(error[sizes.index(6):] < 1e-6)
    assert np.all(error[sizes.index(12):] < 1e-12)
    assert error[sizes.index(3)] > 1e-5  # it did have something to converge
    coefficient = [rotating_beam.southwell_coefficients(1, basis_size=n)[0] for n in sizes]
    assert np.all(np.abs(np.array(coefficient[sizes.index(8):]) - coefficient[-1]) < 1e-12)


def test_against_the_literature():
    """Sanity only (the values are computed, not taken from here): the first flapwise
    Southwell coefficient of a uniform cantilever on a hub of radius 0 is about 1.193, and
    the first flapwise lambda at nu = 1, 5, 10, 12 is 3.6816, 6.4495, 11.2023, 13.1702 (as
    tabulated in the rotating-beam literature, e.g. Hodges and Rutkowski 1981, to 4
    decimals)."""
    coefficients = rotating_beam.southwell_coefficients(3)
    assert coefficients[0] == pytest.approx(1.193, abs=5e-4)
    assert rotating_beam.southwell_coefficients(1, motion="lagwise")[0] == pytest.approx(
        0.193, abs=5e-4)
    table = {1.0: 3.6816, 5.0: 6.4495, 10.0: 11.2023, 12.0: 13.1702}
    for spin, value in table.items():
        assert rotating_beam.rotating_eigenvalues(1, spin)[0] == pytest.approx(value, abs=6e-5)


@pytest.mark.parametrize("motion", rotating_beam.MOTIONS)
@pytest.mark.parametrize("hub_ratio", (0.0, 0.5))
def test_against_hermite_finite_elements(motion, hub_ratio):
    """An independent discretization of the same eigenproblem (cubic Hermite elements,
    a piecewise basis, O(h^4)): 80 elements agree with the Ritz values to 2e-7 for the
    first three modes at both spins (measured up to 5e-9 for the first mode, 6e-8 for the
    third), from above, and their error falls about 16-fold when the elements double."""
    for spin in SPINS:
        ritz = rotating_beam.rotating_eigenvalues(3, spin, motion=motion, hub_ratio=hub_ratio)
        coarse = _hermite_eigenvalues(spin, motion, hub_ratio, 20, 3)
        fine = _hermite_eigenvalues(spin, motion, hub_ratio, 40, 3)
        finest = _hermite_eigenvalues(spin, motion, hub_ratio, 80, 3)
        np.testing.assert_allclose(finest, ritz, rtol=2e-7)
        assert np.all(coarse > ritz)
        ratio = np.abs(coarse - ritz) / np.abs(fine - ritz)
        assert np.all(ratio > 10.0)


def test_lagwise_is_flapwise_less_the_spin_squared_and_the_slope_is_southwell():
    """lambda_lag^2 = lambda_flap^2 - nu^2 mode by mode; d lambda^2 / d nu^2 at 0 by a
    central difference (in nu^2, about 0) equals the Southwell coefficients."""
    for spin in (0.3, *SPINS):
        flap = rotating_beam.rotating_eigenvalues(3, spin)
        lag = rotating_beam.rotating_eigenvalues(3, spin, motion="lagwise")
        np.testing.assert_allclose(lag**2, flap**2 - spin**2, rtol=1e-12)
    step = 1e-3  # nu^2
    slope = (rotating_beam.rotating_eigenvalues(3, math.sqrt(step)) ** 2
             - rotating_beam.rotating_eigenvalues(3, 0.0) ** 2) / step
    np.testing.assert_allclose(slope, rotating_beam.southwell_coefficients(3), rtol=1e-3)
    # The exact curve is concave in nu^2: the Southwell line lies above it at a finite spin.
    for motion in rotating_beam.MOTIONS:
        exact = rotating_beam.rotating_frequencies(1, LENGTH, BENDING, LINE_DENSITY,
                                                   2.0 * OMEGA_1, motion=motion)
        line = rotating_beam.southwell_frequencies(1, LENGTH, BENDING, LINE_DENSITY,
                                                   2.0 * OMEGA_1, motion=motion)
        assert line[0] > exact[0]


def test_paper_rod_values_in_hertz():
    """The numbers the method comparison (pipelines/southwell.py) uses: the paper rod's
    first flapwise frequency at Omega = 0.5 and 2 omega_1 (omega_1 = 8.790 rad/s)."""
    assert OMEGA_1 == pytest.approx(8.790038, rel=1e-6)
    flap = [rotating_beam.rotating_frequencies(1, LENGTH, BENDING, LINE_DENSITY,
                                               ratio * OMEGA_1)[0] for ratio in (0.5, 2.0)]
    np.testing.assert_allclose(flap, [1.593511, 3.314426], rtol=1e-6)


def test_a_hub_radius_stiffens_more():
    """r > 0 adds rho A Omega^2 r (L - x) to the tension: K_1 grows with r / L (about
    1.193 + 1.57 r / L: K = int tau w'^2 / int w^2 is linear in r / L)."""
    values = [rotating_beam.southwell_coefficients(1, hub_ratio=ratio)[0]
              for ratio in (0.0, 0.5, 1.0)]
    assert values[0] < values[1] < values[2]
    assert values[2] - values[1] == pytest.approx(values[1] - values[0], rel=1e-10)


def test_bad_input_is_refused():
    with pytest.raises(InputError, match="motion"):
        rotating_beam.rotating_eigenvalues(1, 1.0, motion="torsion")
    with pytest.raises(InputError, match="basis_size"):
        rotating_beam.rotating_eigenvalues(5, 1.0, basis_size=4)
    with pytest.raises(InputError, match="spin"):
        rotating_beam.rotating_eigenvalues(1, -1.0)
    with pytest.raises(InputError, match="hub_radius"):
        rotating_beam.rotating_frequencies(1, LENGTH, BENDING, LINE_DENSITY, 1.0,
                                           hub_radius=-0.1)
