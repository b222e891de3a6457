"""nonlinear_full's constraints and moving supports in time: a free body spinning, a
pinned end, a clamp that rides a rotating support (the rigid limit, and centrifugal
stiffening against Southwell)."""

import numpy as np
import pytest
from test_nonlinear_full_common import STEEL, lattice, loads_of, rod, stepper

from rodsim.config.common import ProfileConfig
from rodsim.config.structure import MaterialConfig
from rodsim.reference import pendulum
from rodsim.scene.loads import Profile
from rodsim.scene.supports import AxisMotion

STIFF = MaterialConfig(density=1100.0, youngs_modulus=2.0e9, shear_modulus=2.0e9 / 2.6)


def _run(made, state, steps):
    states = [state]
    for _ in range(steps):
        states.append(made.step(states[-1]))
    return states


def test_a_free_spinning_lattice_stays_rigid():
    """Frame indifference of the mass: a free steel lattice given a rigid spin about an
    axis that is not principal tumbles through large rotations (2 s at up to 2.3 rad/s)
    with every rod length kept to 1e-9 (the centrifugal strain rho omega^2 r^2 / E is
    2e-10; a mass that did not turn with the rods would strain them at once)."""
    graph = lattice(rings=3, material=STEEL)
    made = stepper(graph, loads_of(graph), dt=0.01)
    center = graph.node_position.mean(axis=0)
    omega = np.array([0.5, 1.0, 2.0])
    velocity = np.concatenate([np.cross(omega, graph.node_position - center),
                               np.repeat(omega[None], graph.node_count, axis=0)], axis=1)
    states = _run(made, made.initial_state(velocity), 200)
    rest = graph.edge_length
    nodes = graph.edge_nodes
    turned = 0.0
    for state in states:
        position = made.positions(state)
        length = np.linalg.norm(position[nodes[:, 1]] - position[nodes[:, 0]], axis=1)
        assert np.abs(length / rest - 1.0).max() < 1e-9
        turned = max(turned, float(np.linalg.norm(made.rotations(state), axis=1).max()))
    assert turned > 2.5  # it did turn far


def test_a_pinned_rod_swings_as_the_rigid_pendulum():
    """A stiff rod (E = 2 GPa: its first flexible mode is 70 times faster than the swing)
    pinned at one end (fix: position: free to turn), released horizontal: its half period
    is the rigid rod's exact large-amplitude one (1.18 times the small-angle one).
    Measured 4.5e-5 off at dt = 2 ms (dt's error and the flexibility)."""
    length = 0.2
    graph = rod(9, length=length, fixed=(([0], "position"),), material=STIFF)
    dt = 0.002
    made = stepper(graph, loads_of(graph, gravity=(0.0, -9.8, 0.0)), dt=dt,
                   spectral_radius=1.0)
    state = made.initial_state(np.zeros((9, 6)))
    angle, times = [], []
    for _ in range(round(0.7 / dt)):
        state = made.step(state)
        tip = made.positions(state)[-1]
        angle.append(np.arctan2(tip[0], -tip[1]))  # from the downward vertical
        times.append(state.time)
    angle, times = np.array(angle), np.array(times)
    cross = np.flatnonzero(np.sign(angle[:-1]) != np.sign(angle[1:]))
    crossings = times[cross] + dt * angle[cross] / (angle[cross] - angle[cross + 1])
    assert crossings.size == 2  # down through the vertical, and back
    expected = pendulum.period(length, 0.5 * np.pi, gravity=9.8)
    assert 2 * np.diff(crossings)[0] == pytest.approx(expected, rel=2e-4)
    assert np.abs(made.positions(state)[0]).max() == 0.0  # the pin stays put


def _spin(rate: float, *, ramp: float, pivot=(0.0, 0.0, 0.0)) -> AxisMotion:
    """A support turning about z through ``pivot``, at ``rate`` after a smooth ramp."""
    return AxisMotion(axis=np.array([0.0, 0.0, 1.0]), rate=rate, pivot=np.asarray(pivot),
                      rate_profile=Profile(ProfileConfig(kind="smooth_ramp", start=0.0,
                                                         duration=ramp)),
                      velocity=np.zeros(3), velocity_profile=Profile())


def test_a_stiff_rod_follows_its_rotating_support_rigidly():
    """The rigid-body limit: a steel rod clamped to a support that spins up to 3 rad/s
    about an axis 5 cm behind the clamp stays on the support's rigid motion
    Q(t) (X - p) + p but for its bending lag under the spin-up, below the quasi-static
    rho A alpha (L + r) L^4 / (8 E I) = 9e-5 L at the ramp's largest alpha (9 rad/s^2)
    (measured 6.7e-5 L; the test allows 2e-4 L). The same motion given as bare poses
    (Q, p, d), with rates by central differences, gives the same run (measured 3e-16 L)."""
    length = 0.2
    graph = rod(9, length=length, material=STEEL)
    pivot = np.array([-0.05, 0.0, 0.0])
    motion = _spin(3.0, ramp=0.5, pivot=pivot)
    made = stepper(graph, loads_of(graph), dt=0.005, motion=motion)
    states = _run(made, made.initial_state(np.zeros((9, 6))), 200)
    for state in states[::20]:
        pose = motion.state(state.time)
        rigid = (graph.node_position - pivot) @ pose.rotation.T + pivot
        assert np.abs(made.positions(state) - rigid).max() < 2e-4 * length
        np.testing.assert_allclose(made.rotations(state)[0], pose.rotation_vector, atol=1e-12)
    assert np.linalg.norm(states[-1].q.reshape(-1, 6)[-1, 3:]) > 2.0  # turned > 2 rad

    def poses(t):
        pose = motion.state(t)
        return pose.rotation, pose.pivot, pose.offset

    bare = stepper(graph, loads_of(graph), dt=0.005, motion=poses)
    other = _run(bare, bare.initial_state(np.zeros((9, 6))), 200)
    assert np.abs(bare.positions(other[-1]) - made.positions(states[-1])).max() < 1e-12 * length


def test_spinning_stiffens_the_flapping_rod_as_southwell_says():
    """Centrifugal stiffening: the paper rod clamped to a hub (radius 0) spinning at its own
    first frequency Omega = omega_0 flaps out of the spin plane at omega^2 = omega_0^2 +
    1.193 Omega^2 (Southwell; 1.193 the coefficient of a uniform cantilever's first flap
    mode), 1.48 omega_0. Measured 0.5% below; the test allows 2%."""
    graph = rod(16)
    omega0 = 1.8751**2 * np.sqrt(11.0e6 * np.pi * 0.002**4 / 4 / (1100 * np.pi * 0.002**2
                                                                   * 0.2**4))
    made = stepper(graph, loads_of(graph), dt=0.005, motion=_spin(omega0, ramp=1.0),
                   spectral_radius=0.9)
    velocity = np.zeros((16, 6))
    velocity[1:, 2] = 1e-3 * np.linspace(0.0, 1.0, 16)[1:] ** 2  # a small flap
    state = made.initial_state(velocity)
    flap, times = [], []
    for _ in range(round(3.5 / 0.005)):
        state = made.step(state)
        if state.time > 1.2:
            flap.append(made.positions(state)[-1, 2])
            times.append(state.time)
    flap, times = np.array(flap), np.array(times)
    up = np.flatnonzero((flap[:-1] < 0) & (flap[1:] >= 0))
    crossings = times[up] + 0.005 * -flap[up] / (flap[up + 1] - flap[up])
    measured = 2 * np.pi / np.mean(np.diff(crossings))
    assert measured == pytest.approx(omega0 * np.sqrt(1.0 + 1.193), rel=2e-2)
