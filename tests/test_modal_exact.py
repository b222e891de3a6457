"""modal_exact (rodsim.methods.exact) against independent references: the paper rod's
settled state against the elastica, the rod clamped at both ends against its extensible
boundary-value solution and against nonlinear_full at the same dt, the closed square frame
against nonlinear_full, a free frame's rigid spin, the small-amplitude frequencies of the
linear modal model, and the refusals.

Runs go to rest with mass damping (4/s: the slowest mode's amplitude falls by e^-10 in 5
s) at dt = 1/30 s, the report's step."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_nonlinear_full_common import (
    PAPER_EI,
    PAPER_LINE_DENSITY,
    STEEL,
    loads_of,
    make_graph,
    rod,
    square_frame,
    stepper,
)

from rodsim.config.scenario import DampingConfig, SolverConfig
from rodsim.config.structure import ModesConfig
from rodsim.errors import InputError, SimulationError
from rodsim.fem.assembly import ElementMass
from rodsim.methods.base import Model
from rodsim.methods.exact.stepper import ExactStepper
from rodsim.methods.registry import make_stepper
from rodsim.modal.modes import compute_modes
from rodsim.reference.clamped_beam import clamped_beam
from rodsim.reference.elastica import cantilever
from rodsim.scene.loads import build_forcing

DT = 1.0 / 30.0
AXIAL = 11.0e6 * math.pi * 0.002**2  # E A of the 4 mm rubber rod, N


def _model(graph, loads, *, modes: int = 8, damping: float = 4.0, dt: float = DT,
           motion=None, spectral_radius: float = 0.5) -> Model:
    basis, _ = compute_modes(graph, ModesConfig(count=modes))
    inertial = np.zeros((15, graph.node_count, 6)) if motion is not None else None
    return Model(rest_position=graph.node_position, mass=ElementMass(graph), stiffness=None,
                 basis=basis, forcing=build_forcing(loads, motion=motion, inertial=inertial),
                 damping=DampingConfig(damping, 0.0), dt=dt,
                 solver=SolverConfig(spectral_radius=spectral_radius),
                 edge_nodes=graph.edge_nodes, graph=graph, loads=loads)


def _run(method_stepper, steps: int, velocity=None) -> np.ndarray:
    """(steps + 1, N, 3) positions from rest (or from node ``velocity`` (N, 6))."""
    velocity = np.zeros((method_stepper.rest.shape[0], 6)) if velocity is None else velocity
    state = method_stepper.initial_state(velocity)
    out = [method_stepper.positions(state)]
    for _ in range(steps):
        state = method_stepper.step(state)
        out.append(method_stepper.positions(state))
    return np.array(out)


def _errors(trajectory: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    """(settled, RMS over time) max node error over the reference's largest displacement."""
    largest = np.linalg.norm(reference - reference[0], axis=-1).max()
    error = np.linalg.norm(trajectory - reference, axis=-1).max(axis=1)
    return float(error[-1] / largest), float(np.sqrt(np.mean(error**2)) / largest)


def test_registered_under_its_name():
    graph = rod(8)
    assert isinstance(make_stepper("modal_exact", _model(graph, loads_of(graph))),
                      ExactStepper)


# -- independent references ---------------------------------------------------------------
TIP_FORCE = 10.0 * PAPER_EI / 0.2**2  # N: P L^2 / EI = 10
PAPER_CASES = {  # loads_of keywords, cantilever keywords
    "gravity_9.8": ({"gravity": (0.0, -9.8, 0.0)},
                    {"weight_per_length": PAPER_LINE_DENSITY * 9.8}),
    "gravity_19.6": ({"gravity": (0.0, -19.6, 0.0)},
                     {"weight_per_length": PAPER_LINE_DENSITY * 19.6}),
    "tip_load_10": ({"point": (([31], (0.0, -TIP_FORCE, 0.0), (0.0, 0.0, 0.0), "world"),)},
                    {"tip_force": (0.0, -TIP_FORCE)}),
}


@pytest.mark.parametrize("case", sorted(PAPER_CASES))
def test_paper_rod_settles_on_the_elastica(case):
    """The paper rod (32 nodes, 8 modes + the static shapes, 5 s to rest): settled tip
    within 1e-3 L of the inextensible elastica, no step split. The gap is the 31-element
    discretization (about 5e-4 of the deflection for the corotational elements, see
    test_chain) plus the reduction's; measured 9.5e-5, 1.6e-4 and 1.3e-4 L at 9.8, 19.6
    m/s^2 and the sudden tip load P L^2 / EI = 10 (k = 9; that load split 254 of 300
    steps before the Newton matrix took the map's change where needed). modal_warping
    misses by 5.6% at 9.8 and 11-17% under tip loads."""
    loads, reference = PAPER_CASES[case]
    graph = rod(32)
    exact = ExactStepper(_model(graph, loads_of(graph, **loads)))
    tip = _run(exact, 150)[-1, -1]
    assert np.linalg.norm(tip[:2] - cantilever(0.2, PAPER_EI, **reference).tip) < 1e-3 * 0.2
    assert abs(tip[2]) < 1e-9  # nothing pushes it out of its plane
    assert exact.split_steps == 0


def test_rod_clamped_at_both_ends_sags_as_the_extensible_elastica():
    """The paper rod (33 nodes) clamped at both ends at 98 m/s^2, the membrane regime
    (sag 5 times below linear beam theory's, where modal_warping is 360% off): settled
    midspan sag within 1% of the boundary-value solution (nonlinear_full is within 0.13%:
    the rest is the reduction's; measured 0.24%)."""
    nodes = 33
    graph = rod(nodes, fixed=(([0, nodes - 1], "all"),))
    exact = ExactStepper(_model(graph, loads_of(graph, gravity=(0.0, -98.0, 0.0))))
    sag = -_run(exact, 150)[-1, nodes // 2, 1]
    reference = clamped_beam(0.2, PAPER_EI, AXIAL, PAPER_LINE_DENSITY * 98.0).midspan_sag
    assert sag / reference - 1 == pytest.approx(0.0, abs=1e-2)


# -- against nonlinear_full at the same dt ---------------------------------------------------
def _against_full(graph, gravity, steps, damping=4.0):
    loads = loads_of(graph, gravity=gravity)
    exact = ExactStepper(_model(graph, loads, damping=damping))
    full = stepper(graph, loads, dt=DT, mass_damping=damping)
    return _errors(_run(exact, steps), _run(full, steps))


def test_closed_square_frame_follows_nonlinear_full():
    """A closed square of 0.2 m rubber rods (8 elements a side), one corner clamped, 2.45
    m/s^2 in its plane (its largest displacement about its side: far past linear), 5 s:
    settled max node error within 1% of the largest displacement and RMS over time within
    3% (the issue's bounds); measured 0.36% settled, 0.34% RMS (modal_warping: 8.8% and
    9.0% on the report's finer frame)."""
    graph = square_frame(side=0.2, per_side=8)
    settled, rms = _against_full(graph, (0.0, -2.45, 0.0), 150)
    assert settled < 1e-2
    assert rms < 3e-2


def test_rod_clamped_at_both_ends_follows_nonlinear_full():
    """The report's scene: the paper rod clamped at both ends at 9.8 m/s^2 (33 nodes,
    mass damping 2/s, 10 s): settled within 1% of the largest displacement, RMS within 3%;
    measured 0.011% settled, 2.5% RMS. The RMS is the sudden load's first swings (14% at 0.13 s,
    below 2% from 0.6 s on): the first bending mode (8.9 Hz) is far under-resolved at dt
    = 1/30 (omega h = 1.9), where the two models' numerical damping differs."""
    nodes = 33
    graph = rod(nodes, fixed=(([0, nodes - 1], "all"),))
    settled, rms = _against_full(graph, (0.0, -9.8, 0.0), 300, damping=2.0)
    assert settled < 1e-2
    assert rms < 3e-2


@pytest.mark.parametrize("fixed", [(([0, 32], "position"),),
                                   (([0], "all"), ([32], "rotation"))],
                         ids=["pinned_pinned", "clamped_and_rotation_fixed"])
def test_partial_fixes_follow_nonlinear_full(fixed):
    """The paper rod (33 nodes) pinned at both ends, or clamped at one and its other end's
    rotation held, 9.8 m/s^2, 5 s: a pinned node's position is held by the stitch, a held
    rotation by the basis (its modes do not turn it). Settled within 1% of the largest
    displacement; RMS over time within 5%, measured 0.021% / 4.0% and 0.001% / 0.21%.
    The pinned rod's RMS is its sudden load's first swings (23% at the first step, 0.52%
    RMS from 0.6 s on): nonlinear_full splits its first step (midspan 4.7 mm down after
    1/30 s, modal_exact's one step 3.5 mm) and the under-resolved first swings part (2.7%
    with an earlier Newton variant converging to the same tolerance)."""
    settled, rms = _against_full(rod(33, fixed=fixed), (0.0, -9.8, 0.0), 150)
    assert settled < 1e-2
    assert rms < 5e-2


# -- exact rigid motion and the linear limit -------------------------------------------------
def test_a_free_frame_spins_rigidly():
    """A free steel square frame (no constraint) spun at one turn per second about its
    normal through its centre, no load, no damping: a quarter and 0.9 of a turn later it
    has turned exactly as a rigid body (the centrifugal stretch, rho omega^2 L^2 / E ~
    1e-8, is the only deformation) about its unmoved centre: the rotation is one of the
    map's coordinates, exact at any angle below a whole turn (the rotation vector's
    singularity, where the run stops with a message); a linear modal model cannot turn a
    part at all. Measured: 8e-12 and 3e-11 of the side."""
    graph = square_frame(side=0.1, per_side=4, fixed=(), material=STEEL)
    exact = ExactStepper(_model(graph, loads_of(graph), damping=0.0))
    omega = 2.0 * math.pi
    centre = graph.node_position.mean(axis=0)
    velocity = np.zeros((graph.node_count, 6))
    velocity[:, :3] = np.cross([0.0, 0.0, omega], graph.node_position - centre)
    velocity[:, 5] = omega
    trajectory = _run(exact, 27, velocity)
    for step in (7, 27):  # a quarter turn and 0.9 of one
        angle = omega * step * DT
        turn = np.array([[math.cos(angle), -math.sin(angle), 0.0],
                         [math.sin(angle), math.cos(angle), 0.0], [0.0, 0.0, 1.0]])
        expected = (graph.node_position - centre) @ turn.T + centre
        assert np.abs(trajectory[step] - expected).max() < 1e-7 * 0.1


def test_small_amplitudes_have_the_linear_modal_frequencies():
    """At rest and unloaded, the reduced tangent (central differences of J^T r, the map
    and the exact forces) has the modes file's eigenvalues: the modes are in the basis,
    so the Ritz values include them exactly (measured relative gap 3.8e-9, the
    differences' error; the bound 1e-5 leaves room for their rounding)."""
    graph = square_frame(side=0.2, per_side=8)
    model = _model(graph, loads_of(graph))
    exact = ExactStepper(model)
    k = exact.mode_count
    factors = exact.full.loads.factors(0.0)
    step = 1e-6 * exact.q_scale

    def force(q):
        return exact._evaluate(factors, q, np.zeros(k), np.zeros(k))[2]

    tangent = np.array([(force(step * e) - force(-step * e)) / (2 * step)
                        for e in np.eye(k)]).T
    eigenvalue = np.sort(np.linalg.eigvals(0.5 * (tangent + tangent.T)).real)
    np.testing.assert_allclose(eigenvalue[:8], model.basis.eigenvalue, rtol=1e-5)


# -- refusals --------------------------------------------------------------------------------
def test_stops_with_a_message_at_a_whole_turn():
    """The same spin past 0.95 of a turn: a SimulationError naming the limit, not a
    silent divergence."""
    graph = square_frame(side=0.1, per_side=4, fixed=(), material=STEEL)
    exact = ExactStepper(_model(graph, loads_of(graph), damping=0.0))
    velocity = np.zeros((graph.node_count, 6))
    velocity[:, :3] = np.cross([0.0, 0.0, 2.0 * math.pi],
                               graph.node_position - graph.node_position.mean(axis=0))
    velocity[:, 5] = 2.0 * math.pi
    with pytest.raises(SimulationError, match="singularity at 2 pi"):
        _run(exact, 30, velocity)


def test_refuses_a_moving_support_before_the_start():
    graph = rod(8)
    with pytest.raises(InputError, match="^support: method modal_exact"):
        ExactStepper(_model(graph, loads_of(graph), motion=object()))



def test_refuses_a_graph_of_many_loops_before_the_start():
    """A 15 x 15 grid (225 loops) would need 675 loop coordinates: refused, naming the
    key, before any basis is built (cgal_dino has 7,807 loops)."""
    from rodsim.modal.basis import ModalBasis

    side = 16
    grid = np.stack(np.meshgrid(np.arange(side), np.arange(side), indexing="ij"), -1)
    position = np.concatenate([0.01 * grid.reshape(-1, 2), np.zeros((side * side, 1))], 1)
    index = np.arange(side * side).reshape(side, side)
    edges = np.concatenate([np.stack([index[:-1].ravel(), index[1:].ravel()], 1),
                            np.stack([index[:, :-1].ravel(), index[:, 1:].ravel()], 1)])
    graph = make_graph(position, edges, fixed=(([0], "all"),))
    fixed = np.zeros((graph.node_count, 6), dtype=bool)
    fixed[0] = True
    basis = ModalBasis(eigenvalue=np.ones(1), shape=np.zeros((1, graph.node_count, 6)),
                       fixed_dof=fixed, residual=np.zeros(1), graph_digest="")
    loads = loads_of(graph)
    model = Model(rest_position=position, mass=None, stiffness=None, basis=basis,
                  forcing=build_forcing(loads), damping=DampingConfig(), dt=DT,
                  graph=graph, loads=loads)
    with pytest.raises(InputError, match="^geometry: method modal_exact .* 225 "):
        ExactStepper(model)
