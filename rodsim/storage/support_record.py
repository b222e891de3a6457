"""The moving support in a trajectory file: its pose per frame and the body to draw.

Layout (trajectory schema 2; absent when the scenario has no ``support:``)::

    /support/rotation      (T, 3) float64  rad, rotation vector of the body's rotation Q
    /support/translation   (T, 3) float64  m: a body point at x0 at rest (world, t = 0)
                                           is at Q x0 + translation at that frame
    /support attrs         body_kind: "sphere", "box", "mesh" or "" (no body given);
                           body_radius (m), body_center (3,) m, body_size (3,) m
    /support/body/vertices  (V, 3) float64 m, world at rest   (body_kind "mesh" only)
    /support/body/triangles (F, 3) int64

The body is kinematic: drawn by ``rodsim render``, never in contact with the rods.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GROUP = "support"
POSE_NAMES = ("support/rotation", "support/translation")


@dataclass(frozen=True, eq=False)
class SupportBody:
    """A drawable body in world coordinates at rest (see ``config.scenario.SupportBodyConfig``).

    ``kind`` is sphere, box or mesh; ``vertices`` (V, 3) m and ``triangles`` (F, 3) only
    for a mesh.
    """

    kind: str
    radius: float = 0.0
    center: tuple = (0.0, 0.0, 0.0)
    size: tuple = (0.0, 0.0, 0.0)
    vertices: np.ndarray | None = None
    triangles: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class SupportTrack:
    """The support of a stored trajectory: ``body`` (None when none was given) and the
    pose of every stored frame, ``rotation`` (T, 3) rad vectors and ``translation`` (T, 3) m.
    """

    body: SupportBody | None
    rotation: np.ndarray
    translation: np.ndarray

    def rotation_matrices(self, frames) -> np.ndarray:
        """(n, 3, 3) rotation matrices Q of ``frames`` (an index array or slice)."""
        from rodsim.rotations import exp_map

        return np.asarray([exp_map(vector) for vector in self.rotation[frames]])


def pose_of(state) -> tuple[np.ndarray, np.ndarray]:
    """(rotation vector, translation) of a ``scene.supports.MotionState``: the world
    position of a rest point x0 is Q x0 + translation, Q (x0 - p) + p + d written out."""
    translation = state.pivot + state.offset - state.rotation @ state.pivot
    return np.asarray(state.rotation_vector, dtype=np.float64), translation


def create(h5, body: SupportBody | None, *, chunk_frames: int = 1024) -> None:
    """Make the ``/support`` group, with its empty pose datasets, in a new file."""
    group = h5.create_group(GROUP)
    for name in POSE_NAMES:
        h5.create_dataset(name, shape=(0, 3), maxshape=(None, 3), dtype="f8",
                          chunks=(chunk_frames, 3))
    group.attrs["body_kind"] = body.kind if body is not None else ""
    if body is None:
        return
    group.attrs["body_radius"] = float(body.radius)
    group.attrs["body_center"] = np.asarray(body.center, dtype=np.float64)
    group.attrs["body_size"] = np.asarray(body.size, dtype=np.float64)
    if body.kind == "mesh":
        group.create_dataset("body/vertices", data=np.asarray(body.vertices, dtype=np.float64))
        group.create_dataset("body/triangles", data=np.asarray(body.triangles, dtype=np.int64))


def read(h5) -> SupportTrack | None:
    """The ``/support`` of an open trajectory file, or None when it has none."""
    if GROUP not in h5:
        return None
    group = h5[GROUP]
    kind = str(group.attrs.get("body_kind", ""))
    body = None
    if kind:
        body = SupportBody(
            kind=kind, radius=float(group.attrs["body_radius"]),
            center=tuple(float(v) for v in group.attrs["body_center"]),
            size=tuple(float(v) for v in group.attrs["body_size"]),
            vertices=group["body/vertices"][()] if kind == "mesh" else None,
            triangles=group["body/triangles"][()] if kind == "mesh" else None)
    return SupportTrack(body=body, rotation=group["rotation"][()],
                        translation=group["translation"][()])
