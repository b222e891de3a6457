"""The moving support's body (``support.body``): tessellated once at rest, moved each frame.

A sphere is a latitude-longitude mesh in two tones of ``colours.body`` (alternate gores,
so that its turning shows), a box 24 vertices with flat faces, a mesh its own triangles
with smooth normals. Each frame the rest vertices are moved by the stored support pose,
x = Q x0 + translation, and the normals turned by Q.
"""

from __future__ import annotations

import numpy as np

from rodsim.render.gl import OffscreenCanvas
from rodsim.render.scene import DynamicMesh
from rodsim.render.shadows import FloorShadow

SPHERE_RINGS = 24  # latitude bands
SPHERE_SEGMENTS = 32  # longitude segments
SPHERE_GORES = 8  # longitude bands of alternating tone
ALT_SHADE = 0.78  # the second tone: colours.body times this


def sphere_geometry(radius: float, center) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                    np.ndarray]:
    """(positions, normals, triangles, tone) of a UV sphere; tone (V,) is 0 or 1 per gore.

    Each gore has its own vertices at its edges, so the tones change sharply."""
    theta = np.linspace(0.0, np.pi, SPHERE_RINGS + 1)  # from the pole on +z
    per_gore = SPHERE_SEGMENTS // SPHERE_GORES
    positions, tones, triangles = [], [], []
    count = 0
    for gore in range(SPHERE_GORES):
        phi = 2 * np.pi * (gore * per_gore + np.arange(per_gore + 1)) / SPHERE_SEGMENTS
        t, p = np.meshgrid(theta, phi, indexing="ij")  # (rings + 1, per_gore + 1)
        unit = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1)
        positions.append(unit.reshape(-1, 3))
        tones.append(np.full(unit.shape[0] * unit.shape[1], gore % 2))
        columns = per_gore + 1
        i, j = np.meshgrid(np.arange(SPHERE_RINGS), np.arange(per_gore), indexing="ij")
        a = (i * columns + j).reshape(-1) + count
        b, c, d = a + columns, a + columns + 1, a + 1
        triangles += [np.stack([a, b, c], axis=1), np.stack([a, c, d], axis=1)]
        count += unit.shape[0] * unit.shape[1]
    unit = np.concatenate(positions)
    triangles = np.concatenate(triangles)
    corner = unit[triangles]
    area = np.linalg.norm(np.cross(corner[:, 1] - corner[:, 0], corner[:, 2] - corner[:, 0]),
                          axis=1)
    triangles = triangles[area > 1e-12]  # the slivers at the poles
    return (radius * unit + np.asarray(center, dtype=np.float64), unit, triangles,
            np.concatenate(tones))


def box_geometry(size, center) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(positions, normals, triangles) of an axis-aligned box, 4 vertices a face."""
    half = 0.5 * np.asarray(size, dtype=np.float64)
    positions, normals, triangles = [], [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            u, v = (axis + 1) % 3, (axis + 2) % 3
            normal = np.zeros(3)
            normal[axis] = sign
            square = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
            corners = np.zeros((4, 3))
            corners[:, axis] = sign * half[axis]
            for k, (a, b) in enumerate(square):
                corners[k, u], corners[k, v] = a * half[u], b * half[v]
            base = 4 * len(positions)
            # u x v = +axis: counter-clockwise seen from outside when sign is +1
            order = [0, 1, 2, 0, 2, 3] if sign > 0 else [0, 2, 1, 0, 3, 2]
            triangles.append(base + np.asarray(order).reshape(2, 3))
            positions.append(corners)
            normals.append(np.broadcast_to(normal, (4, 3)))
    return (np.concatenate(positions) + np.asarray(center, dtype=np.float64),
            np.concatenate(normals), np.concatenate(triangles))


def body_geometry(body, colour) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                         bool]:
    """(rest positions, normals, triangles, per-vertex colours, double sided) of a
    ``storage.support_record.SupportBody``."""
    colour = np.asarray(colour, dtype=np.float64)
    if body.kind == "sphere":
        positions, normals, triangles, tone = sphere_geometry(body.radius, body.center)
        colours = np.where(tone[:, None] == 1, ALT_SHADE * colour, colour)
        return positions, normals, triangles, colours, False
    if body.kind == "box":
        positions, normals, triangles = box_geometry(body.size, body.center)
        return positions, normals, triangles, np.broadcast_to(colour, positions.shape), False
    from rodsim.render.surface import outward_faces, surface_topology, vertex_normals

    positions = np.asarray(body.vertices, dtype=np.float64)
    outward = outward_faces(body.triangles, positions)
    triangles = body.triangles if outward is None else outward
    normals = vertex_normals(surface_topology(triangles, node_count=len(positions)), positions)
    return (positions, normals, np.asarray(triangles), np.broadcast_to(colour, positions.shape),
            outward is None)


def moved(rest: np.ndarray, rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """(n, 3) the rest points (n, 3) at the pose Q (3, 3), translation (3,)."""
    return rest @ rotation.T + translation


class BodyDrawing:
    """The support body of one panel, with its floor shadow.

    Args:
        body: a ``SupportBody``; colour: its RGB in 0..1; shadow: the floor or None.
        rotation, translation: the first frame's pose (Q (3, 3), (3,) m).
        origins: node positions of the body and its shadow (see ``DynamicMesh``).
    """

    def __init__(self, body, *, colour, rotation: np.ndarray, translation: np.ndarray,
                 shadow: FloorShadow | None = None,
                 origins=((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))) -> None:
        self.rest, self.rest_normals, self.triangles, colours, double = body_geometry(
            body, colour)
        self.shadow = shadow
        positions = moved(self.rest, rotation, translation)
        self.mesh = DynamicMesh(triangles=self.triangles, colours=colours,
                                positions=positions.astype(np.float32),
                                normals=(self.rest_normals @ rotation.T).astype(np.float32),
                                double_sided=double, origin=origins[0])
        self.meshes = [self.mesh]
        self._shadow_mesh = None
        if shadow is not None:
            self._shadow_mesh = DynamicMesh(
                triangles=shadow.draw_order(positions, self.triangles), colours=np.zeros(3),
                positions=shadow.project(positions), normals=shadow.normals(len(positions)),
                opacity=shadow.opacity, double_sided=True, origin=origins[1])
            self.meshes.append(self._shadow_mesh)

    def update(self, canvas: OffscreenCanvas, rotation: np.ndarray,
               translation: np.ndarray) -> None:
        """Move the body (and its shadow) to the pose Q (3, 3), translation (3,) m."""
        positions = moved(self.rest, rotation, translation)
        self.mesh.update(canvas, positions.astype(np.float32),
                         (self.rest_normals @ rotation.T).astype(np.float32))
        if self._shadow_mesh is not None:
            self._shadow_mesh.update(canvas, self.shadow.project(positions),
                                     self.shadow.normals(len(positions)),
                                     self.shadow.draw_order(positions, self.triangles))
