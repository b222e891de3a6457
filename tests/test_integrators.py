"""The exact modal propagator against closed-form oscillators; Newmark against its properties."""

import numpy as np
import pytest
import scipy.sparse as sp

from rodsim.methods.integrators import CoupledPropagator, NewmarkIntegrator, modal_propagator


def _closed_form(lam: float, c: float, q0: float, v0: float, f: float, t: np.ndarray):
    """q(t) of q'' + c q' + lam q = f (constant), written out per regime (the reference)."""
    if lam == 0.0:
        if c == 0.0:
            return q0 + v0 * t + 0.5 * f * t**2
        return q0 + f * t / c + (v0 - f / c) * (1 - np.exp(-c * t)) / c
    qs = f / lam
    x0 = q0 - qs
    disc = c * c - 4 * lam
    if disc < 0:
        wd = np.sqrt(-disc) / 2
        return qs + np.exp(-c * t / 2) * (x0 * np.cos(wd * t)
                                          + (v0 + c * x0 / 2) / wd * np.sin(wd * t))
    if disc == 0:
        r = -c / 2
        return qs + np.exp(r * t) * (x0 + (v0 - r * x0) * t)
    root = np.sqrt(disc)
    r1, r2 = (-c + root) / 2, (-c - root) / 2
    b = (v0 - r1 * x0) / (r2 - r1)
    return qs + (x0 - b) * np.exp(r1 * t) + b * np.exp(r2 * t)


# (lambda 1/s^2, c 1/s): underdamped, lightly damped, critical, overdamped, rigid, rigid+damped
REGIMES = [(400.0, 0.0), (400.0, 2.0), (400.0, 40.0), (400.0, 100.0), (0.0, 0.0), (0.0, 2.0)]


@pytest.mark.parametrize(("lam", "c"), REGIMES)
def test_one_mode_matches_closed_form(lam, c):
    dt, steps = 1 / 30, 300
    q0, v0, f = 0.3, -1.7, 5.0
    prop = modal_propagator(np.array([lam]), np.array([c]), dt)
    q, v = np.array([q0]), np.array([v0])
    history = [q0]
    for _ in range(steps):
        q, v = prop.step(q, v, np.array([f]))
        history.append(q[0])
    t = dt * np.arange(steps + 1)
    expected = _closed_form(lam, c, q0, v0, f, t)
    scale = np.max(np.abs(expected))
    # Exact map: only rounding accumulates, ~1e-16 per step times 300 steps.
    assert np.max(np.abs(np.array(history) - expected)) <= 1e-12 * scale


def test_ramp_load_is_exact():
    """f rising linearly over each step: the slope terms make it exact (q'' = -q + t)."""
    dt, steps = 0.1, 200
    prop = modal_propagator(np.array([1.0]), np.array([0.0]), dt)
    q, v = np.zeros(1), np.zeros(1)
    for n in range(steps):
        q, v = prop.step(q, v, np.array([n * dt]), np.array([(n + 1) * dt]))
    t = steps * dt
    # q'' + q = t, q(0) = q'(0) = 0  ->  q = t - sin t
    assert abs(q[0] - (t - np.sin(t))) < 1e-12 * t


def test_stiff_and_huge_steps_stay_bounded_and_reach_statics():
    """Stiff modes with dt far beyond 2/omega: exact map, so no growth; damped ones settle."""
    lam = np.array([1e2, 1e6, 1e10, 1e14])
    prop = modal_propagator(lam, 0.5 + 1e-6 * lam, dt=1 / 30)
    q, v = np.ones(4), np.zeros(4)
    f = lam * 0.25  # statics at q = 0.25
    for _ in range(3000):
        q, v = prop.step(q, v, f)
    np.testing.assert_allclose(q, 0.25, rtol=1e-9)
    assert np.all(np.abs(v) < 1e-6 * np.sqrt(lam))


def test_undamped_energy_is_conserved():
    lam = np.array([0.0, 1.0, 50.0, 1e4])
    prop = modal_propagator(lam, np.zeros(4), dt=1 / 30)
    q, v = np.array([0.0, 1.0, 0.2, 0.01]), np.array([0.5, 0.0, 1.0, 0.3])
    energy0 = 0.5 * (v**2 + lam * q**2)
    for _ in range(10000):
        q, v = prop.step(q, v, np.zeros(4))
    energy = 0.5 * (v**2 + lam * q**2)
    # The same map is applied every step, so its rounding (|det| - 1 ~ 1e-14 from expm)
    # compounds: ~1e-10 after 1e4 steps. The contract is 1e-9 (issue 4).
    np.testing.assert_allclose(energy, energy0, rtol=1e-9)


@pytest.mark.parametrize("rho", [1.0, 0.5])
def test_generalized_alpha_matches_the_modal_solution_of_a_small_system(rho):
    """2-DOF spring chain: generalized-alpha is 2nd order for every rho_inf; refine."""
    mass = sp.diags([2.0, 1.0]).tocsr()
    stiffness = sp.csr_matrix(np.array([[300.0, -100.0], [-100.0, 100.0]]))
    damping = 0.1 * mass + 0.001 * stiffness
    force = np.array([0.0, 1.0])
    u0, v0 = np.array([0.01, -0.02]), np.array([0.0, 0.5])
    # Reference: the exact modal solution of the same system.
    scale = np.diag(np.array([2.0, 1.0]) ** -0.5)
    values, vectors = np.linalg.eigh(scale @ stiffness.toarray() @ scale)
    phi = scale @ vectors  # mass-normalized
    t_end = 1.0
    prop = modal_propagator(values, 0.1 + 0.001 * values, t_end / 1000)
    m = np.diag([2.0, 1.0])
    q, qd = phi.T @ m @ u0, phi.T @ m @ v0
    for _ in range(1000):
        q, qd = prop.step(q, qd, phi.T @ force)
    exact = phi @ q
    errors = []
    for steps in (50, 100):
        integrator = NewmarkIntegrator(mass=mass, damping=damping, stiffness=stiffness,
                                       dt=t_end / steps, spectral_radius=rho)
        u, v = u0.copy(), v0.copy()
        a = integrator.acceleration(u, v, force)
        for _ in range(steps):
            u, v, a = integrator.step(u, v, a, force, force)
        errors.append(np.linalg.norm(u - exact))
    # Second order: halving dt divides the error by ~4 (3.5 allows pre-asymptotic slack).
    assert errors[0] / errors[1] > 3.5
    # Period error (omega dt)^2 / 12 with omega <= 19 rad/s, dt = 0.01: phase lag <= 0.06 rad
    # after 1 s on the fast mode, which carries a small part of u: measured 1.1%.
    assert errors[1] < 2e-2 * np.linalg.norm(exact)


def test_newmark_conserves_energy_without_damping():
    mass = sp.diags([2.0, 1.0]).tocsr()
    stiffness = sp.csr_matrix(np.array([[300.0, -100.0], [-100.0, 100.0]]))
    integrator = NewmarkIntegrator(mass=mass, damping=0 * mass, stiffness=stiffness, dt=0.3)
    u, v = np.array([0.01, -0.02]), np.array([0.0, 0.5])
    a = integrator.acceleration(u, v, np.zeros(2))

    def energy(u, v):
        return 0.5 * (v @ (mass @ v) + u @ (stiffness @ u))

    e0 = energy(u, v)
    for _ in range(5000):
        u, v, a = integrator.step(u, v, a, np.zeros(2), np.zeros(2))
    # The trapezoidal rule conserves the quadratic energy exactly up to rounding.
    assert abs(energy(u, v) - e0) < 1e-11 * e0


def test_generalized_alpha_damps_unresolved_modes_by_the_spectral_radius():
    """One stiff undamped DOF, omega dt = 1e3: the per-step amplitude ratio -> rho_inf."""
    mass = sp.csr_matrix(np.array([[1.0]]))
    stiffness = sp.csr_matrix(np.array([[1e6]]))
    for rho in (0.0, 0.5, 0.8):
        integrator = NewmarkIntegrator(mass=mass, damping=0 * mass, stiffness=stiffness,
                                       dt=1.0, spectral_radius=rho)
        u, v = np.array([1.0]), np.array([0.0])
        a = integrator.acceleration(u, v, np.zeros(1))
        amplitudes = []
        for _ in range(60):
            u, v, a = integrator.step(u, v, a, np.zeros(1), np.zeros(1))
            amplitudes.append(abs(u[0]))
        ratio = (amplitudes[59] / amplitudes[39]) ** (1 / 20)
        # The limit root is double (amplitude ~ n rho^n: a factor (60/40)^(1/20) = 1.02)
        # and omega dt = 1e3 is not infinity (measured: 0.0097, 0.519, 0.834).
        assert ratio <= 1.06 * rho + 0.02
        assert ratio >= 0.98 * rho


def test_coupled_propagator_reduces_to_the_modal_one_and_keeps_gyroscopic_energy():
    lam, c, dt = np.array([0.0, 4.0, 900.0]), np.array([0.3, 0.3, 2.0]), 1 / 30
    transition, load = CoupledPropagator(lam, c, dt).maps(np.zeros((3, 3)))
    single = modal_propagator(lam, c, dt)
    # Same exponentials, one 9x9 and three 4x4: agree to rounding.
    np.testing.assert_allclose(np.diag(transition[:3, :3]), single.transition[:, 0, 0],
                               atol=1e-13)
    np.testing.assert_allclose(np.diag(transition[3:, :3]), single.transition[:, 1, 0],
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.diag(load[:3]), single.load[:, 0], rtol=1e-12, atol=1e-16)
    # A skew G (Coriolis) does no work: undamped, the energy stays put over 3000 steps.
    skew = np.array([[0.0, 5.0, -1.0], [-5.0, 0.0, 2.0], [1.0, -2.0, 0.0]])
    transition, _ = CoupledPropagator(lam, np.zeros(3), dt).maps(skew)
    x = np.array([0.1, -0.2, 0.01, 1.0, 0.5, -0.3])
    energy0 = 0.5 * (x[3:] @ x[3:] + lam @ x[:3] ** 2)
    for _ in range(3000):
        x = transition @ x
    # Compounded rounding of the same map, ~1e-15 per step.
    assert abs(0.5 * (x[3:] @ x[3:] + lam @ x[:3] ** 2) - energy0) < 1e-10 * energy0
