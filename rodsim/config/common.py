"""What the scenario's sections share: time profiles, node choices, unit vectors."""

from __future__ import annotations

import math
from dataclasses import dataclass

from rodsim.config.reader import Mapping
from rodsim.config.structure import NodeSelector, Vector3, _read_selector

PROFILE_KINDS = ("constant", "ramp", "smooth_ramp", "sine", "pulse")
ZERO: Vector3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class ProfileConfig:
    """A scalar time profile s(t) that multiplies a load or a support rate.

    ``kind`` is one of PROFILE_KINDS; ``start`` and ``duration`` (s) for ramps and
    pulses, ``frequency`` (Hz) and ``phase`` (rad) for sines.
    """

    kind: str = "constant"
    start: float = 0.0
    duration: float = 0.0
    frequency: float = 0.0
    phase: float = 0.0


def _read_profile(parent: Mapping, key: str = "profile") -> ProfileConfig:
    value = parent.raw(key, "constant")
    if isinstance(value, str):
        if value != "constant":
            raise parent.error(f"a profile given as a word must be 'constant', got {value!r}; "
                               "write e.g. {ramp: {duration: 1.0}}", key)
        return ProfileConfig()
    node = parent.child(key)
    kind = node.one_of(PROFILE_KINDS)
    spec = node.child(kind)
    if kind == "constant":
        profile = ProfileConfig()
    elif kind in ("ramp", "smooth_ramp", "pulse"):
        profile = ProfileConfig(kind=kind, start=spec.take_float("start", 0.0, nonnegative=True),
                                duration=spec.take_float("duration", positive=True))
    else:
        profile = ProfileConfig(kind=kind, frequency=spec.take_float("frequency", positive=True),
                                phase=spec.take_float("phase", 0.0))
    spec.finish()
    node.finish()
    return profile


def _read_node_choice(node: Mapping, *, required: bool) -> NodeSelector | None:
    if node.has("nodes") and node.has("select"):
        raise node.error("give nodes or select, not both")
    if node.has("nodes"):
        return NodeSelector(nodes=node.take_int_list("nodes"))
    if node.has("select"):
        return _read_selector(node.child("select"))
    if required:
        raise node.error("missing nodes or select: say which nodes this applies to")
    return None


def _unit(node: Mapping, key: str) -> Vector3:
    vector = node.take_vector(key)
    norm = math.sqrt(sum(v * v for v in vector))
    if norm == 0.0:
        raise node.error("must not be the zero vector; give the direction of the axis", key)
    return tuple(v / norm for v in vector)
