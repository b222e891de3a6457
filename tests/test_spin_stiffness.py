"""The support's first-order stiffness (rodsim.scene.spin_stiffness): the modal methods'
projection, made element by element without assembling, equals the projection of the
assembled sparse matrices ``linear_full`` uses, on a rod slanted in space (element frames
off the axes) with a pivot away from the clamp."""

from __future__ import annotations

import textwrap

import numpy as np

from rodsim.config import load_structure
from rodsim.fem.assembly import assemble
from rodsim.geometry.build import build_graph
from rodsim.modal.modes import compute_modes
from rodsim.scene.spin_stiffness import full_spin_stiffness, spin_stiffness
from rodsim.scene.supports import inertial_patterns

ROD = """
geometry: {line: {start: [0, 0, 0], end: [0.1, 0.12, -0.07], nodes: 24}}
section: {shape: rectangle, width: 0.004, height: 0.002}
material: {density: 1100.0, youngs_modulus: 11.0e6, poisson_ratio: 0.5}
constraints: [{nodes: [0], fix: all}]
modes: {count: 6}
"""


def test_the_modal_projection_equals_the_assembled_one(tmp_path):
    path = tmp_path / "rod.yaml"
    path.write_text(textwrap.dedent(ROD))
    config = load_structure(path)
    graph, _ = build_graph(config, None)
    basis, _ = compute_modes(graph, config.modes)
    _, mass = assemble(graph)
    patterns = inertial_patterns(mass, graph.node_position, np.array([0.02, -0.01, 0.03]))
    fixed = basis.fixed_dof
    modal = spin_stiffness(graph, np.asarray(mass @ basis.matrix), patterns, basis.matrix, fixed)
    assembled = np.stack([basis.matrix.T @ (matrix @ basis.matrix)
                          for matrix in full_spin_stiffness(graph, mass, patterns, fixed)])
    scale = np.abs(assembled).max()
    assert scale > 0 and np.abs(modal).max() > 0.1 * scale
    np.testing.assert_allclose(modal, assembled, rtol=0, atol=1e-12 * scale)
