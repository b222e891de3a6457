"""Issue 19's rigid-support must-shows, for every method that takes a moving support,
against answers that do not use rodsim's support code.

(a) A stiff paper rod (0.2 m, 4 mm, rho 1100; 12 nodes, clamped at node 0) on a body
following two keyframes, 90 degrees about a normal or an oblique axis in 0.5 s with a
translation, follows the rigid motion of its rest shape, R(theta(t) n) x0 + s(t) D with
the clamped cubic s = 3 tau^2 - 2 tau^3 of the two-keyframe spline, at every frame.

How close is physical: the motion's peak angular acceleration 6 (pi/2) / 0.5^2 = 37.7
rad/s^2 (at t = 0, where the spline's acceleration jumps from 0) loads the clamped rod,
and a stiff rod deflects quasi-statically by load / stiffness (cantilever tip: q L^4 /
(8 EI) for a uniform load, 11 q1 L^4 / (120 EI) for one rising to q1). For E x 1e4
(1.1e11 Pa) that is 1.1e-5 m = 5.5e-5 L for the rotation alone, and the undamped rod
rings about it after the acceleration's jump (up to twice it): the issue's 1e-6 L is not
physically attainable at E x 1e4, and no method can meet it there. So:

- at E x 1e4 the worst deviation lies between 0.8 and 2.2 times the beam theory's peak
  quasi-static tip deflection (``_quasi_static_tip``: 7.9e-5 L for the normal turn with
  its translation, 7.1e-5 L for the oblique one): the inertial loads are there and the
  answer is the elastic rod's (measured 1.42 to 1.55 times it for the modal methods and
  linear_full, 0.99 for nonlinear_full, whose generalized-alpha damps the unresolved
  ringing; worst 2.4e-5 m = 1.2e-4 L);
- at E x 1e7 (1.1e14 Pa: the same deflection 1,000 times smaller) every method follows
  the rigid motion to 1e-6 L at every frame, dt 1/30 and 1/120 s (measured 0.60e-7 to
  1.47e-7 L, 0.85 to 1.85 times the quasi-static deflection);
- at E x 1e10 to 1e-9 L (measured 0.6e-10 to 1.4e-10 L: still the elastic deflection,
  scaling as 1/E), so the keyframe accelerations, the large rotations and the world-frame
  output add less than 1e-10 L.

(b) A rod spinning steadily about its own clamped axis (2 turns/s from t = 0, above the
paper rod's first critical speed omega_1 = 8.8 rad/s, given its support's rigid velocity
by ``initial.velocity``) stays straight and does not drift in twist over 1,000 steps of
1/30 s. Points on the axis feel no centrifugal load and a round section has no preferred
bending plane, so straight is an equilibrium; above omega_1 it is stable only through the
Coriolis force (in the support's frame the centrifugal softening exceeds the bending
stiffness), so an explicit Coriolis or softening term lets the rounding errors grow. Along
x the off-axis components stay exactly 0 (nothing breaks the symmetry); along a slanted
direction rounding seeds them at 1e-17 m, and they must stay below 1e-11 L = 2e-12 m
(measured 1e-15 L for every method; linear_full was 7.7e-7 L at 2 turns/s and 36 m at 0.5
turn/s before its Coriolis force and spin stiffness were made implicit). The twist
relative to the support, log(Q^T R_i), stays below 1e-12 rad (measured 1.4e-15 rad, 1.5e-14
for nonlinear_full).
"""

from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rodsim.commands.run import build_model
from rodsim.config import load_scenario, load_structure
from rodsim.geometry.build import build_graph
from rodsim.methods.registry import MODELESS_METHODS, make_stepper
from rodsim.modal.modes import compute_modes
from rodsim.scene.loads import initial_velocity
from rodsim.simulate import simulate

METHODS = ("modal_warping", "modal_warping_edges", "linear_modal", "linear_full",
           "nonlinear_full")
LENGTH, DIAMETER, DENSITY = 0.2, 0.004, 1100.0
E_RUBBER = 11.0e6
DURATION, RAMP = 0.6, 0.5  # s: the keyframed turn takes RAMP, then the body is held
ANGLE = 0.5 * math.pi
# (axis of the 90-degree turn, translation D): normal to the rod, and oblique
MOTIONS = {"normal": ((0.0, 0.0, 1.0), (0.05, 0.1, 0.0)),
           "oblique": ((1.0, 1.0, 1.0), (0.05, 0.1, -0.05))}
SPIN = 4.0 * math.pi  # rad/s: 2 turns/s
SLANT = (1.0 / 3.0, 2.0 / 3.0, 2.0 / 3.0)


def _rod(tmp_path, youngs_modulus: float, direction=(1.0, 0.0, 0.0), nodes: int = 12):
    end = [LENGTH * float(c) for c in direction]
    path = tmp_path / "rod.yaml"
    path.write_text(textwrap.dedent(f"""
        geometry: {{line: {{start: [0, 0, 0], end: {end}, nodes: {nodes}}}}}
        section: {{shape: circle, diameter: {DIAMETER}}}
        material: {{density: {DENSITY}, youngs_modulus: {youngs_modulus!r}, poisson_ratio: 0.5}}
        constraints: [{{nodes: [0], fix: all}}]
        modes: {{count: 8}}
        """))
    config = load_structure(path)
    graph, _ = build_graph(config, None)
    return graph, compute_modes(graph, config.modes)[0]


def _stepper(tmp_path, graph, basis, method: str, text: str):
    path = tmp_path / "scenario.yaml"
    path.write_text(text + f"method: {method}\n"
                    "output: {every: 1, fields: [position, rotation], energy: false}\n")
    scenario = load_scenario(path)
    model = build_model(scenario, graph, None if method in MODELESS_METHODS else basis)
    return scenario, make_stepper(method, model, steps=scenario.time.steps)


def _smooth(t: float) -> tuple[float, float, float]:
    """s, s', s'' of the clamped cubic through two keyframes, 0 -> 1 over RAMP, held."""
    tau = min(max(t / RAMP, 0.0), 1.0)
    if t > RAMP:
        return 1.0, 0.0, 0.0
    return (3 * tau**2 - 2 * tau**3, 6 * tau * (1 - tau) / RAMP,
            (6 - 12 * tau) / RAMP**2)


def _rigid(t: float, axis: np.ndarray, translation: np.ndarray, rest: np.ndarray):
    s = _smooth(t)[0]
    return Rotation.from_rotvec(ANGLE * s * axis).apply(rest) + s * translation


def _quasi_static_tip(youngs_modulus: float, axis: np.ndarray, translation: np.ndarray
                      ) -> float:
    """The peak over the motion of the clamped rod's quasi-static tip deflection (m),
    Euler-Bernoulli, under its body-frame inertial load per unit mass: -Q^T d'' (uniform)
    - alpha x x e_x + omega^2 (x e_x - n (n . e_x) x) (linear in x), transverse parts."""
    stiffness = youngs_modulus * math.pi * DIAMETER**4 / 64.0
    mass = DENSITY * math.pi * DIAMETER**2 / 4.0
    ex = np.array([1.0, 0.0, 0.0])
    worst = 0.0
    for t in np.linspace(0.0, RAMP, 2001):
        s, rate, accel = _smooth(t)
        q = Rotation.from_rotvec(ANGLE * s * axis).as_matrix()
        uniform = -q.T @ (accel * translation)
        linear = (-np.cross(ANGLE * accel * axis, ex)
                  + (ANGLE * rate)**2 * (ex - axis * axis[0]))
        uniform[0] = linear[0] = 0.0  # the axial part only stretches the rod
        tip = mass * LENGTH**4 / stiffness * (uniform / 8.0 + 11.0 * linear * LENGTH / 120.0)
        worst = max(worst, float(np.linalg.norm(tip)))
    return worst


def _keyframe_run(tmp_path, method, youngs_modulus, motion, dt, *, duration=DURATION,
                  damping=0.0):
    axis, translation = (np.asarray(v, dtype=np.float64) for v in MOTIONS[motion])
    axis = axis / np.linalg.norm(axis)
    graph, basis = _rod(tmp_path, youngs_modulus)
    turn = [float(c) for c in ANGLE * axis]
    text = ("support:\n  keyframes:\n"
            "    - {time: 0.0, position: [0, 0, 0], rotation: [0, 0, 0]}\n"
            f"    - {{time: {RAMP}, position: {translation.tolist()}, rotation: {turn}}}\n"
            f"time: {{dt: {dt!r}, duration: {duration}}}\n"
            f"damping: {{mass: {damping}}}\n")
    scenario, stepper = _stepper(tmp_path, graph, basis, method, text)
    rest = graph.node_position
    worst = []

    def sink(frame) -> None:
        expected = _rigid(frame.time, axis, translation, rest)
        worst.append(float(np.linalg.norm(frame.arrays["position"] - expected, axis=1).max()))

    simulate(stepper, stepper.initial_state(np.zeros((graph.node_count, 6))),
             steps=scenario.time.steps, fields=("position",), energy=False, sink=sink)
    assert len(worst) == scenario.time.steps + 1
    if damping:
        return worst[-1], axis, translation
    return max(worst), axis, translation


@pytest.mark.parametrize("dt", [1.0 / 30.0, 1.0 / 120.0], ids=["dt30", "dt120"])
@pytest.mark.parametrize("motion", sorted(MOTIONS))
@pytest.mark.parametrize("method", METHODS)
def test_a_very_stiff_rod_follows_keyframed_large_rotations(tmp_path, method, motion, dt):
    """E x 1e7: within 1e-6 L of the rigid motion at every frame (its elastic deflection
    is 1.1e-7 L at most)."""
    worst, axis, translation = _keyframe_run(tmp_path, method, E_RUBBER * 1e7, motion, dt)
    assert worst < 2.2 * _quasi_static_tip(E_RUBBER * 1e7, axis, translation)
    assert worst < 1e-6 * LENGTH


@pytest.mark.parametrize("motion", sorted(MOTIONS))
@pytest.mark.parametrize("method", METHODS)
def test_the_rigid_motion_is_exact_below_the_elastic_deflection(tmp_path, method, motion):
    """E x 1e10: within 1e-9 L (the deflection, 1.1e-10 L, is all that is left)."""
    worst, axis, translation = _keyframe_run(tmp_path, method, E_RUBBER * 1e10, motion,
                                             1.0 / 30.0)
    assert worst < 2.2 * _quasi_static_tip(E_RUBBER * 1e10, axis, translation)
    assert worst < 1e-9 * LENGTH


@pytest.mark.parametrize("motion", sorted(MOTIONS))
@pytest.mark.parametrize("method", METHODS)
def test_a_stiff_rod_deflects_from_the_keyframed_motion_as_beam_theory_says(
        tmp_path, method, motion):
    """E x 1e4 (the issue's rod): the worst deviation from the rigid motion is the
    elastic rod's, 0.8 to 2.2 times beam theory's peak quasi-static tip deflection
    (5.5e-5 L and more): 1e-6 L is out of physical reach here (module docstring)."""
    worst, axis, translation = _keyframe_run(tmp_path, method, E_RUBBER * 1e4, motion,
                                             1.0 / 30.0)
    bound = _quasi_static_tip(E_RUBBER * 1e4, axis, translation)
    assert bound > 50e-6 * LENGTH  # the 1e-6 L is 50 times below the physics
    assert 0.8 * bound < worst < 2.2 * bound


# Along x nothing breaks the symmetry (every off-axis component stays exactly 0, measured
# for nonlinear_full too): its 1,000 steps (about 13 s) run on the slanted rod only.
SPIN_CASES = [(method, direction) for method in METHODS for direction in ("x", "slanted")
              if (method, direction) != ("nonlinear_full", "x")]


@pytest.mark.parametrize(("method", "direction"), SPIN_CASES)
def test_a_rod_spinning_about_its_own_axis_stays_straight(tmp_path, method, direction):
    """2 turns/s about the rod's own clamped axis, 1,000 steps of 1/30 s: every node
    within 1e-11 L of the axis, its twist relative to the support below 1e-12 rad."""
    from rodsim.rotations import exp_map, log_map

    axis = np.array((1.0, 0.0, 0.0) if direction == "x" else SLANT)
    graph, basis = _rod(tmp_path, E_RUBBER, axis, nodes=12 if method != "nonlinear_full"
                        else 7)
    spin = [float(c) for c in SPIN * axis]
    text = (f"support: {{rotation: {{axis: {axis.tolist()}, rate: {SPIN!r}, "
            "center: [0, 0, 0]}}\n"
            f"initial: {{velocity: [{{angular_velocity: {spin}, center: [0, 0, 0]}}]}}\n"
            "time: {dt: 0.03333333333333333, steps: 1000}\n")
    scenario, stepper = _stepper(tmp_path, graph, basis, method, text)
    off, twist = [], []

    def sink(frame) -> None:
        position = frame.arrays["position"]
        along = position @ axis
        off.append(float(np.linalg.norm(position - along[:, None] * axis, axis=1).max()))
        turn = Rotation.from_rotvec(SPIN * frame.time * axis).as_matrix()
        relative = np.einsum("ji,njk->nik", turn, exp_map(frame.arrays["rotation"]))
        twist.append(float(np.abs(log_map(relative)).max()))

    simulate(stepper, stepper.initial_state(initial_velocity(scenario, graph)), steps=1000,
             fields=("position", "rotation"), energy=False, sink=sink)
    assert len(off) == 1001
    assert max(off) < 1e-11 * LENGTH
    assert max(twist) < 1e-12


@pytest.mark.parametrize("method", METHODS)
def test_a_stiff_rod_settles_on_the_rigid_pose_after_the_last_keyframe(tmp_path, method):
    """E x 1e4 with mass damping 50 /s (2.8% of critical on the first mode, 880 rad/s):
    0.6 s after the body stops at its last keyframe the rod is back on the rigid pose to
    1e-6 L (its ringing has decayed by e^-15; measured 1e-11 L for the modal methods,
    9e-11 L nonlinear_full, 4e-10 L linear_full). The support used to keep the spline's
    end acceleration (37.7 rad/s^2 and 2.9 m/s^2 here) after the last keyframe, the body
    held at rest: the body-frame methods settled 8.1e-6 m (4.0e-5 L) off, under the
    loads of a motion that had ended (nonlinear_full, which takes the pose only, did not)."""
    worst, _, _ = _keyframe_run(tmp_path, method, E_RUBBER * 1e4, "oblique", 1.0 / 30.0,
                                duration=1.1, damping=50.0)
    assert worst < 1e-6 * LENGTH
