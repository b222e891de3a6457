"""Modal analysis against analytic rod frequencies, convergence rates, rigid modes, files, CLI."""

from __future__ import annotations

import math

import numpy as np
import pytest

import rodsim.modal.eigen as eigen
from rodsim.config.structure import MaterialConfig, ModesConfig, SectionConfig
from rodsim.errors import InputError
from rodsim.fem.sections import section_properties
from rodsim.geometry.graph import Constraint, RodGraph
from rodsim.modal.modes import compute_modes

RUBBER = MaterialConfig(density=1100.0, youngs_modulus=11.0e6, shear_modulus=11.0e6 / 3)
CIRCLE = SectionConfig("circle", {"diameter": 0.004})
LENGTH = 0.2
# Clamped-free Euler-Bernoulli beam: beta_n L.
BETA_L = np.array([1.875104069, 4.694091133, 7.854757438, 10.995540735])


def rod(element_count: int, *, section=CIRCLE, material=RUBBER, clamped=True) -> RodGraph:
    """A straight rod along +x, node 0 at the origin (clamped unless ``clamped=False``)."""
    x = np.linspace(0.0, LENGTH, element_count + 1)
    position = np.stack([x, np.zeros_like(x), np.zeros_like(x)], axis=1)
    edges = np.stack([np.arange(element_count), np.arange(1, element_count + 1)], axis=1)
    frames = np.tile(np.eye(3), (element_count, 1, 1))
    extra = {"node_sets": {"clamp": np.array([0])},
             "constraints": (Constraint("clamp", "all"),)} if clamped else {}
    return RodGraph(position, edges, frames, section, material, **extra)


def families(shape: np.ndarray) -> np.ndarray:
    """(K,) family of each mode of a rod along x: 0 bend-y, 1 bend-z, 2 axial, 3 torsion."""
    groups = ([1, 5], [2, 4], [0], [3])  # (u_y, psi_z), (u_z, psi_y), u_x, psi_x
    size = np.stack([np.abs(shape[:, :, g]).max(axis=(1, 2)) for g in groups], axis=1)
    return np.argmax(size, axis=1)


def analytic(section=CIRCLE, material=RUBBER) -> dict[str, np.ndarray | float]:
    props = section_properties(section)
    c_y = math.sqrt(material.youngs_modulus * props.second_moment_z /
                    (material.density * props.area))  # bending in x-y uses I_z
    c_z = math.sqrt(material.youngs_modulus * props.second_moment_y /
                    (material.density * props.area))
    scale = BETA_L**2 / (2 * math.pi * LENGTH**2)
    return {
        "bend_y": scale * c_y, "bend_z": scale * c_z,
        "torsion": math.sqrt(material.shear_modulus * props.torsion_constant /
                             (material.density * props.polar_moment)) / (4 * LENGTH),
        "axial": math.sqrt(material.youngs_modulus / material.density) / (4 * LENGTH),
    }


def by_family(basis) -> dict[str, np.ndarray]:
    kind = families(basis.shape)
    names = ("bend_y", "bend_z", "axial", "torsion")
    return {name: basis.frequency[kind == index] for index, name in enumerate(names)}


def test_clamped_rod_matches_euler_bernoulli_torsion_and_axial_within_0p1_percent():
    basis, report = compute_modes(rod(32), ModesConfig(count=14))
    found, exact = by_family(basis), analytic()
    for name in ("bend_y", "bend_z"):
        np.testing.assert_allclose(found[name][:4], exact[name], rtol=1e-3)
    assert found["torsion"][0] == pytest.approx(exact["torsion"], rel=1e-3)
    assert found["axial"][0] == pytest.approx(exact["axial"], rel=1e-3)
    assert np.all(np.diff(basis.frequency) >= 0)
    # Rounding floor for lambda_max / lambda_1 ~ 1e8 at 32 elements: ~1e-8.
    assert report.residual.max() < 1e-6
    assert report.expected_rigid_count == 0 and report.warnings == ()
    _assert_mass_normalized(basis, rod(32))


def _assert_mass_normalized(basis, graph):
    """Phi^T M Phi = I, checked on the assembled matrices."""
    from rodsim.fem.assembly import assemble

    _, mass = assemble(graph)
    gram = basis.matrix.T @ (mass @ basis.matrix)
    np.testing.assert_allclose(gram, np.eye(basis.mode_count), atol=1e-9)


def test_frequency_error_converges_at_h4_for_bending_and_h2_for_torsion():
    exact = analytic()
    errors = {"bend": [], "torsion": []}
    counts = (4, 8, 16)
    for count in counts:
        found = by_family(compute_modes(rod(count), ModesConfig(count=12))[0])
        errors["bend"].append(np.abs(found["bend_y"][:2] / exact["bend_y"][:2] - 1))
        errors["torsion"].append(abs(found["torsion"][0] / exact["torsion"] - 1))
    bend = np.log2(np.array(errors["bend"][:-1]) / np.array(errors["bend"][1:]))
    torsion = np.log2(np.array(errors["torsion"][:-1]) / np.array(errors["torsion"][1:]))
    # Hermite cubics with consistent mass: eigenvalue error O(h^4); linear twist: O(h^2).
    # Pre-asymptotic at 4 elements, so +-0.3 on the observed order.
    assert np.all(np.abs(bend - 4.0) < 0.3), bend
    assert np.all(np.abs(torsion - 2.0) < 0.1), torsion


def test_rectangle_two_to_one_has_bending_families_a_factor_two_apart():
    section = SectionConfig("rectangle", {"width": 0.006, "height": 0.003})
    found = by_family(compute_modes(rod(32, section=section), ModesConfig(count=10))[0])
    # Bending in x-y (width along y) uses I_z = h w^3 / 12, in x-z I_y = w h^3 / 12. The
    # FE matrices of the two planes are proportional, so only rounding separates the ratio
    # from 2: eps * lambda_max / lambda_1 ~ 1e-7 on the eigenvalue, half on the frequency.
    np.testing.assert_allclose(found["bend_y"][:3] / found["bend_z"][:3], 2.0, rtol=1e-6)
    np.testing.assert_allclose(found["bend_y"][:3], analytic(section)["bend_y"][:3], rtol=1e-3)


@pytest.mark.parametrize("section", [
    SectionConfig("square", {"side": 0.004}),
    SectionConfig("h_beam", {"width": 0.005, "height": 0.005, "flange_thickness": 0.001,
                             "web_thickness": 0.001}),
])
def test_torsion_of_non_circular_sections_uses_j_not_ip(section):
    props = section_properties(section)
    found = by_family(compute_modes(rod(32, section=section), ModesConfig(count=14))[0])
    exact = analytic(section)["torsion"]
    assert found["torsion"][0] == pytest.approx(exact, rel=1e-3)
    with_polar = math.sqrt(RUBBER.shear_modulus / RUBBER.density) / (4 * LENGTH)
    assert found["torsion"][0] / with_polar == pytest.approx(
        math.sqrt(props.torsion_constant / props.polar_moment), rel=1e-3)
    assert found["torsion"][0] < 0.95 * with_polar


def test_equal_area_square_rod_is_stiffer_by_the_papers_factor():
    circle = section_properties(CIRCLE)
    square = SectionConfig("square", {"side": math.sqrt(circle.area)})
    f_circle = compute_modes(rod(16), ModesConfig(count=1))[0].frequency[0]
    f_square = compute_modes(rod(16, section=square), ModesConfig(count=1))[0].frequency[0]
    # Same mass per length, I ratio pi / 3 = 1.047: frequency ratio sqrt(pi / 3); the FE
    # matrices are proportional, so only rounding (eps lambda_max / lambda_1 ~ 1e-9) differs.
    assert (f_square / f_circle) ** 2 == pytest.approx(math.pi / 3, rel=1e-7)


def test_free_rod_has_exactly_six_zero_modes_kept_or_dropped():
    graph = rod(40, clamped=False)
    basis, report = compute_modes(graph, ModesConfig(count=10, rigid="keep"))
    elastic = basis.eigenvalue[6]
    assert np.sum(np.abs(basis.eigenvalue) < 1e-8 * elastic) == 6
    assert basis.rigid_mode_count == 6 and report.expected_rigid_count == 6
    assert report.zero_mode_count == 6 and report.mechanism_count == 0
    assert report.warnings == ()
    dropped, dropped_report = compute_modes(graph, ModesConfig(count=4, rigid="drop"))
    assert dropped.mode_count == 4 and dropped.rigid_mode_count == 0
    assert dropped_report.dropped_count == 6
    np.testing.assert_allclose(dropped.eigenvalue, basis.eigenvalue[6:10], rtol=1e-9)
    # Free-free beam: beta L = 4.730041; the lowest pair is bending in y and z.
    c = math.sqrt(RUBBER.youngs_modulus * section_properties(CIRCLE).second_moment_y /
                  (RUBBER.density * section_properties(CIRCLE).area))
    free_free = 4.730040745**2 / (2 * math.pi * LENGTH**2) * c
    np.testing.assert_allclose(dropped.frequency[:2], free_free, rtol=1e-4)


def grid_frame(side: int, spacing: float = 0.02) -> RodGraph:
    """A free planar square grid of rods in z = 0, side x side nodes."""
    i, j = np.meshgrid(np.arange(side), np.arange(side), indexing="ij")
    position = np.stack([i.ravel() * spacing, j.ravel() * spacing, 0 * i.ravel()], axis=1)
    index = np.arange(side * side).reshape(side, side)
    edges = np.concatenate([np.stack([index[:-1].ravel(), index[1:].ravel()], axis=1),
                            np.stack([index[:, :-1].ravel(), index[:, 1:].ravel()], axis=1)])
    x = position[edges[:, 1]] - position[edges[:, 0]]
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    z = np.tile([0.0, 0.0, 1.0], (len(x), 1))
    frames = np.stack([x, np.cross(z, x), z], axis=1)
    return RodGraph(position, edges, frames, CIRCLE, RUBBER)


def test_lanczos_path_matches_dense_with_canonical_vectors(monkeypatch):
    graph = grid_frame(10)  # 600 DOFs: above DENSE_SIZE, so Lanczos on a Cholesky
    lanczos, report = compute_modes(graph, ModesConfig(count=12))
    assert report.backend in ("cholmod", "scipy") and report.operator_applications > 0
    monkeypatch.setattr(eigen, "DENSE_SIZE", 10_000)
    dense, dense_report = compute_modes(graph, ModesConfig(count=12))
    assert dense_report.backend == "dense"
    assert lanczos.rigid_mode_count == dense.rigid_mode_count == 6
    scale = lanczos.eigenvalue[6]
    np.testing.assert_allclose(lanczos.eigenvalue[6:], dense.eigenvalue[6:], rtol=1e-8)
    np.testing.assert_allclose(lanczos.eigenvalue[:6], 0.0, atol=1e-8 * scale)
    # Canonical bases: the same vectors from two different solvers, rigid cluster included
    # (eigenvector accuracy ~ sqrt of the eigenvalue accuracy near clusters: 1e-5).
    np.testing.assert_allclose(lanczos.shape, dense.shape, atol=1e-5 * np.abs(dense.shape).max())


def test_scipy_fallback_agrees_with_default_backend():
    graph = rod(80)  # 480 free DOFs: Lanczos path
    default = compute_modes(graph, ModesConfig(count=6))[0]
    fallback, report = compute_modes(graph, ModesConfig(count=6, solver="scipy"))
    assert report.backend == "scipy"
    # Two factorizations of a matrix with lambda_max / lambda_1 ~ 1e9 differ by rounding
    # of order eps * 1e9 ~ 1e-7 in the lowest eigenvalue.
    np.testing.assert_allclose(fallback.eigenvalue, default.eigenvalue, rtol=1e-7)
    np.testing.assert_allclose(fallback.shape, default.shape,
                               atol=1e-5 * np.abs(default.shape).max())


def test_results_are_deterministic():
    graph = grid_frame(10)
    first = compute_modes(graph, ModesConfig(count=8))[0]
    second = compute_modes(graph, ModesConfig(count=8))[0]
    assert np.array_equal(first.shape, second.shape)
    assert np.array_equal(first.eigenvalue, second.eigenvalue)


def test_a_count_that_cuts_a_degenerate_pair_keeps_the_canonical_vectors():
    graph = rod(80)  # circle: bending pairs are degenerate; Lanczos path
    seven = compute_modes(graph, ModesConfig(count=7))[0]
    eight = compute_modes(graph, ModesConfig(count=8))[0]
    np.testing.assert_allclose(seven.shape, eight.shape[:7],
                               atol=1e-6 * np.abs(eight.shape).max())
    # The canonical pair: the first in the x-y plane (u_y), the second in x-z (u_z).
    assert list(families(eight.shape)) == [0, 1] * 4


def test_mechanism_is_reported():
    # Without shear stiffness every element twists freely: 32 torsion mechanisms.
    floppy = MaterialConfig(density=1100.0, youngs_modulus=11.0e6, shear_modulus=0.0)
    basis, report = compute_modes(rod(32, material=floppy), ModesConfig(count=8))
    assert report.expected_rigid_count == 0
    assert report.mechanism_count == 8 and report.zero_mode_count == 8
    assert any("mechanism" in warning for warning in report.warnings)
    assert np.all(families(basis.shape) == 3)


def test_rod_of_10000_nodes_matches_euler_bernoulli_within_0p1_percent():
    # Elements of 20 um against a 4 mm section: lambda_max / lambda_1 ~ 3e17, past 1 / eps.
    # The assembled K alone gave a first frequency 32% off, residuals ~1 and every mode
    # flagged as a mechanism; refined with K = G^T G the modes are exact to ~1e-9. (Shear
    # and rotary inertia are not in the element, so beam theory is the model's limit.)
    basis, report = compute_modes(rod(9999), ModesConfig(count=6))
    found, exact = by_family(basis), analytic()
    for name in ("bend_y", "bend_z"):
        np.testing.assert_allclose(found[name][:3], exact[name][:3], rtol=1e-6)
    assert report.residual.max() < 1e-6
    assert report.zero_mode_count == 0 and report.warnings == ()
    _assert_mass_normalized(basis, rod(9999))


def test_free_rod_too_fine_for_double_precision_is_refused():
    # Free: its rigid modes need a shift far above lambda_1, so it cannot be refined.
    with pytest.raises(InputError, match=r"cannot be solved in double precision.*fix a node"
                                         r".*use fewer nodes \(elements of at least"):
        compute_modes(rod(4000, clamped=False), ModesConfig(count=8), source="fine.yaml")


def test_partial_constraints_leave_the_right_rigid_motions():
    graph = rod(20, clamped=False)
    cases = {"position": 3, "rotation": 3}  # one node: rotations, resp. translations stay
    for fix, rigid in cases.items():
        pinned = RodGraph(graph.node_position, graph.edge_nodes, graph.edge_frame, CIRCLE,
                          RUBBER, node_sets={"end": np.array([0])},
                          constraints=(Constraint("end", fix),))
        basis, report = compute_modes(pinned, ModesConfig(count=rigid + 2))
        assert report.expected_rigid_count == rigid == report.zero_mode_count
        assert basis.rigid_mode_count == rigid


def test_node_without_rods_is_an_input_error():
    graph = rod(4)
    position = np.vstack([graph.node_position, [[1.0, 0.0, 0.0]]])
    lonely = RodGraph(position, graph.edge_nodes, graph.edge_frame, CIRCLE, RUBBER,
                      node_sets=graph.node_sets, constraints=graph.constraints)
    with pytest.raises(InputError, match="node 5.*no rod"):
        compute_modes(lonely, ModesConfig())


def test_modes_file_round_trip_and_graph_check(tmp_path):
    from rodsim.storage.modes_file import read_modes, recorded_input_digest, write_modes

    graph = rod(8)
    basis, _ = compute_modes(graph, ModesConfig(count=4))
    path = tmp_path / "rod.modes.h5"
    write_modes(basis, path, inputs={"a": 1}, config_text="modes: {count: 4}\n")
    back = read_modes(path, graph=graph)
    assert np.array_equal(back.shape, basis.shape)
    assert np.array_equal(back.eigenvalue, basis.eigenvalue)
    assert np.array_equal(back.fixed_dof, basis.fixed_dof)
    assert back.graph_digest == graph.digest()
    assert recorded_input_digest(path) is not None
    other = rod(9)
    with pytest.raises(InputError, match="another graph.*rerun rodsim modes"):
        read_modes(path, graph=other)
    import h5py

    with h5py.File(path, "r") as h5:
        assert h5["mode/frequency"].shape == (4,)
        assert h5["mode/shape"].shape == (4, graph.node_count, 6)
        assert np.all(np.diff(h5["mode/frequency"][()]) >= 0)


LINE_CONFIG = """\
geometry:
  line: {start: [0, 0, 0], end: [0.2, 0, 0], nodes: 33}
section: {shape: circle, diameter: 0.004}
material: {density: 1100, youngs_modulus: 11.0e6, poisson_ratio: 0.5}
constraints:
  - {nodes: [0], fix: all}
modes: {count: 6}
"""


def test_cli_writes_caches_and_refuses_other_structures(tmp_path, capsys):
    from rodsim.cli import main
    from rodsim.storage.graph_file import read_graph
    from rodsim.storage.modes_file import read_modes

    config = tmp_path / "rod.yaml"
    config.write_text(LINE_CONFIG)
    graph_path, modes_path = tmp_path / "rod.graph.h5", tmp_path / "rod.modes.h5"
    assert main(["build", "--config", str(config), "-o", str(graph_path)]) == 0
    arguments = ["modes", str(graph_path), "--config", str(config), "-o", str(modes_path)]
    assert main(arguments) == 0
    first = capsys.readouterr().out
    assert "6 modes" in first and "residual" in first and "factorization" in first
    basis = read_modes(modes_path, graph=read_graph(graph_path))
    assert basis.frequency[0] == pytest.approx(analytic()["bend_y"][0], rel=1e-3)

    stamp = modes_path.stat().st_mtime_ns
    assert main(arguments) == 0
    assert "up to date" in capsys.readouterr().out
    assert np.array_equal(read_modes(modes_path).shape, basis.shape)
    assert modes_path.stat().st_mtime_ns >= stamp
    assert main([*arguments, "--force"]) == 0
    assert "up to date" not in capsys.readouterr().out

    # A changed mode count is a different cache key: recomputed.
    config.write_text(LINE_CONFIG.replace("count: 6", "count: 3"))
    assert main(arguments) == 0
    assert read_modes(modes_path).mode_count == 3
    # A changed structure (material) no longer matches the graph: refused with a fix.
    config.write_text(LINE_CONFIG.replace("11.0e6", "12.0e6"))
    assert main(arguments) == 2
    error = capsys.readouterr().err
    assert "another structure" in error and "rodsim build" in error
