"""modal_chain (rodsim.methods.chain): kernels against finite differences, the settled paper
rod against the elastica, second-order convergence in the link count, dt independence, the
energy balance, twist and rectangular sections against closed forms, a branching tree
against a straight rod, and the refusals."""

import math
import textwrap

import numpy as np
import pytest

from rodsim.commands.run import build_model
from rodsim.config import load_scenario, load_structure
from rodsim.errors import InputError
from rodsim.geometry.build import build_graph
from rodsim.methods.chain import kinematics, mechanics, series
from rodsim.methods.chain.stepper import ChainStepper
from rodsim.methods.chain.structure import build_chain
from rodsim.methods.registry import make_stepper
from rodsim.modal.modes import compute_modes
from rodsim.reference.elastica import cantilever
from rodsim.rotations import exp_map, left_jacobian
from rodsim.scene.loads import initial_velocity
from rodsim.simulate import simulate

E_RUBBER = 11.0e6
RADIUS = 0.002
EI = E_RUBBER * math.pi * RADIUS**4 / 4  # N m^2
GJ = E_RUBBER / 3.0 * math.pi * RADIUS**4 / 2  # nu = 0.5: G = E / 3
WEIGHT = 1100.0 * math.pi * RADIUS**2  # kg/m
L = 0.2

ROD = """
geometry: {line: {start: [0, 0, 0], end: [0.2, 0, 0], nodes: NODES}}
section: {shape: circle, diameter: 0.004}
material: {density: 1100.0, youngs_modulus: 11.0e6, poisson_ratio: 0.5}
constraints: [{nodes: [0], fix: all}]
modes: {count: 8}
"""


def _structure(tmp_path, text, mesh=None, name="structure.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    config = load_structure(path)
    graph, _ = build_graph(config, mesh)
    basis, _ = compute_modes(graph, config.modes)
    return graph, basis


def _scenario(tmp_path, text, name="scenario.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return load_scenario(path)


def _scene(loads, *, dt="0.0333333333333333", duration=10.0, damping=2.0, extra=""):
    return (f"loads: {loads}\ndamping: {{mass: {damping}}}\n"
            f"time: {{dt: {dt}, duration: {duration}}}\nmethod: modal_chain\n{extra}")


def _run(tmp_path, graph, basis, text, *, fields=("position",), keep_last=True, **options):
    """Run a scenario; ``options`` go to ``ChainStepper`` (none: through make_stepper)."""
    scenario = _scenario(tmp_path, text)
    model = build_model(scenario, graph, basis)
    stepper = ChainStepper(model, **options) if options else make_stepper(scenario.method,
                                                                           model)
    frames = []
    steps = scenario.time.steps
    result = simulate(stepper, stepper.initial_state(initial_velocity(scenario, graph)),
                      steps=steps, every=steps if keep_last else 1, fields=fields,
                      sink=frames.append)
    return stepper, result, frames


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    return _structure(tmp_path_factory.mktemp("paper"), ROD.replace("NODES", "32"))


# -- the kernels against finite differences -----------------------------------------------------
@pytest.mark.parametrize("scale", [0.05, 1.3])  # the series branch and the direct one
def test_left_jacobian_derivative_matches_finite_differences(scale):
    rng = np.random.default_rng(3)
    theta, v, u, w = (rng.normal(size=3) for _ in range(4))
    theta *= scale / np.linalg.norm(theta)
    coefficient = np.empty(5)
    series.coefficients(theta @ theta, coefficient)
    h = 1e-6
    numeric = (left_jacobian(theta + h * v) - left_jacobian(theta - h * v)) @ u / (2 * h)
    out = np.empty(3)
    series.djl_apply(theta, coefficient, v, u, out)
    # Central differences: truncation h^2 ~ 1e-12, rounding eps / h ~ 1e-10.
    np.testing.assert_allclose(out, numeric, atol=1e-8)
    form = np.empty((3, 3))
    series.djl_form(theta, coefficient, w, form)
    for k in range(3):
        for m in range(3):
            series.djl_apply(theta, coefficient, np.eye(3)[m], np.eye(3)[k], out)
            assert form[k, m] == pytest.approx(w @ out, abs=1e-12)


@pytest.fixture(scope="module")
def bent(tmp_path_factory):
    """A short rectangular rod with a random 5-column basis, at a random configuration."""
    graph, basis = _structure(tmp_path_factory.mktemp("bent"), """
        geometry: {line: {start: [0, 0, 0], end: [0.1, 0.05, 0.02], nodes: 7}}
        section: {shape: rectangle, width: 0.004, height: 0.003}
        material: {density: 1100.0, youngs_modulus: 11.0e6, poisson_ratio: 0.5}
        constraints: [{nodes: [0], fix: all}]
        """)
    chain = build_chain(graph, basis.fixed_dof)
    rng = np.random.default_rng(0)
    theta = rng.normal(size=(chain.edge_count, 3, 5))
    tree_modes = np.array([0, 5])
    return chain, theta, tree_modes, 0.3 * rng.normal(size=5), rng


def _pose(chain, theta, tree_modes, q):
    edges, nodes = chain.edge_count, chain.node_count
    out = (np.empty((nodes, 3)), np.empty((edges, 3, 3)), np.empty((edges, 3, 3)),
           np.empty((edges, 3, 3)), np.empty((edges, 3)), np.empty((edges, 5)))
    kinematics.pose(chain.parent, chain.start, chain.end, chain.length, chain.relative, theta,
                 chain.tree_edges, tree_modes, q, chain.rest_position, *out)
    return out


def _points(chain, theta, tree_modes, q):
    position, frame, *_ = _pose(chain, theta, tree_modes, q)
    return position, np.swapaxes(frame[:, :, 1:], 1, 2)  # (N, 3), (E, 2, 3)


def _jacobians(chain, theta, tree_modes, q):
    position, frame, base, joint, rotation, coefficient = _pose(chain, theta, tree_modes, q)
    m = theta.shape[2]
    axis, omega = np.zeros((chain.edge_count, 3, m)), np.zeros((chain.edge_count, 3, m))
    node_j = np.zeros((chain.node_count, 3, m))
    frame_j = np.zeros((chain.edge_count, 2, 3, m))
    mechanics.jacobian(chain.parent, chain.start, chain.end, chain.length, theta,
                     chain.tree_edges, tree_modes, frame, joint, axis, omega, node_j, frame_j)
    return (position, frame, base, joint, rotation, coefficient), axis, omega, node_j, frame_j


def _generalized(chain, theta, tree_modes, q, node_load, frame_load, moment):
    position, frame, _, joint, *_ = _pose(chain, theta, tree_modes, q)
    out = np.empty(theta.shape[2])
    force_sum, moment_sum = np.empty((chain.edge_count, 3)), np.empty((chain.edge_count, 3))
    mechanics.generalized(chain.parent, chain.start, chain.end, chain.load_end, theta,
                        chain.tree_edges, tree_modes, position, frame, joint, node_load,
                        frame_load, moment, out, force_sum, moment_sum)
    return out, force_sum, moment_sum


def test_jacobian_generalized_force_and_geometric_stiffness(bent):
    """J against differences of the positions and axes; J^T lambda against the direct sum;
    d(J^T lambda)/dq at fixed loads (forces and pure moments) against differences of it."""
    chain, theta, tree_modes, q, rng = bent
    pose, axis, omega, node_j, frame_j = _jacobians(chain, theta, tree_modes, q)
    h = 1e-6
    for k in range(q.size):
        dq = np.zeros(q.size)
        dq[k] = h
        plus, minus = _points(chain, theta, tree_modes, q + dq), _points(
            chain, theta, tree_modes, q - dq)
        # Truncation h^2 * |x'''| ~ 1e-12 m, rounding 1e-16 / h ~ 1e-10.
        np.testing.assert_allclose(node_j[:, :, k], (plus[0] - minus[0]) / (2 * h), atol=1e-8)
        np.testing.assert_allclose(frame_j[..., k], (plus[1] - minus[1]) / (2 * h), atol=1e-8)
    node_load = rng.normal(size=(chain.node_count, 3))
    frame_load = rng.normal(size=(chain.edge_count, 2, 3))
    moment = rng.normal(size=(chain.node_count, 3))
    force, force_sum, moment_sum = _generalized(chain, theta, tree_modes, q, node_load,
                                                frame_load, np.zeros_like(moment))
    direct = (np.einsum("njk,nj->k", node_j, node_load)
              + np.einsum("eajk,eaj->k", frame_j, frame_load))
    np.testing.assert_allclose(force, direct, rtol=1e-12, atol=1e-12)
    force, force_sum, moment_sum = _generalized(chain, theta, tree_modes, q, node_load,
                                                frame_load, moment)
    position, frame, base, joint, rotation, coefficient = pose
    stiffness = np.zeros((1, q.size, q.size))
    mechanics.geometric_stiffness(chain.parent, chain.start, chain.load_end, theta,
                                chain.tree_edges, tree_modes, frame, base, rotation,
                                coefficient, axis, omega, node_j, frame_j, node_load,
                                frame_load, force_sum, moment_sum, stiffness)
    numeric = np.empty((q.size, q.size))
    for k in range(q.size):
        dq = np.zeros(q.size)
        dq[k] = h
        numeric[:, k] = (_generalized(chain, theta, tree_modes, q + dq, node_load, frame_load,
                                      moment)[0]
                         - _generalized(chain, theta, tree_modes, q - dq, node_load,
                                        frame_load, moment)[0]) / (2 * h)
    np.testing.assert_allclose(stiffness[0], numeric, atol=1e-6 * np.abs(numeric).max())
    assert np.abs(numeric - numeric.T).max() > 1e-3 * np.abs(numeric).max()  # dead moments


def test_fused_passes_repeat_pose_and_motion_bit_for_bit(bent):
    """The step's fused pass (``_pose_motion``) and positions-only pass (``positions``)
    are the same arithmetic as ``pose`` then ``motion``: equal bit for bit, at joint
    turns past and below the series angle."""
    chain, theta, tree_modes, q, _ = bent
    rng = np.random.default_rng(1)  # not the fixture's: the tests after it draw from that
    v, u = rng.normal(size=q.size), rng.normal(size=q.size)
    edges, nodes = chain.edge_count, chain.node_count
    for at in (q, 1e-3 * q):
        pose = _pose(chain, theta, tree_modes, at)
        moving = (np.empty((nodes, 3)), np.empty((edges, 2, 3)), np.empty((nodes, 3)),
                  np.empty((edges, 2, 3)))
        kinematics.motion(chain.parent, chain.start, chain.end, chain.length, theta,
                       chain.tree_edges, tree_modes, *pose[1:], v, u, *moving)
        fused = (np.empty((nodes, 3)), np.empty((edges, 3, 3)), np.empty((edges, 3, 3)),
                 np.empty((nodes, 3)), np.empty((edges, 2, 3)), np.empty((nodes, 3)),
                 np.empty((edges, 2, 3)))
        kinematics.pose_motion(chain.parent, chain.start, chain.end, chain.length,
                             chain.relative, theta, chain.tree_edges, tree_modes, at, v, u,
                             chain.rest_position, *fused, np.empty((edges, 3)),
                             np.empty((edges, 3)))
        kept = (pose[0], pose[1], pose[3])  # position, frame, joint map
        for expected, got in zip((*kept, *moving), fused, strict=True):
            np.testing.assert_array_equal(got, expected)
        alone = np.empty((nodes, 3)), np.empty((edges, 3, 3))
        kinematics.positions(chain.parent, chain.start, chain.end, chain.length, chain.relative,
                          theta, chain.tree_edges, tree_modes, at, chain.rest_position, *alone)
        np.testing.assert_array_equal(alone[0], pose[0])
        np.testing.assert_array_equal(alone[1], pose[1])
    angles = np.linalg.norm(np.einsum("eik,k->ei", theta, q), axis=1)
    assert angles.max() > 0.5 > 1e-3 * angles.max()  # both branches of the coefficients


def test_motion_and_the_derivatives_of_its_bias(bent):
    """Point accelerations J u + (dJ/dt) v against second differences of the positions
    along q(t) = q + v t + u t^2 / 2; d(bias)/dv against differences of the bias; at q = 0
    (where the second derivative of J_l is exact) d(bias)/dq likewise."""
    chain, theta, tree_modes, q, rng = bent
    v, u = rng.normal(size=q.size), rng.normal(size=q.size)

    def motion(at, rate, direction):
        position, frame, base, joint, rotation, coefficient = _pose(chain, theta, tree_modes,
                                                                    at)
        out = (np.empty((chain.node_count, 3)), np.empty((chain.edge_count, 2, 3)),
               np.empty((chain.node_count, 3)), np.empty((chain.edge_count, 2, 3)))
        kinematics.motion(chain.parent, chain.start, chain.end, chain.length, theta,
                       chain.tree_edges, tree_modes, frame, base, joint, rotation,
                       coefficient, rate, direction, *out)
        return out

    node_v, frame_v, node_a, frame_a = motion(q, v, u)
    # Velocities: h = 1e-5, truncation h^2 (third derivative) / 6 ~ 1e-9, rounding
    # 1e-16 / h ~ 1e-11.
    h = 1e-5
    points = [_points(chain, theta, tree_modes, q + v * t + 0.5 * u * t * t) for t in (-h, h)]
    np.testing.assert_allclose(node_v, (points[1][0] - points[0][0]) / (2 * h), atol=1e-8)
    np.testing.assert_allclose(frame_v, (points[1][1] - points[0][1]) / (2 * h), atol=1e-8)
    # Accelerations: h = 1e-4, truncation h^2 (fourth derivative) / 12 ~ 1e-7, rounding
    # 1e-16 / h^2 ~ 1e-8.
    h = 1e-4
    points = [_points(chain, theta, tree_modes, q + v * t + 0.5 * u * t * t)
              for t in (-h, 0.0, h)]
    np.testing.assert_allclose(node_a, (points[2][0] - 2 * points[1][0] + points[0][0]) / h**2,
                               atol=1e-5)
    np.testing.assert_allclose(frame_a, (points[2][1] - 2 * points[1][1] + points[0][1])
                               / h**2, atol=1e-5)
    for at in (q, np.zeros(q.size)):
        pose, axis, omega, *_ = _jacobians(chain, theta, tree_modes, at)
        position, frame, base, joint, rotation, coefficient = pose
        m = q.size
        by_rate = (np.zeros((chain.node_count, 3, m)), np.zeros((chain.edge_count, 2, 3, m)))
        mechanics.rate_derivative(chain.parent, chain.start, chain.end, chain.length, theta,
                                chain.tree_edges, tree_modes, frame, base, joint, rotation,
                                coefficient, axis, omega, v, *by_rate)
        by_q = (np.zeros((chain.node_count, 3, m)), np.zeros((chain.edge_count, 2, 3, m)))
        mechanics.bias_derivative(chain.parent, chain.start, chain.end, chain.length, theta,
                                chain.tree_edges, tree_modes, frame, base, joint, rotation,
                                coefficient, omega, v, *by_q)
        zero = np.zeros(m)
        for k in range(m):
            dk = np.eye(m)[k]
            # The bias is quadratic in the rates: central differences are exact.
            plus, minus = motion(at, v + dk, zero), motion(at, v - dk, zero)
            np.testing.assert_allclose(by_rate[0][..., k], (plus[2] - minus[2]) / 2, atol=1e-9)
            np.testing.assert_allclose(by_rate[1][..., k], (plus[3] - minus[3]) / 2, atol=1e-9)
            if not np.any(at):
                e = 1e-6
                plus, minus = motion(at + e * dk, v, zero), motion(at - e * dk, v, zero)
                # Truncation e^2 ~ 1e-12, rounding eps |bias| / e ~ 1e-10 |bias|.
                scale = np.abs(plus[2]).max() + np.abs(by_q[0][..., k]).max()
                np.testing.assert_allclose(by_q[0][..., k], (plus[2] - minus[2]) / (2 * e),
                                           atol=1e-7 * scale)


def test_mass_matrix_is_the_kinetic_energy(bent):
    """1/2 v^T M(q) v equals the exact kinetic energy of the rigid links: translation of
    their evenly spread mass and rotation of their sections, from the point velocities."""
    chain, theta, tree_modes, q, rng = bent
    pose, axis, omega, node_j, frame_j = _jacobians(chain, theta, tree_modes, q)
    mass = np.zeros((1, q.size, q.size))
    mechanics.mass_matrix(chain.start, chain.end, chain.edge_mass, chain.section_inertia,
                        chain.tree_edges, tree_modes, node_j, frame_j, mass)
    v = rng.normal(size=q.size)
    node_v, frame_v = node_j @ v, frame_j @ v
    a, b = node_v[chain.start], node_v[chain.end]
    # Uniform rigid link: 1/2 m (|a|^2 + a.b + |b|^2) / 3 for end velocities a and b.
    translation = np.sum(chain.edge_mass * np.sum(a * a + a * b + b * b, axis=1)) / 6
    rotation = 0.5 * np.sum(chain.section_inertia[:, :, None] * frame_v**2)
    assert 0.5 * v @ mass[0] @ v == pytest.approx(translation + rotation, rel=1e-12)


# -- the method against references --------------------------------------------------------------
PAPER_LOADS = {
    "gravity_9.8": ("{gravity: [0, -9.8, 0]}", {"weight_per_length": WEIGHT * 9.8}),
    "gravity_19.6": ("{gravity: [0, -19.6, 0]}", {"weight_per_length": WEIGHT * 19.6}),
    "tip_load_10": (f"{{point: [{{nodes: [31], force: [0, {-10 * EI / L**2!r}, 0]}}]}}",
                    {"tip_force": (0.0, -10 * EI / L**2)}),
}


@pytest.mark.parametrize("case", sorted(PAPER_LOADS))
def test_settled_paper_rod_matches_the_elastica(tmp_path, paper, case):
    """The paper rod (31 links, 8 modes plus the load's static shape, dt = 1/30 s, mass
    damping 2/s, 10 s): settled tip within 1e-3 L of the elastica, every link length exact.
    Measured: 5.1e-4, 6.7e-4, 5.2e-4 L; the 31-link chain's own discretization error is
    about 1 / (2 n^2) = 5e-4 of the deflection, modal_warping misses by 5.6%."""
    loads, reference = PAPER_LOADS[case]
    stepper, result, frames = _run(tmp_path, *paper, _scene(loads),
                                   fields=("position", "velocity"))
    tip = frames[-1].arrays["position"][-1]
    exact = cantilever(L, EI, **reference).tip
    assert np.linalg.norm(tip[:2] - exact) < 1e-3 * L
    assert abs(tip[2]) < 1e-10  # nothing pushes it out of its plane
    assert np.linalg.norm(frames[-1].arrays["velocity"][-1]) < 1e-3  # m/s: settled
    lengths = np.linalg.norm(np.diff(frames[-1].arrays["position"], axis=0), axis=1)
    np.testing.assert_allclose(lengths, L / 31, rtol=1e-12)
    assert result.unconverged_steps <= 1  # the first step of the sudden tip load


def test_link_count_converges_at_second_order(tmp_path):
    """Settled tip under P L^2 / EI = 2: the error against the elastica falls about 4x per
    halving of the link length (measured 4.4x and 4.2x: 4.2e-3, 9.7e-4, 2.3e-4 L)."""
    exact = cantilever(L, EI, tip_force=(0.0, -2 * EI / L**2)).tip
    errors = []
    for nodes in (9, 17, 33):
        graph, basis = _structure(tmp_path, ROD.replace("NODES", str(nodes)))
        loads = f"{{point: [{{nodes: [{nodes - 1}], force: [0, {-2 * EI / L**2!r}, 0]}}]}}"
        _, _, frames = _run(tmp_path, graph, basis, _scene(loads, damping=4.0, duration=6.0))
        errors.append(np.linalg.norm(frames[-1].arrays["position"][-1, :2] - exact))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all(ratios > 3.0) and np.all(ratios < 5.0), ratios


def test_settled_state_does_not_depend_on_dt(tmp_path, paper):
    """Issue 4's criterion: the settled tip at dt = 1/30 s within 0.1% L of dt = 1/1000 s
    (both solve the same static equations; measured 6.5e-5 L, the rest of the settling)."""
    tips = []
    for dt in ("0.0333333333333333", "0.001"):
        _, _, frames = _run(tmp_path, *paper, _scene("{gravity: [0, -9.8, 0]}", dt=dt,
                                                      damping=4.0, duration=5.0))
        tips.append(frames[-1].arrays["position"][-1])
    assert np.linalg.norm(tips[0] - tips[1]) < 1e-3 * L


def test_energy_balance_without_damping_is_second_order(tmp_path, paper):
    """No damping, spectral radius 1 (no numerical dissipation), released under gravity:
    kinetic + strain - work stays 0 to O(dt^2) (measured 4.4e-5, 1.1e-5 of the work at
    dt = 1/250, 1/500); the gravity energy is minus the work of gravity, to rounding."""
    imbalance = []
    for dt in (0.004, 0.002):
        _, _, frames = _run(tmp_path, *paper, _scene(
            "{gravity: [0, -9.8, 0]}", dt=repr(dt), damping=0.0, duration=0.5,
            extra="solver: {spectral_radius: 1.0, tolerance: 1.0e-12, iterations: 30}\n"),
            keep_last=False)
        energy = {name: np.array([f.energy[name] for f in frames]) for name in frames[0].energy}
        scale = energy["work"].max()
        np.testing.assert_allclose(energy["gravity"], -energy["work"], atol=1e-12 * scale)
        imbalance.append(np.abs(energy["kinetic"] + energy["strain"] - energy["work"]).max()
                         / scale)
    assert imbalance[1] < 1e-4
    assert imbalance[0] / imbalance[1] > 3.0


def test_axial_tip_torque_twists_by_t_l_over_gj(tmp_path, paper):
    """A small axial tip torque twists the straight rod by T L / (G J) (the joint lengths
    add up to L, so the discrete twist is exact) and bends nothing."""
    torque = 0.02 * GJ / L
    stepper, _, frames = _run(tmp_path, *paper, _scene(
        f"{{point: [{{nodes: [31], torque: [{torque!r}, 0, 0]}}]}}", damping=20.0,
        duration=3.0), fields=("position", "rotation"))
    rotation = frames[-1].arrays["rotation"]
    assert rotation[-1, 0] == pytest.approx(0.02, rel=1e-6)
    np.testing.assert_allclose(rotation[:, 0], 0.02 * np.linspace(0, 1, 32), atol=0.02 / 31)
    np.testing.assert_allclose(frames[-1].arrays["position"], stepper.rest, atol=1e-9)


@pytest.fixture(scope="module")
def paper16(tmp_path_factory):
    """The paper rod with the stability sweep's 16 modes of its twist cases."""
    return _structure(tmp_path_factory.mktemp("paper16"),
                      ROD.replace("NODES", "32").replace("count: 8", "count: 16"))


@pytest.mark.parametrize("turns", [3, 10])
def test_sudden_end_torque_of_turns_twists_by_t_l_over_gj(tmp_path, paper16, turns):
    """The stability sweep's twist cases (a world tip torque about the rod axis, applied
    at t = 0, dt = 1/30 s): settled, the rod is twisted by T L / (G J) (exact for the
    chain: its joint lengths add up to L) and stays straight, every step converged. The
    old code's predictor threw the torsion coordinates 142 rad a joint off after the first
    step and its energy ran away at step 16; the straight rod's basis mixed bending into
    the twist by 1e-12, which grows at 26/s beyond the buckling torque (T L / EI = 12.6 at
    3 turns), so the straight state is kept only by its exact symmetry."""
    torque = turns * 2.0 * math.pi * GJ / L
    stepper, result, frames = _run(tmp_path, *paper16, _scene(
        f"{{point: [{{nodes: [31], torque: [{torque!r}, 0, 0], frame: world}}]}}",
        damping=20.0, duration=3.0))
    joints = stepper.pose(result.state.q).rotation
    assert joints[:, 0].sum() == pytest.approx(2.0 * math.pi * turns, rel=1e-6)
    assert np.all(joints[:, 1:] == 0.0)
    np.testing.assert_allclose(frames[-1].arrays["position"], stepper.rest, atol=1e-12)
    assert stepper.unconverged_steps == 0


@pytest.mark.parametrize("case", ["gravity_1000", "tip_load_50"])
def test_sudden_extreme_loads_settle_on_the_elastica(tmp_path, paper, case):
    """Gravity 1000 m/s^2 (w L^3 / E I = 800, the rod hangs nearly straight down) and a
    tip load P L^2 / E I = 50, applied at t = 0, dt = 1/30 s, 8 modes: every step
    converges and the settled tip is on the elastica. Measured 8.9e-3 L (every joint DOF:
    4.6e-3 L, the 31 links' own error where the clamp's bending layer (E I / w)^(1/3) is 3
    links long) and 4.6e-4 L. The old code's energy ran away at step 32 under gravity 1000."""
    loads, reference, limit = {
        "gravity_1000": ("{gravity: [0, -1000.0, 0]}", {"weight_per_length": WEIGHT * 1000},
                         1.2e-2),
        "tip_load_50": (f"{{point: [{{nodes: [31], force: [0, {-50 * EI / L**2!r}, 0]}}]}}",
                        {"tip_force": (0.0, -50 * EI / L**2)}, 1e-3)}[case]
    stepper, _, frames = _run(tmp_path, *paper, _scene(loads, damping=4.0, duration=8.0),
                              fields=("position", "velocity"))
    tip = frames[-1].arrays["position"][-1]
    assert np.linalg.norm(tip[:2] - cantilever(L, EI, **reference).tip) < limit * L
    assert np.linalg.norm(frames[-1].arrays["velocity"][-1]) < 1e-3  # m/s: settled
    assert stepper.unconverged_steps == 0


def test_rectangular_section_bends_with_each_axis_rigidity(tmp_path):
    """Small tip forces along the section's width and height: deflections P L^3 / (3 E I)
    times the chain's exact discrete factor 1 + 1 / (2 n^2) + 3 / (2 n^3), with I_z
    (width^3) and I_y (height^3) respectively."""
    graph, basis = _structure(tmp_path, ROD.replace("NODES", "17").replace(
        "{shape: circle, diameter: 0.004}", "{shape: rectangle, width: 0.005, height: 0.002}"))
    n = 16
    factor = 1 + 1 / (2 * n**2) + 3 / (2 * n**3)
    # Local z (height) is world +y for a rod along x (rodsim.geometry.frames); width is along z.
    for axis, second_moment in ((1, 0.005 * 0.002**3 / 12), (2, 0.002 * 0.005**3 / 12)):
        force = np.zeros(3)
        force[axis] = -1e-4 * E_RUBBER * second_moment / L**2
        _, _, frames = _run(tmp_path, graph, basis, _scene(
            f"{{point: [{{nodes: [16], force: {force.tolist()}}}]}}", damping=10.0,
            duration=4.0))
        deflection = frames[-1].arrays["position"][-1, axis]
        expected = force[axis] * L**3 / (3 * E_RUBBER * second_moment) * factor
        # Geometric nonlinearity at P L^2 / EI = 1e-4: relative ~1e-8.
        assert deflection == pytest.approx(expected, rel=1e-5)


def _t_tree(tmp_path, trunk_nodes=5, branch_edges=16):
    """A trunk hanging from a clamp at the origin down to (0, -0.05, 0) and two horizontal
    branches of 0.1 m from its lower end, as OBJ polylines."""
    trunk = np.column_stack([np.zeros(trunk_nodes), np.linspace(0, -0.05, trunk_nodes),
                             np.zeros(trunk_nodes)])
    fraction = np.linspace(0, 1, branch_edges + 1)[1:, None]
    joint = trunk[-1]
    left = joint + fraction * [-0.1, 0, 0]
    right = joint + fraction * [0.1, 0, 0]
    positions = np.vstack([trunk, left, right])
    j = trunk_nodes  # 1-based index of the joint node
    lines = [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in positions]
    lines.append("l " + " ".join(str(i + 1) for i in range(trunk_nodes)))
    lines.append("l " + " ".join(str(i) for i in [j, *range(j + 1, j + branch_edges + 1)]))
    lines.append("l " + " ".join(str(i) for i in [j, *range(j + branch_edges + 1,
                                                             j + 2 * branch_edges + 1)]))
    mesh = tmp_path / "tree.obj"
    mesh.write_text("\n".join(lines) + "\n")
    return _structure(tmp_path, """
        geometry: {mesh: {scale: 1.0}}
        section: {shape: circle, diameter: 0.004}
        material: {density: 1100.0, youngs_modulus: 11.0e6, poisson_ratio: 0.5}
        constraints: [{nodes: [0], fix: all}]
        modes: {count: 8}
        """, mesh, name="tree.yaml")


def test_symmetric_tree_branches_settle_as_clamped_rods(tmp_path):
    """A T hanging under gravity: by symmetry the trunk stays straight and the junction
    does not turn, so each branch settles like an 8-link rod clamped at the junction. In
    the full joint space (no modal truncation) against that straight rod, the same
    discrete model: 1e-6 of the branch (the settling left after 5 s); against the
    elastica: the 8-link discretization error (measured 1.9e-3 of the branch length;
    with 8 modes and the static shape instead of the joint space: 3e-6 more)."""
    graph, basis = _t_tree(tmp_path, trunk_nodes=3, branch_edges=8)
    chain = build_chain(graph, basis.fixed_dof)
    assert chain.edge_count == 2 + 16 + 1  # one virtual link at the junction
    scene = _scene("{gravity: [0, -9.8, 0]}", damping=4.0, duration=5.0)
    _, _, frames = _run(tmp_path, graph, basis, scene, joint_space=True)
    position = frames[-1].arrays["position"]
    junction = position[2]
    left, right = position[2 + 8] - junction, position[2 + 16] - junction
    np.testing.assert_allclose(right, left * [-1, 1, 1], atol=1e-9)  # mirror images
    np.testing.assert_allclose(position[:3, 0], 0.0, atol=1e-9)  # the trunk stays straight
    np.testing.assert_allclose(junction, [0, -0.05, 0], atol=1e-9)
    rod, rod_basis = _structure(tmp_path, ROD.replace("NODES", "9").replace(
        "end: [0.2, 0, 0]", "end: [0.1, 0, 0]"), name="branch.yaml")
    _, _, rod_frames = _run(tmp_path, rod, rod_basis, scene, joint_space=True)
    np.testing.assert_allclose(right, rod_frames[-1].arrays["position"][-1], atol=1e-7)
    exact = cantilever(0.1, EI, weight_per_length=WEIGHT * 9.8).tip
    assert np.linalg.norm(right[:2] - exact) < 1e-2 * 0.1


# -- layout and refusals ----------------------------------------------------------------------
def test_rodsim_run_writes_the_trajectory_layout(tmp_path, paper):
    from rodsim.cli import main
    from rodsim.storage.trajectory_file import read_trajectory

    structure = tmp_path / "rod.yaml"
    structure.write_text(textwrap.dedent(ROD.replace("NODES", "32")))
    graph_file, modes_file = tmp_path / "rod.graph.h5", tmp_path / "rod.modes.h5"
    assert main(["build", "--config", str(structure), "-o", str(graph_file)]) == 0
    assert main(["modes", str(graph_file), "--config", str(structure), "-o",
                 str(modes_file)]) == 0
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text(_scene("{gravity: [0, -9.8, 0]}", duration=1.0)
                        + "output: {every: 3, fields: [position, rotation, velocity]}\n")
    output = tmp_path / "traj.h5"
    assert main(["run", str(scenario), "--graph", str(graph_file), "--modes",
                 str(modes_file), "-o", str(output)]) == 0
    trajectory = read_trajectory(output)
    assert trajectory.attributes["method"] == "modal_chain"
    assert trajectory.attributes["mode_count"] == 9  # 4 bending pairs + gravity's shape
    assert trajectory.node_position.shape == trajectory.node_rotation.shape == (11, 32, 3)
    assert set(trajectory.energy) == {"kinetic", "strain", "gravity", "work"}
    np.testing.assert_allclose(trajectory.node_position[:, 0], 0.0, atol=1e-15)
    np.testing.assert_allclose(trajectory.node_rotation[:, 0], 0.0, atol=1e-15)
    # Node frames turn with the rod: the tip's local x along the last link, an inner
    # node's halfway between its two links (planar bending: the bisector).
    links = np.diff(trajectory.node_position[-1], axis=0)
    links /= np.linalg.norm(links, axis=1, keepdims=True)
    axes = exp_map(trajectory.node_rotation[-1]) @ [1.0, 0.0, 0.0]
    np.testing.assert_allclose(axes[-1], links[-1], atol=1e-12)
    bisector = links[:-1] + links[1:]
    np.testing.assert_allclose(axes[1:-1], bisector / np.linalg.norm(bisector, axis=1,
                                                                      keepdims=True),
                               atol=1e-12)


@pytest.mark.parametrize("change, message", [
    ("constraints: [{nodes: [0], fix: all}, {nodes: [7], fix: all}]", "closed loop"),
    ("constraints: [{nodes: [0], fix: position}]", "fix: all"),
    ("constraints: []", "no clamped node"),
])
def test_refuses_what_it_cannot_represent(tmp_path, change, message):
    text = ROD.replace("NODES", "8").replace("constraints: [{nodes: [0], fix: all}]", change)
    graph, basis = _structure(tmp_path, text)
    with pytest.raises(InputError, match=message) as error:
        build_chain(graph, basis.fixed_dof)
    assert "modal_warping" in str(error.value)


def test_refuses_a_loop_and_a_moving_support(tmp_path):
    mesh = tmp_path / "square.obj"
    mesh.write_text("v 0 0 0\nv 0.1 0 0\nv 0.1 0.1 0\nv 0 0.1 0\nl 1 2 3 4 1\n")
    graph, basis = _structure(tmp_path, """
        geometry: {mesh: {scale: 1.0}}
        section: {shape: circle, diameter: 0.004}
        material: {density: 1100.0, youngs_modulus: 11.0e6, poisson_ratio: 0.5}
        constraints: [{nodes: [0], fix: all}]
        """, mesh)
    with pytest.raises(InputError, match="closed loop"):
        build_chain(graph, basis.fixed_dof)
    rod, rod_basis = _structure(tmp_path, ROD.replace("NODES", "8"), name="rod.yaml")
    scenario = _scenario(tmp_path, _scene("{gravity: [0, -9.8, 0]}") + (
        "support: {rotation: {axis: [0, 1, 0], rate: 1.0}}\n"))
    with pytest.raises(InputError, match="moving supports"):
        ChainStepper(build_model(scenario, rod, rod_basis))


def test_interrupted_run_resumes_bit_for_bit(tmp_path):
    """The chain's step is a function of ``State`` alone (q, q_dot, q_ddot, work): a run
    stopped by SIGTERM and resumed with ``--resume`` equals the uninterrupted run."""
    import signal

    from test_robustness_common import assert_same_run, cli, make_rod
    from test_robustness_resume import signal_at_frame

    rod = make_rod(tmp_path)
    scenario = tmp_path / "chain.yaml"
    scenario.write_text(textwrap.dedent("""
        loads:
          gravity: [0, -9.8, 0]
          point: [{nodes: [11], force: [0, 0, 0.002], profile: {smooth_ramp: {duration: 0.3}}}]
        damping: {mass: 1.0}
        time: {dt: 0.0333333333333333, steps: 30}
        method: modal_chain
        output: {every: 3, fields: [position, rotation, velocity]}
        """))

    def run(output, *extra):
        return cli(["run", scenario, "--graph", rod[0], "--modes", rod[1], "-o", output, *extra])

    reference, output = tmp_path / "reference.h5", tmp_path / "out.h5"
    assert run(reference).code == 0
    with signal_at_frame([5]):
        assert run(output).code == 128 + signal.SIGTERM
    outcome = run(output, "--resume")
    assert outcome.code == 0 and "resumed at step" in outcome.out, outcome
    assert_same_run(reference, output)


def _copied(state):
    """``state`` as a checkpoint file gives it back: equal values, new arrays."""
    from dataclasses import replace

    return replace(state, q=state.q.copy(), q_dot=state.q_dot.copy(),
                   q_ddot=state.q_ddot.copy(),
                   solver_matrix=None if state.solver_matrix is None
                   else state.solver_matrix.copy())


BLOCK_CASES = {
    "gravity": "{gravity: [0, -9.8, 0]}",
    # Two updates a step at most: some steps do not converge and are split in halves.
    "sudden tip load, split steps": "{point: [{nodes: [31], force: [0, -0.02, 0.004]}]}",
    "ramped tip load (step by step)": ("{point: [{nodes: [31], force: [0, -0.02, 0], profile: "
                                       "{smooth_ramp: {duration: 0.5}}}]}"),
}


@pytest.mark.parametrize("case", sorted(BLOCK_CASES))
def test_steps_in_blocks_repeat_the_steps_one_by_one(tmp_path, paper, case):
    """Steps computed ahead in blocks (``chain_steps``) hand out the states, positions and
    solver statistics of ``chain_step`` called once per step, bit for bit: stepped by hand
    (q, q_dot, q_ddot, the Newton matrix, work every step), through ``simulate`` (every
    frame), and resumed mid-block from a copied checkpoint, by a fresh stepper and by the
    same one (a state it did not hand out starts a block of its own)."""
    from rodsim.simulate import Checkpoint

    graph, basis = paper
    extra = "solver: {iterations: 2}\n" if "split" in case else ""
    scenario = _scenario(tmp_path, _scene(BLOCK_CASES[case], duration=2.0, extra=extra))
    model = build_model(scenario, graph, basis)

    def stepper(block_steps):
        made = ChainStepper(model)
        made.block_steps = block_steps
        return made

    reference, blocked = stepper(1), stepper(32)
    start = reference.initial_state(initial_velocity(scenario, graph))
    one, other = start, start
    for _ in range(45):
        one, other = reference.step(one), blocked.step(other)
        for name in ("q", "q_dot", "q_ddot", "solver_matrix"):
            a, b = getattr(one, name), getattr(other, name)
            assert (a is None) == (b is None) and (a is None or np.array_equal(a, b)), name
        assert one.work == other.work and one.time == other.time
        assert np.array_equal(reference.positions(one), blocked.positions(other))
    for name in ("iteration_count", "unconverged_steps", "matrix_count"):
        assert getattr(reference, name) == getattr(blocked, name), name
    if "split" in case:
        assert reference.unconverged_steps > 0  # the split path ran
    steps = scenario.time.steps

    def run(made, resume_from=None, stop_at=None):
        frames, stops = [], []
        result = simulate(made, start, steps=steps, every=1, fields=("position",),
                          sink=frames.append, resume_from=resume_from,
                          on_checkpoint=stops.append,
                          stop_requested=(lambda: len(frames) > stop_at) if stop_at else None)
        return result, frames, stops

    def same(first, second):
        assert len(first[1]) == len(second[1])
        for a, b in zip(first[1], second[1], strict=True):
            assert np.array_equal(a.arrays["position"], b.arrays["position"])
        assert np.array_equal(first[0].state.q, second[0].state.q)
        assert first[0].iterations_per_step == second[0].iterations_per_step
        assert first[0].unconverged_steps == second[0].unconverged_steps

    expected = run(stepper(1))
    same(expected, run(stepper(32)))
    stopped = run(blocked := stepper(32), stop_at=23)  # frames 0-23: step 23, mid-block
    assert stopped[0].interrupted and stopped[2][-1].step == 23
    mark = stopped[2][-1]
    for resumer in (stepper(32), blocked):
        resumed = run(resumer, resume_from=Checkpoint(
            step=mark.step, state=_copied(mark.state), start_energy=mark.start_energy,
            unconverged_steps=mark.unconverged_steps, iteration_count=mark.iteration_count))
        same((expected[0], expected[1][mark.step + 1:]), resumed)


@pytest.mark.parametrize("loads", [
    "{gravity: [0, -9.8, 0]}",  # steady: blocks of steps, outputs computed in them
    "{point: [{nodes: [11], force: [0, -0.004, 0.001], frame: node, "
    "profile: {smooth_ramp: {duration: 0.2}}}]}"])  # one compiled call a step
def test_interpreted_and_ahead_kernels_give_the_compiled_result_bit_for_bit(
        tmp_path, loads, ahead_cache, monkeypatch):
    """A cold cache's run steps with the kernels' interpreted twins, a warm one with the
    ahead-of-time module (``chain.kernels``): the same states, positions, rotations and
    energies as numba's compiled kernels, bit for bit, so that the first run on a machine
    and the later ones agree exactly."""
    graph, basis = _structure(tmp_path, ROD.replace("NODES", "12"))
    text = _scene(loads, duration=0.5, extra="initial: {velocity: [{velocity: [0, 0, 0.02]}]}\n")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(ahead_cache))  # where ahead.load looks
    runs = {}
    for kernels in ("numba", "python", "ahead"):
        stepper, result, frames = _run(tmp_path, graph, basis, text, kernels=kernels,
                                       fields=("position", "rotation", "velocity"),
                                       keep_last=False)
        assert stepper.kernels == kernels
        runs[kernels] = result, frames
    compiled_result, compiled_frames = runs.pop("numba")
    for other_result, other_frames in runs.values():
        assert np.array_equal(compiled_result.state.q, other_result.state.q)
        for first, second in zip(compiled_frames, other_frames, strict=True):
            for name, values in first.arrays.items():
                assert np.array_equal(values, second.arrays[name]), name
            assert first.energy == second.energy
