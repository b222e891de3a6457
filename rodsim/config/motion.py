"""The motions of a scene's constrained nodes: the moving ``support`` (one rigid body,
drawn by ``support.body``) and the ``handles`` (node sets each on a motion of its own)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from rodsim.config.common import ZERO, ProfileConfig, _read_node_choice, _read_profile, _unit
from rodsim.config.reader import Mapping
from rodsim.config.structure import NodeSelector, Vector3

BODY_KINDS = ("sphere", "box", "mesh")


@dataclass(frozen=True)
class RotationMotionConfig:
    """Rotation about ``axis`` (unit) through ``center`` at ``rate`` (rad/s) times the profile."""

    axis: Vector3
    rate: float
    center: Vector3
    profile: ProfileConfig


@dataclass(frozen=True)
class TranslationMotionConfig:
    velocity: Vector3  # m/s, times the profile
    profile: ProfileConfig


@dataclass(frozen=True)
class KeyframeConfig:
    time: float  # s
    position: Vector3  # m, displacement of the body from its start
    rotation: Vector3  # rad, rotation vector of the body about the world origin


@dataclass(frozen=True)
class SupportBodyConfig:
    """The support's body as drawn, in world coordinates at rest: a ``sphere`` of
    ``radius`` (m) about ``center``, a ``box`` of edge lengths ``size`` (m, along x, y, z)
    about ``center``, or the triangles of the ``mesh`` file (an absolute path)."""

    kind: str
    radius: float = 0.0
    size: Vector3 = ZERO
    center: Vector3 = ZERO
    mesh: str = ""


@dataclass(frozen=True)
class SupportConfig:
    rotation: RotationMotionConfig | None = None
    translation: TranslationMotionConfig | None = None
    keyframes: tuple[KeyframeConfig, ...] = ()
    body: SupportBodyConfig | None = None


@dataclass(frozen=True)
class HandleConfig:
    """``handles[]``: the constrained nodes ``selector`` picks move with ``motion`` (a
    ``SupportConfig`` without body: rotation about its own center, translation, or
    keyframes), each handle on its own; a ``fix: position`` node turns freely."""

    selector: NodeSelector
    motion: SupportConfig
    key_path: str


def _read_body(node: Mapping, folder: Path) -> SupportBodyConfig:
    """``support.body``: one of sphere, box, mesh (a mesh file must hold triangles)."""
    kind = node.one_of(BODY_KINDS)
    if kind == "mesh":
        from rodsim.errors import InputError
        from rodsim.geometry.mesh_import import read_mesh

        name = node.take_str("mesh")
        path = folder / name
        if path.suffix.lower() not in (".obj", ".off"):
            raise node.error(f"must be an OBJ or OFF file, got {name!r}", "mesh")
        if not path.is_file():
            raise node.error(f"no such file {str(path)!r} (relative to the scenario's "
                             "folder); give an existing OBJ or OFF file", "mesh")
        try:
            mesh = read_mesh(path)
        except InputError as error:
            raise node.error(f"{error}; fix the file or give another", "mesh") from None
        if mesh.triangle.shape[0] == 0:
            raise node.error(f"{name} has no faces to draw; give a mesh with faces", "mesh")
        node.finish()
        return SupportBodyConfig(kind="mesh", mesh=str(path.resolve()))
    spec = node.child(kind)
    if kind == "sphere":
        body = SupportBodyConfig(kind=kind, radius=spec.take_float("radius", positive=True),
                                 center=spec.take_vector("center", ZERO))
    else:
        size = spec.take_vector("size")
        if not all(v > 0 for v in size):
            raise spec.error(f"must be three positive edge lengths [x, y, z] in m, got "
                             f"{list(size)}", "size")
        body = SupportBodyConfig(kind=kind, size=size, center=spec.take_vector("center", ZERO))
    spec.finish()
    node.finish()
    return body


def _read_support(node: Mapping | None, folder: Path = Path(".")) -> SupportConfig | None:
    if node is None:
        return None
    if node.has("keyframes") and (node.has("rotation") or node.has("translation")):
        raise node.error("give keyframes, or rotation and/or translation, not both")
    rotation = translation = None
    keyframes: list[KeyframeConfig] = []
    if node.has("rotation"):
        spec = node.child("rotation")
        rotation = RotationMotionConfig(axis=_unit(spec, "axis"), rate=spec.take_float("rate"),
                                        center=spec.take_vector("center", ZERO),
                                        profile=_read_profile(spec))
        spec.finish()
    if node.has("translation"):
        spec = node.child("translation")
        translation = TranslationMotionConfig(velocity=spec.take_vector("velocity"),
                                              profile=_read_profile(spec))
        spec.finish()
    if node.has("keyframes"):
        for item in node.children("keyframes"):
            keyframes.append(KeyframeConfig(
                time=item.take_float("time", nonnegative=True),
                position=item.take_vector("position", ZERO),
                rotation=item.take_vector("rotation", ZERO),
            ))
            item.finish()
        if len(keyframes) < 2:
            raise node.error("needs at least two keyframes", "keyframes")
        times = [frame.time for frame in keyframes]
        if any(b <= a for a, b in zip(times, times[1:], strict=False)):
            raise node.error(f"keyframe times must increase, got {times}", "keyframes")
        if times[0] != 0.0 or keyframes[0].position != ZERO or keyframes[0].rotation != ZERO:
            raise node.error("the first keyframe must be {time: 0, position: [0, 0, 0], "
                             "rotation: [0, 0, 0]}: the body starts where the rod was built",
                             "keyframes[0]")
    if rotation is None and translation is None and not keyframes:
        raise node.error("needs rotation, translation or keyframes")
    body = _read_body(node.child("body"), folder) if node.has("body") else None
    node.finish()
    return SupportConfig(rotation=rotation, translation=translation, keyframes=tuple(keyframes),
                         body=body)


def _read_handles(items: list[Mapping]) -> tuple[HandleConfig, ...]:
    handles = []
    for item in items:
        selector = _read_node_choice(item, required=True)
        if item.has("body"):
            raise item.error("a handle has no body; a drawn body belongs to support.body",
                             "body")
        handles.append(HandleConfig(selector=selector, motion=_read_support(item),
                                    key_path=item.path))
    return tuple(handles)
