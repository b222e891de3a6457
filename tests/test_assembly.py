"""Vectorized assembly against a slow per-element loop, rigid modes, mass, fixed DOFs."""

from __future__ import annotations

import numpy as np
import pytest

from rodsim.config.structure import MaterialConfig, SectionConfig
from rodsim.errors import InputError
from rodsim.fem.assembly import assemble, fixed_dof_mask
from rodsim.fem.elements import frame_element_matrices
from rodsim.fem.sections import section_properties
from rodsim.geometry.graph import Constraint, RodGraph

MATERIAL = MaterialConfig(density=1100.0, youngs_modulus=11.0e6, shear_modulus=3.7e6)
SECTION = SectionConfig("rectangle", {"width": 0.004, "height": 0.002})


def random_frames(position: np.ndarray, edge_nodes: np.ndarray, seed: int = 0) -> np.ndarray:
    """(E, 3, 3) frames with x along each edge and y, z turned by a random angle about x."""
    rng = np.random.default_rng(seed)
    x = position[edge_nodes[:, 1]] - position[edge_nodes[:, 0]]
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    helper = np.where(np.abs(x[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    y = np.cross(x, helper)
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    z = np.cross(x, y)
    angle = rng.uniform(0, 2 * np.pi, size=(len(x), 1))
    y, z = np.cos(angle) * y + np.sin(angle) * z, -np.sin(angle) * y + np.cos(angle) * z
    return np.stack([x, y, z], axis=1)


def random_graph(node_count=12, edge_count=25, seed=0, **kwargs) -> RodGraph:
    rng = np.random.default_rng(seed)
    position = rng.uniform(-0.05, 0.05, size=(node_count, 3))
    first = rng.integers(0, node_count, edge_count)
    second = (first + rng.integers(1, node_count, edge_count)) % node_count
    edge_nodes = np.stack([first, second], axis=1)
    edge_nodes[-1] = edge_nodes[0][::-1]  # a repeated pair, reversed: its blocks must add up
    return RodGraph(position, edge_nodes, random_frames(position, edge_nodes, seed), SECTION,
                    MATERIAL, **kwargs)


def slow_assembly(graph: RodGraph) -> tuple[np.ndarray, np.ndarray]:
    """The obvious dense reference: T^T A T per element, added entry by entry."""
    size = 6 * graph.node_count
    stiffness, mass = np.zeros((size, size)), np.zeros((size, size))
    local_k, local_m = frame_element_matrices(graph.edge_length, section_properties(graph.section),
                                              graph.material)
    for edge, (first, second) in enumerate(graph.edge_nodes):
        rotation = np.kron(np.eye(4), graph.edge_frame[edge])  # u_local = T u_world
        dofs = np.concatenate([6 * first + np.arange(6), 6 * second + np.arange(6)])
        for local, total in ((local_k[edge], stiffness), (local_m[edge], mass)):
            world = rotation.T @ local @ rotation
            for row in range(12):
                for col in range(12):
                    total[dofs[row], dofs[col]] += world[row, col]
    return stiffness, mass


def rigid_motions(position: np.ndarray) -> np.ndarray:
    """(6, 6N) translations and infinitesimal rotations about the origin."""
    motions = []
    for axis in np.eye(3):
        motions.append(np.hstack([np.tile(axis, (len(position), 1)),
                                  np.zeros((len(position), 3))]).reshape(-1))
    for axis in np.eye(3):
        motions.append(np.hstack([np.cross(axis, position),
                                  np.tile(axis, (len(position), 1))]).reshape(-1))
    return np.array(motions)


def test_vectorized_assembly_equals_slow_loop():
    graph = random_graph()
    stiffness, mass = assemble(graph)
    reference_k, reference_m = slow_assembly(graph)
    assert stiffness.shape == mass.shape == (6 * graph.node_count,) * 2
    assert stiffness.dtype == mass.dtype == np.float64
    # Same products summed in another order: rounding of 1e-15 of the largest entry.
    np.testing.assert_allclose(stiffness.toarray(), reference_k, rtol=0,
                               atol=1e-13 * np.abs(reference_k).max())
    np.testing.assert_allclose(mass.toarray(), reference_m, rtol=0,
                               atol=1e-13 * np.abs(reference_m).max())
    assert (stiffness != stiffness.T).nnz == 0 and (mass != mass.T).nnz == 0
    stiffness.check_format(full_check=True)
    assert stiffness.has_sorted_indices


def test_chunked_assembly_matches_across_chunk_boundaries(monkeypatch):
    import rodsim.fem.assembly as assembly

    graph = random_graph(node_count=60, edge_count=150, seed=3)
    whole_k, whole_m = assemble(graph)
    monkeypatch.setattr(assembly, "_CHUNK_CONTRIBUTIONS", 7)
    small_k, small_m = assemble(graph)
    assert abs(whole_k - small_k).max() == 0 and abs(whole_m - small_m).max() == 0


def test_node_without_edges_has_empty_rows():
    graph = random_graph()
    position = np.vstack([graph.node_position, [[1.0, 1.0, 1.0]]])
    lonely = RodGraph(position, graph.edge_nodes, graph.edge_frame, SECTION, MATERIAL)
    stiffness, mass = assemble(lonely)
    assert stiffness[-6:].nnz == 0 and mass[-6:].nnz == 0
    assert abs(stiffness[:-6, :-6] - assemble(graph)[0]).max() == 0


def test_rigid_motions_are_in_the_null_space_and_mass_is_total():
    graph = random_graph(node_count=30, edge_count=70, seed=1)
    stiffness, mass = assemble(graph)
    scale = abs(stiffness).max()
    for motion in rigid_motions(graph.node_position):
        assert np.linalg.norm(stiffness @ motion) < 1e-11 * scale * np.linalg.norm(motion)
    props = section_properties(SECTION)
    total = MATERIAL.density * props.area * graph.edge_length.sum()
    for motion in rigid_motions(graph.node_position)[:3]:
        assert motion @ (mass @ motion) == pytest.approx(total, rel=1e-12)


def test_fixed_dof_mask():
    graph = random_graph(node_sets={"a": np.array([0, 2]), "b": np.array([2, 5]),
                                    "c": np.array([7])},
                         constraints=(Constraint("a", "position"), Constraint("b", "rotation"),
                                      Constraint("c", "all")))
    fixed = fixed_dof_mask(graph)
    assert fixed.shape == (graph.node_count, 6) and fixed.dtype == bool
    expected = np.zeros_like(fixed)
    expected[0, :3] = True
    expected[2, :] = True
    expected[5, 3:] = True
    expected[7, :] = True
    np.testing.assert_array_equal(fixed, expected)


def test_fixed_dof_mask_rejects_unknown_node_set():
    graph = random_graph(constraints=(Constraint("missing", "all"),))
    with pytest.raises(InputError, match="missing.*rodsim build"):
        fixed_dof_mask(graph)


def test_zero_length_edge_is_an_input_error():
    graph = random_graph()
    edge_nodes = graph.edge_nodes.copy()
    position = graph.node_position.copy()
    position[edge_nodes[3, 1]] = position[edge_nodes[3, 0]]
    bad = RodGraph(position, edge_nodes, graph.edge_frame, SECTION, MATERIAL)
    with pytest.raises(InputError, match="zero length"):
        assemble(bad)


def test_strain_operator_is_the_stiffness_square_root():
    # K = G^T G on a random 3-D graph with rectangular sections (I_y != I_z) and arbitrary
    # frames: the refinement of ill-conditioned modes relies on it.
    from rodsim.config.structure import MaterialConfig, SectionConfig
    from rodsim.fem.assembly import assemble, strain_operator
    from rodsim.geometry.graph import RodGraph

    rng = np.random.default_rng(1)
    position = rng.standard_normal((30, 3)) * 0.05
    edges = np.array([[i, j] for i in range(30) for j in range(i + 1, 30) if rng.random() < 0.1])
    frames = []
    for first, second in edges:
        x = position[second] - position[first]
        x /= np.linalg.norm(x)
        t = rng.standard_normal(3)
        y = t - (t @ x) * x
        y /= np.linalg.norm(y)
        frames.append([x, y, np.cross(x, y)])
    graph = RodGraph(position, edges, np.array(frames),
                     SectionConfig("rectangle", {"width": 0.004, "height": 0.002}),
                     MaterialConfig(density=1100.0, youngs_modulus=11.0e6,
                                    shear_modulus=11.0e6 / 3))
    stiffness, _ = assemble(graph)
    strain = strain_operator(graph)
    assert strain.shape == (6 * len(edges), 6 * 30)
    assert abs(strain.T @ strain - stiffness).max() < 1e-14 * abs(stiffness).max()
