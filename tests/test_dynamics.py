"""Dynamics against analytic references: beam theory, energy balance, rigid motion, the
elastica, dt convergence of the settled state, and frame-change equivalences."""

import textwrap

import numpy as np
import pytest
import scipy.linalg

from rodsim.commands.run import build_model
from rodsim.config import load_scenario, load_structure
from rodsim.fem.assembly import assemble, fixed_dof_mask
from rodsim.geometry.build import build_graph
from rodsim.methods.registry import make_stepper
from rodsim.methods.warping.stepper import WarpingStepper
from rodsim.modal.basis import ModalBasis
from rodsim.rotations import exp_map, left_jacobian
from rodsim.scene.loads import initial_velocity
from rodsim.scene.supports import KeyframeMotion
from rodsim.simulate import simulate

PAPER_ROD = """
geometry: {line: {start: [0, 0, 0], end: [0.2, 0, 0], nodes: 32}}
section: {shape: circle, diameter: 0.004}
material: {density: 1100.0, youngs_modulus: 11.0e6, poisson_ratio: 0.5}
constraints: [{nodes: [0], fix: all}]
"""
EI_PAPER = 11.0e6 * np.pi * 0.002**4 / 4  # N m^2
L_PAPER = 0.2


def _dense_modes(graph, count):
    """Reference modes: dense generalized eigh on the free DOFs (small graphs only)."""
    stiffness, mass = assemble(graph)
    fixed = fixed_dof_mask(graph)
    free = ~fixed.ravel()
    k = stiffness.toarray()[np.ix_(free, free)]
    m = mass.toarray()[np.ix_(free, free)]
    values, vectors = scipy.linalg.eigh(k, m, subset_by_index=[0, count - 1])
    shape = np.zeros((count, free.size))
    shape[:, free] = vectors.T
    return ModalBasis(eigenvalue=values, shape=shape.reshape(count, -1, 6), fixed_dof=fixed,
                      residual=np.zeros(count), graph_digest=graph.digest())


def _structure(tmp_path, text, name="structure.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    graph, _ = build_graph(load_structure(path), None)
    return graph


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    graph = _structure(tmp_path_factory.mktemp("paper"), PAPER_ROD)
    return graph, _dense_modes(graph, 8)


def _run(tmp_path, graph, basis, text, *, fields=("position", "velocity"), every=None, kernels=None,
         name="scenario.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    scenario = load_scenario(path)
    stepper = make_stepper(scenario.method, build_model(scenario, graph, basis),
                           kernels=kernels)
    state = stepper.initial_state(initial_velocity(scenario, graph))
    frames = []
    result = simulate(stepper, state, steps=scenario.time.steps,
                      every=every or scenario.output.every, fields=fields,
                      sink=frames.append)
    return stepper, result, frames


def _scene(method, loads, *, dt="0.0333333333333333", duration=10.0, damping=2.0, extra=""):
    return (f"loads: {loads}\ndamping: {{mass: {damping}}}\n"
            f"time: {{dt: {dt}, duration: {duration}}}\nmethod: {method}\n{extra}")


# -- energy -----------------------------------------------------------------------------------
def test_linear_modal_conserves_energy_over_10000_steps(tmp_path, paper):
    graph, basis = paper
    text = _scene("linear_modal", "{gravity: [0, -9.8, 0]}", duration=10000 / 30, damping=0.0,
                  extra="initial: {velocity: [{velocity: [0, 0.3, 0.1]}]}")
    stepper, result, frames = _run(tmp_path, graph, basis, text, every=10000)
    first, last = frames[0].energy, frames[-1].energy
    total = [e["kinetic"] + e["strain"] - e["work"] for e in (first, last)]
    scale = max(e["kinetic"] + e["strain"] for e in (first, last))
    # Exact propagator: only the compounded rounding of the map, ~1e-14 per step.
    assert abs(total[1] - total[0]) <= 1e-9 * scale
    # For the linear model gravity's potential is exactly minus its work.
    assert abs(last["gravity"] + last["work"]) <= 1e-9 * scale
    assert result.steps == 10000 and len(frames) == 2


@pytest.mark.parametrize("method", ["modal_warping", "modal_warping_explicit"])
def test_warping_balances_modal_energy_with_the_work(tmp_path, paper, method):
    """Each step is exact for the force it holds: kinetic + strain - work is conserved."""
    graph, basis = paper
    text = _scene(method, "{gravity: [0, -9.8, 0]}", duration=3.0, damping=0.0)
    _, _, frames = _run(tmp_path, graph, basis, text, every=1)
    energies = np.array([[f.energy["kinetic"], f.energy["strain"], f.energy["work"]]
                         for f in frames])
    balance = energies[:, 0] + energies[:, 1] - energies[:, 2]
    assert np.max(np.abs(balance)) <= 1e-10 * np.max(energies[:, :2].sum(axis=1))


# -- small loads: beam theory -----------------------------------------------------------------
@pytest.mark.parametrize("method", ["modal_warping", "linear_modal", "linear_full",
                                    "modal_warping_edges"])
def test_steel_cantilever_settles_to_beam_theory(tmp_path, method):
    graph = _structure(tmp_path, """
        geometry: {line: {start: [0, 0, 0], end: [1.0, 0, 0], nodes: 21}}
        section: {shape: circle, diameter: 0.005}
        material: {density: 7850.0, youngs_modulus: 200.0e9, poisson_ratio: 0.3}
        constraints: [{nodes: [0], fix: all}]
        """)
    basis = _dense_modes(graph, 8)
    # Heavy mass damping (30/s, f1 = 3.5 Hz) settles the rod well within 3 s.
    _, _, frames = _run(tmp_path, graph, basis,
                        _scene(method, "{gravity: [0, -9.81, 0]}", duration=3.0, damping=30.0))
    area, inertia = np.pi * 0.0025**2, np.pi * 0.0025**4 / 4
    expected = 7850.0 * area * 9.81 / (8 * 200.0e9 * inertia)  # w L^4 / (8 E I), L = 1
    tip = frames[-1].arrays["position"][-1]
    # Hermite elements with consistent loads are nodally exact for a uniform load, 8 modes
    # hold > 99.9% of the static tip deflection, and at deflection/L = 3% the geometric
    # effects of modal warping are ~(3%)^2: 0.5% is the contract and covers all three.
    assert abs(-tip[1] - expected) <= 5e-3 * expected


# -- rigid motion -----------------------------------------------------------------------------
@pytest.mark.parametrize("method", ["modal_warping", "modal_warping_edges"])
def test_free_rod_turned_90_degrees_keeps_every_edge_length(tmp_path, method):
    graph = _structure(tmp_path, """
        geometry: {line: {start: [-0.1, 0, 0], end: [0.1, 0, 0], nodes: 21}}
        section: {shape: circle, diameter: 0.004}
        material: {density: 1100.0, youngs_modulus: 11.0e6, poisson_ratio: 0.5}
        """)
    basis = _dense_modes(graph, 8)  # 6 rigid modes and the 2 lowest bending modes
    spin = np.pi / 2  # rad/s: a quarter turn in 1 s
    text = _scene(method, "{}", duration=1.0, damping=0.0,
                  extra=f"initial: {{velocity: [{{angular_velocity: [0, 0, {spin}]}}]}}")
    _, _, frames = _run(tmp_path, graph, basis, text)
    rest = np.linalg.norm(np.diff(graph.node_position, axis=0), axis=1)
    final = frames[-1].arrays["position"]
    lengths = np.linalg.norm(np.diff(final, axis=0), axis=1)
    np.testing.assert_allclose(lengths, rest, rtol=1e-9)
    # and the rod now lies along y, turned about its centre. The dense solver's "zero"
    # eigenvalues are ~1e-7 1/s^2, not 0: q = q' sinh(sqrt(l) t) / sqrt(l) drifts by
    # l t^2 / 6 ~ 1e-8 relative, so the angle is checked to 1e-7 rad.
    np.testing.assert_allclose(final, graph.node_position[:, [1, 0, 2]] * [-1, 1, 1],
                               atol=1e-7 * 0.1)


# -- large loads at the paper's step ------------------------------------------------------------
def _tip_force(k):
    return f"{{point: [{{nodes: [31], force: [0, {-k * EI_PAPER / L_PAPER**2!r}, 0]}}]}}"


PAPER_CASES = {f"gravity_{g}": f"{{gravity: [0, -{g}, 0]}}" for g in (4.9, 9.8, 19.6)} | {
    f"tip_load_{k}": _tip_force(k) for k in (1, 2, 5, 10)}


@pytest.mark.parametrize("case", PAPER_CASES)
def test_paper_rod_settles_at_dt_1_30_where_dt_1_1000_does(tmp_path, paper, case):
    graph, basis = paper
    _, result, frames = _run(tmp_path, graph, basis,
                             _scene("modal_warping", PAPER_CASES[case]))
    _, _, fine = _run(tmp_path, graph, basis,
                      _scene("modal_warping", PAPER_CASES[case], dt=0.001), every=10000,
                      name="fine.yaml")
    tip_speed = np.linalg.norm(frames[-1].arrays["velocity"][-1])
    assert tip_speed < 1e-4
    difference = np.abs(frames[-1].arrays["position"] - fine[-1].arrays["position"]).max()
    assert difference < 1e-3 * L_PAPER
    assert result.unconverged_steps <= 5


def test_explicit_force_rotation_falls_into_a_limit_cycle(tmp_path, paper):
    """The straightforward method at 19.6 m/s^2 keeps swinging: the last 2 s of tip motion
    span more than a quarter of the rod (the implicit one: under a micrometre)."""
    graph, basis = paper
    spans = {}
    for method in ("modal_warping_explicit", "modal_warping"):
        _, _, frames = _run(tmp_path, graph, basis,
                            _scene(method, PAPER_CASES["gravity_19.6"]))
        tips = np.array([f.arrays["position"][-1] for f in frames[-60:]])
        spans[method] = np.ptp(tips, axis=0).max()
    assert spans["modal_warping_explicit"] > 0.25 * L_PAPER
    assert spans["modal_warping"] < 1e-6


def test_modal_warping_tip_is_closer_to_the_elastica_than_linear_modal(tmp_path, paper):
    from rodsim.reference.elastica import cantilever

    graph, basis = paper
    weight = 1100.0 * np.pi * 0.002**2 * 9.8
    exact = cantilever(L_PAPER, EI_PAPER, weight_per_length=weight).tip
    np.testing.assert_allclose(exact, [0.14607, -0.12697], atol=1e-5)  # the value
    errors = {}
    for method in ("modal_warping", "modal_warping_edges", "linear_modal"):
        _, _, frames = _run(tmp_path, graph, basis,
                            _scene(method, PAPER_CASES["gravity_9.8"]))
        errors[method] = np.linalg.norm(frames[-1].arrays["position"][-1, :2] - exact)
    assert errors["modal_warping"] < errors["linear_modal"]
    assert errors["modal_warping_edges"] < errors["modal_warping"]


def test_edges_reconstruction_bends_a_rod_into_the_arc_of_a_tip_moment(tmp_path, paper):
    """A tip moment M bends the cantilever into a circle of radius E I / M; a quarter circle
    here. The stitched rod is the inscribed polygon: its length is exact and its tip within
    1% of L (the closed-form warp is 14% off)."""
    graph, basis = paper
    moment = np.pi / 2 * EI_PAPER / L_PAPER
    loads = f"{{point: [{{nodes: [31], torque: [0, 0, {moment!r}]}}]}}"
    _, _, frames = _run(tmp_path, graph, basis, _scene("modal_warping_edges", loads))
    radius = L_PAPER / (np.pi / 2)
    final = frames[-1].arrays["position"]
    assert np.linalg.norm(final[-1, :2] - [radius, radius]) < 0.01 * L_PAPER
    # Each chord keeps its rest length up to the strain left after removing the mean
    # rotation, second order in the element's bend (0.05 rad): measured 7e-8.
    np.testing.assert_allclose(np.linalg.norm(np.diff(final, axis=0), axis=1).sum(), L_PAPER,
                               rtol=1e-6)


# -- moving supports --------------------------------------------------------------------------
def test_accelerating_support_equals_gravity_in_its_frame(tmp_path, paper):
    """A support accelerating at a along +y during a ramp is, in its frame, gravity -a:
    world positions are the gravity run's positions plus the support's displacement."""
    graph, basis = paper
    ramp = "{ramp: {start: 0.0, duration: 2.0}}"
    support = f"support: {{translation: {{velocity: [0, 2.0, 0], profile: {ramp}}}}}"
    _, _, moving = _run(tmp_path, graph, basis,
                        _scene("modal_warping", "{}", duration=1.0, extra=support),
                        name="moving.yaml")
    _, _, still = _run(tmp_path, graph, basis,
                       _scene("modal_warping", "{gravity: [0, -1.0, 0]}", duration=1.0),
                       name="still.yaml")
    for a, b in zip(moving, still, strict=True):
        offset = np.array([0.0, 2.0 * a.time**2 / 4.0, 0.0])  # integral of 2 t / 2
        np.testing.assert_allclose(a.arrays["position"], b.arrays["position"] + offset,
                                   atol=1e-12)


def test_spinning_support_carries_a_stiff_rod_round(tmp_path):
    """A steel rod clamped on a support spinning at constant rate about z, given the
    support's rigid velocity at t = 0 (world axes, as ``initial.velocity`` is), stays straight
    (the centrifugal load only stretches it, by rho omega^2 L^2 / E ~ 1e-8): its tip is
    the rest tip turned by omega t."""
    graph = _structure(tmp_path, """
        geometry: {line: {start: [0, 0, 0], end: [0.2, 0, 0], nodes: 11}}
        section: {shape: circle, diameter: 0.005}
        material: {density: 7850.0, youngs_modulus: 200.0e9, poisson_ratio: 0.3}
        constraints: [{nodes: [0], fix: all}]
        """)
    basis = _dense_modes(graph, 8)
    # initial.velocity is the world's: the rod starts spinning with its support
    support = ("support: {rotation: {axis: [0, 0, 1], rate: 2.0, center: [0, 0, 0]}}\n"
               "initial: {velocity: [{angular_velocity: [0, 0, 2.0], center: [0, 0, 0]}]}")
    _, _, frames = _run(tmp_path, graph, basis,
                        _scene("modal_warping", "{}", duration=1.0, extra=support))
    for frame in frames:
        angle = 2.0 * frame.time
        expected = 0.2 * np.array([np.cos(angle), np.sin(angle), 0.0])
        np.testing.assert_allclose(frame.arrays["position"][-1], expected, atol=1e-8)


def test_keyframe_motion_is_consistent_with_its_rotation():
    """omega from the spline equals the derivative of Q (Q' Q^T = [omega]x), central
    differences over 1e-6 s; the body rests at the first and last keyframe."""
    motion = KeyframeMotion(np.array([0.0, 1.0, 2.5]),
                            np.array([[0, 0, 0], [0.1, 0.2, 0], [0.0, 0.3, 0.1]]),
                            np.array([[0, 0, 0], [0.3, -0.2, 1.0], [0.5, 0.1, 2.0]]))
    for t in (0.3, 1.2, 2.0):
        h = 1e-6
        dq = (motion.state(t + h).rotation - motion.state(t - h).rotation) / (2 * h)
        omega_matrix = dq @ motion.state(t).rotation.T
        omega = np.array([omega_matrix[2, 1], omega_matrix[0, 2], omega_matrix[1, 0]])
        np.testing.assert_allclose(omega, motion.state(t).angular_velocity, atol=1e-7)
    for t in (0.0, 2.5):
        assert np.allclose(motion.state(t).angular_velocity, 0, atol=1e-12)
        assert np.allclose(motion.state(t).velocity, 0, atol=1e-12)
    # left Jacobian sanity: the rotation the spline ends at is the last keyframe's
    np.testing.assert_allclose(motion.state(2.5).rotation, exp_map(np.array([0.5, 0.1, 2.0])),
                               atol=1e-12)
    assert left_jacobian(np.zeros(3)).shape == (3, 3)


# -- loads ---------------------------------------------------------------------------------
def test_gravity_load_is_the_consistent_weight(tmp_path, paper):
    """Sum of nodal forces = total weight; end moments -+ q h^2 / 12 (Hermite consistent)."""
    from rodsim.config.scenario import GravityConfig, LoadsConfig
    from rodsim.scene.loads import build_loads

    graph, _ = paper
    _, mass = assemble(graph)
    path = tmp_path / "s.yaml"
    path.write_text(_scene("linear_modal", "{gravity: [0, -9.8, 0]}"))
    scenario = load_scenario(path)
    assert scenario.loads == LoadsConfig(gravity=GravityConfig((0.0, -9.8, 0.0)))
    load = build_loads(scenario, graph, mass).gravity_load
    q = 1100.0 * np.pi * 0.002**2 * 9.8  # N/m
    np.testing.assert_allclose(load[:, :3].sum(axis=0), [0, -q * L_PAPER, 0], rtol=1e-12)
    h = L_PAPER / 31
    np.testing.assert_allclose(load[[0, -1], 5], [-q * h**2 / 12, q * h**2 / 12], rtol=1e-9)
    np.testing.assert_allclose(load[1:-1, 5], 0.0, atol=1e-12 * q * h**2)


def test_follower_and_world_tip_loads_differ_only_when_the_tip_turns(tmp_path, paper):
    """A tip force following the node frame stays perpendicular to the tip: at equilibrium
    its world direction is the tip frame's -y. A world-fixed one stays -y."""
    graph, basis = paper
    force = -2 * EI_PAPER / L_PAPER**2
    stepper, result, _ = _run(tmp_path, graph, basis, _scene(
        "modal_warping", f"{{point: [{{nodes: [31], force: [0, {force!r}, 0], frame: node}}]}}"))
    tip_rotation = stepper.rotations(result.state)[-1]
    world_direction = exp_map(tip_rotation) @ np.array([0.0, -1.0, 0.0])
    assert abs(np.linalg.norm(tip_rotation)) > 0.5  # it turned
    assert world_direction[0] < -0.4  # so the follower force now points back along -x


@pytest.mark.parametrize("method", ["modal_warping", "modal_warping_explicit"])
def test_numpy_step_equals_the_compiled_step(tmp_path, paper, method):
    """The vectorized numpy step (small graphs, moving supports, no numba) takes the same
    steps as the compiled blocked kernels."""
    from rodsim.methods import compiled as compiled_module

    if not compiled_module.HAVE_NUMBA:
        pytest.skip("numba not installed")
    graph, basis = paper
    text = _scene(method, PAPER_CASES["tip_load_5"], duration=2.0)
    stepper, plain, _ = _run(tmp_path, graph, basis, text)
    assert stepper.kernels == "numpy"  # the paper rod is a small graph
    _, compiled, _ = _run(tmp_path, graph, basis, text, kernels="numba")
    # Both solve the same Newton problem to 1e-8 relative in the force, from the same
    # guesses; the amplitudes then agree far below that.
    np.testing.assert_allclose(plain.state.q, compiled.state.q, rtol=0,
                               atol=1e-9 * np.abs(compiled.state.q).max())


def _not_called(*args, **kwargs):
    raise AssertionError("the numpy step ran")


@pytest.mark.parametrize("method", ["modal_warping", "modal_warping_explicit"])
def test_numpy_step_equals_the_compiled_step_on_a_moving_support(tmp_path, paper, method):
    """On a support that swings and spins (Coriolis and spin stiffness couple the modes,
    the load maps are full m x m blocks) the compiled step takes the numpy step's steps."""
    from rodsim.methods import compiled as compiled_module

    if not compiled_module.HAVE_NUMBA:
        pytest.skip("numba not installed")
    graph, basis = paper
    support = ("support: {rotation: {axis: [0.3, 1.0, 0.2], rate: 6.0, "
               "profile: {sine: {frequency: 1.5, phase: 0.0}}}, "
               "translation: {velocity: [0.0, 0.0, 0.4], "
               "profile: {sine: {frequency: 1.0, phase: 0.0}}}}\n")
    text = _scene(method, "{gravity: [0, -9.8, 0]}", duration=2.0,
                  extra=support + "solver: {tolerance: 1.0e-12}\n")
    stepper, plain, _ = _run(tmp_path, graph, basis, text)
    assert stepper.kernels == "numpy" and stepper._maps(0.5) is not None
    with pytest.MonkeyPatch.context() as patch:  # every step must be the compiled one
        patch.setattr(WarpingStepper, "_step_numpy", _not_called)
        compiled_stepper, compiled, _ = _run(tmp_path, graph, basis, text, kernels="numba")
    assert compiled_stepper.unconverged_steps == stepper.unconverged_steps == 0
    scale = np.abs(compiled.state.q).max()
    assert scale > 1e-3  # the rod moved
    # The same Newton problem solved to 1e-12 relative in the force: the two differ by
    # that and by their sums' rounding (numpy's matrix products, the kernel's loops).
    np.testing.assert_allclose(plain.state.q, compiled.state.q, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(plain.state.work, compiled.state.work, rtol=1e-9)


def test_rotations_made_inside_the_compiled_step_are_psi_q(tmp_path, paper):
    """Stored every step, a frame's rotations come from the compiled step's last force
    evaluation (``WarpingStepper.plan_output``), not from a pass of their own: they equal
    the definition w = Psi q at the frame's amplitudes, frame by frame."""
    from rodsim.methods import compiled as compiled_module

    if not compiled_module.HAVE_NUMBA:
        pytest.skip("numba not installed")
    graph, basis = paper
    path = tmp_path / "scenario.yaml"
    path.write_text(_scene("modal_warping", "{gravity: [0, -19.6, 0]}", duration=1.0))
    scenario = load_scenario(path)
    stepper = make_stepper(scenario.method, build_model(scenario, graph, basis),
                           kernels="numba")
    states, frames = [], []
    step = stepper.step
    stepper.step = lambda state: states.append(step(state)) or states[-1]
    result = simulate(stepper, stepper.initial_state(initial_velocity(scenario, graph)),
                      steps=scenario.time.steps, fields=("position", "rotation"),
                      sink=frames.append)
    assert stepper._cached_rotations[0] is result.state.q  # the step made them
    psi = stepper._rotation_rows  # (3 N, m)
    largest = np.abs(frames[-1].arrays["rotation"]).max()
    assert largest > 0.3  # the rod turned far
    # simulate takes one step before its clock starts (loading the kernels): not a frame
    for state, frame in zip(states[1:], frames[1:], strict=True):
        np.testing.assert_allclose(frame.arrays["rotation"], (psi @ state.q).reshape(-1, 3),
                                   rtol=0, atol=1e-13 * largest)
