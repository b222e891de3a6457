"""Time integrators: the exact modal propagator and the implicit full-DOF Newmark scheme.

Modal: each mode obeys q'' + c q' + lambda q = f(t) with c = xi + zeta lambda. Over one
step the load is taken as f(t_n + s) = f0 + (f1 - f0) s / dt; for such a load the
solution is exact, from the matrix exponential of the augmented system

    d/ds (q, v dt, g, h) = [[0, 1, 0, 0], [-lambda dt^2, -c dt, 1, 0], [0, 0, 0, 1], [0]*4]

in the step's own time s / dt (g = f0 dt^2, h = (f1 - f0) dt^2). One exponential per mode,
computed once, covers underdamped, critically damped, overdamped and rigid (lambda = 0)
modes alike with no case split, and the map is exact (so unconditionally stable) for any
dt. Holding the load at f1 (``load_slope`` ignored, f0 = f1) is the zero-order hold.

Full: generalized-alpha on M u'' + C u' + K u = F over the free DOFs, with one sparse
factorization; unconditionally stable and second order, from Newmark's average
acceleration (spectral radius 1: energy-conserving) to strong damping of the modes the
step does not resolve (spectral radius 0).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from rodsim.errors import SimulationError

MAX_SPLIT = 4  # a step is split into halves at most this deep (dt / 16)
REFINEMENTS = 40  # NewmarkIntegrator.step's most refinement solves
_State = TypeVar("_State")


@dataclass(frozen=True, eq=False)
class ModalPropagator:
    """The exact one-step map of every mode.

    With x = (q, v) per mode: x_{n+1} = transition @ x_n + load * f0 + load_slope * (f1 - f0).

    Attributes:
        dt: step in s.
        eigenvalue: (mode_count,) lambda in 1/s^2.
        damping: (mode_count,) c in 1/s.
        transition: (mode_count, 2, 2); rows (q, v), columns (q, v).
        load: (mode_count, 2) response of (q, v) to a load held over the step (s^2, s).
        load_slope: (mode_count, 2) response to a load rising linearly by 1 over the step.
    """

    dt: float
    eigenvalue: np.ndarray
    damping: np.ndarray
    transition: np.ndarray
    load: np.ndarray
    load_slope: np.ndarray

    @property
    def mode_count(self) -> int:
        return int(self.eigenvalue.shape[0])

    def step(self, q: np.ndarray, v: np.ndarray, f0: np.ndarray,
             f1: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) after one step from (q, v) (mode_count,) under loads f0 -> f1 (1/s^2 units)."""
        a = self.transition
        q1 = a[:, 0, 0] * q + a[:, 0, 1] * v + self.load[:, 0] * f0
        v1 = a[:, 1, 0] * q + a[:, 1, 1] * v + self.load[:, 1] * f0
        if f1 is not None:
            df = f1 - f0
            q1 += self.load_slope[:, 0] * df
            v1 += self.load_slope[:, 1] * df
        return q1, v1


def expm_stack(matrices: np.ndarray) -> np.ndarray:
    """exp of each small matrix of ``matrices`` (count, n, n): scaling and squaring with a
    Taylor polynomial (each matrix scaled to a 1-norm below 1/2, where the 18 terms err by
    less than 1e-22), in numpy: scipy's expm would cost ~0.2 s of imports to a run that
    needs no other scipy."""
    norm = np.abs(matrices).sum(axis=-2).max(axis=-1)  # 1-norms (count,)
    squarings = np.maximum(0, np.ceil(np.log2(np.maximum(norm, 1e-300) / 0.5))).astype(int)
    scaled = matrices / (2.0 ** squarings)[:, None, None]
    identity = np.broadcast_to(np.eye(matrices.shape[-1]), matrices.shape)
    result = identity + scaled / 18.0
    for order in range(17, 0, -1):  # Horner: I + A (I + A/2 (I + A/3 ...))
        result = identity + (scaled @ result) / order
    for count in range(int(squarings.max(initial=0))):
        square = squarings > count
        result[square] = result[square] @ result[square]
    return result


def modal_propagator(eigenvalue: np.ndarray, damping: np.ndarray, dt: float) -> ModalPropagator:
    """Exact step coefficients for modes with ``eigenvalue`` (1/s^2) and ``damping`` (1/s)."""
    eigenvalue = np.asarray(eigenvalue, dtype=np.float64)
    damping = np.broadcast_to(np.asarray(damping, dtype=np.float64), eigenvalue.shape).copy()
    count = eigenvalue.shape[0]
    # Balanced by the similarity D = diag(1, d, d, d), d = max(1, sqrt(lambda) dt), so that
    # the norm is the oscillation's phase per step, not lambda dt^2: fewer squarings (a mode
    # of lambda = 1e8 at dt = 1/30 then matches cos and sin to 1e-13, not 1e-11).
    d = np.maximum(1.0, np.sqrt(np.maximum(eigenvalue, 0.0)) * dt)
    system = np.zeros((count, 4, 4))
    system[:, 0, 1] = d
    system[:, 1, 0] = -eigenvalue * dt**2 / d
    system[:, 1, 1] = -damping * dt
    system[:, 1, 2] = 1.0
    system[:, 2, 3] = 1.0
    exponential = expm_stack(system) if count else system
    scale = np.stack([np.ones(count), d, d, d], axis=1)  # exp(A) = D exp(B) D^-1
    exponential = exponential * scale[:, :, None] / scale[:, None, :]
    # Undo the scaling: state (q, v dt), loads f dt^2.
    transition = np.empty((count, 2, 2))
    transition[:, 0, 0] = exponential[:, 0, 0]
    transition[:, 0, 1] = exponential[:, 0, 1] * dt
    transition[:, 1, 0] = exponential[:, 1, 0] / dt
    transition[:, 1, 1] = exponential[:, 1, 1]
    load = np.stack([exponential[:, 0, 2] * dt**2, exponential[:, 1, 2] * dt], axis=-1)
    slope = np.stack([exponential[:, 0, 3] * dt**2, exponential[:, 1, 3] * dt], axis=-1)
    return ModalPropagator(dt=float(dt), eigenvalue=eigenvalue, damping=damping,
                           transition=transition, load=load, load_slope=slope)


class NewmarkIntegrator:
    """Generalized-alpha (Chung and Hulbert 1993) on the free DOFs of M u'' + C u' + K u = F.

    ``spectral_radius`` rho_inf in [0, 1] is the amplification of infinitely stiff modes
    per step: 1 gives Newmark's average acceleration (trapezoidal rule: no numerical
    damping, energy-conserving), lower values damp the modes the step cannot resolve
    (which otherwise ring forever after a suddenly applied load) while keeping second
    order and unconditional stability. Bound to one (mass, damping, stiffness) triple and
    one dt: the effective matrix is factorized once. Vectors are (free_count,) in the
    units of the DOFs (m, rad).
    """

    def __init__(self, *, mass, damping, stiffness, dt: float,
                 spectral_radius: float = 1.0) -> None:
        from scipy.sparse.linalg import splu

        rho = float(spectral_radius)
        self.alpha_m = (2.0 * rho - 1.0) / (rho + 1.0)
        self.alpha_f = rho / (rho + 1.0)
        self.gamma = 0.5 - self.alpha_m + self.alpha_f
        self.beta = 0.25 * (1.0 - self.alpha_m + self.alpha_f) ** 2
        self.dt = float(dt)
        self.mass = mass.tocsr()
        self.damping = damping.tocsr()
        self.stiffness = stiffness.tocsr()
        af = self.alpha_f
        effective = ((1.0 - self.alpha_m) * self.mass
                     + (1.0 - af) * self.gamma * dt * self.damping
                     + (1.0 - af) * self.beta * dt**2 * self.stiffness)
        self._solve = splu(effective.tocsc()).solve
        self._mass_solve = None

    def acceleration(self, u: np.ndarray, v: np.ndarray, force: np.ndarray) -> np.ndarray:
        """a = M^-1 (F - C v - K u): the consistent start acceleration (m/s^2, rad/s^2)."""
        if self._mass_solve is None:
            from scipy.sparse.linalg import splu

            self._mass_solve = splu(self.mass.tocsc()).solve
        return self._mass_solve(force - self.damping @ v - self.stiffness @ u)

    def step(self, u: np.ndarray, v: np.ndarray, a: np.ndarray, force: np.ndarray,
             force_next: np.ndarray, *, damping=None, stiffness=None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(u, v, a) at t + dt given them and the load F at t and F(t + dt).

        ``damping`` and ``stiffness`` (sparse, or None: the bound ones) replace C and K
        for this step; the effective system is then solved by iterative refinement with
        the bound factorization (``refinements``: the solves it took, 0 when it did not
        converge to 1e-10 (or stall below 1e-8 on rounding) in REFINEMENTS: the caller
        refactorizes)."""
        dt, am, af, beta, gamma = self.dt, self.alpha_m, self.alpha_f, self.beta, self.gamma
        damping_now = self.damping if damping is None else damping
        stiffness_now = self.stiffness if stiffness is None else stiffness
        u_predicted = u + dt * v + dt**2 * (0.5 - beta) * a
        v_predicted = v + dt * (1.0 - gamma) * a
        rhs = ((1.0 - af) * force_next + af * force - am * (self.mass @ a)
               - damping_now @ ((1.0 - af) * v_predicted + af * v)
               - stiffness_now @ ((1.0 - af) * u_predicted + af * u))
        a1 = self._solve(rhs)
        self.refinements = 1
        if damping is not None or stiffness is not None:
            last = np.inf
            for count in range(2, REFINEMENTS + 2):
                residual = rhs - ((1.0 - am) * (self.mass @ a1)
                                  + (1.0 - af) * gamma * dt * (damping_now @ a1)
                                  + (1.0 - af) * beta * dt**2 * (stiffness_now @ a1))
                correction = self._solve(residual)
                a1 = a1 + correction
                self.refinements = count
                size = np.abs(correction).max() / max(np.abs(a1).max(), 1e-300)
                # converged, or stalled on the solve's rounding floor
                if size <= 1e-10 or (size <= 1e-8 and size > 0.5 * last):
                    break
                last = size
            else:
                self.refinements = 0
        return u_predicted + beta * dt**2 * a1, v_predicted + gamma * dt * a1, a1


class CoupledPropagator:
    """Exact step of q'' + (diag(c) + G) q' + (diag(lambda) + S) q = f, f held over the step.

    For modes coupled by a gyroscopic matrix G (m, m) (the Coriolis term of a rotating
    support) and an added stiffness S (m, m) or None (its centrifugal and geometric
    stiffness, ``rodsim.scene.spin_stiffness``): ``maps(G, S)`` returns ``transition``
    (2m, 2m) acting on (q, v) and ``load`` (2m, m), from one (3m, 3m) matrix exponential in
    the step's own time, as ``modal_propagator``. The parts that do not change with G and
    S are laid out once (a moving support asks for new maps at every step).
    """

    def __init__(self, eigenvalue: np.ndarray, damping: np.ndarray, dt: float) -> None:
        m = eigenvalue.shape[0]
        self.m, self.dt = m, float(dt)
        self._system = np.zeros((3 * m, 3 * m))
        self._system[:m, m:2 * m] = np.eye(m)
        self._system[m:2 * m, 2 * m:] = np.eye(m)
        self._stiffness = -np.diag(eigenvalue) * dt**2
        self._damping = -np.diag(np.broadcast_to(damping, (m,))) * dt
        scale = np.concatenate([np.ones(m), np.full(m, 1.0 / dt)])  # v dt -> v
        self._transition_scale = scale[:, None] / scale[None, :]
        self._load_scale = (scale * dt**2)[:, None]

    def maps(self, gyroscopic: np.ndarray, stiffness: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
        from scipy.linalg import expm

        m, dt, system = self.m, self.dt, self._system
        system[m:2 * m, :m] = self._stiffness
        if stiffness is not None:
            system[m:2 * m, :m] -= stiffness * dt**2
        system[m:2 * m, m:2 * m] = self._damping - gyroscopic * dt
        exponential = expm(system)
        return (exponential[:2 * m, :2 * m] * self._transition_scale,
                exponential[:2 * m, 2 * m:] * self._load_scale)


def advance_in_halves(attempt: Callable[[_State, float], tuple[_State | None, str]],
                      state: _State, time: float, end: float, *, number: int, dt: float,
                      method: str, advice: str, on_split: Callable[[], None],
                      depth: int = 0) -> _State:
    """The state at ``end`` from ``state`` at ``time`` s, by ``attempt(state, h)`` -> (the
    state h s later, or None and why not). A failed attempt is redone as two halves
    (``on_split()`` is called for each split), down to dt / 2^``MAX_SPLIT``; then
    ``SimulationError`` names step ``number`` (1-based, of length ``dt``), the sub-step,
    the reason and ``advice``."""
    result, reason = attempt(state, end - time)
    if result is not None:
        return result
    if depth == MAX_SPLIT:
        raise SimulationError(
            f"{method}: step {number} (t = {(number - 1) * dt:.6g} s to {number * dt:.6g} s) "
            f"did not converge: {reason} (sub-step from t = {time:.6g} s of dt / "
            f"{2 ** depth}); lower dt or the loads, or {advice}")
    on_split()
    middle_time = time + 0.5 * (end - time)
    halves = {"number": number, "dt": dt, "method": method, "advice": advice,
              "on_split": on_split, "depth": depth + 1}
    middle = advance_in_halves(attempt, state, time, middle_time, **halves)
    return advance_in_halves(attempt, middle, middle_time, end, **halves)
