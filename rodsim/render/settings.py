"""The scenario's ``render:`` section as a frozen dataclass, validated with the YAML reader.

```yaml
render:
  size: [640, 480]          # pixels, width height (even numbers: H.264 yuv420p)
  fps: 30                   # default: real time, 1 / (stored time step * every)
  every: 1                  # draw every k-th stored frame
  camera: {position: [0.1, 0.05, 0.6], target: [0.1, -0.05, 0], up: [0, 1, 0], fov_deg: 35}
                            # any subset; the rest is fitted to the whole trajectory
  background: [1, 1, 1]     # colours: [r, g, b] in 0..1 or "#rrggbb"
  colours: {rod: "#d9622b", stripe: "#1f2a44", mesh: "#8fb3d9", ghost: "#7a7a7a",
            floor: "#d8d8d8", floor_alt: "#c4c4c4", body: "#948a7e"}
  ghost_opacity: 0.35
  floor: true
  shadows: true
  mesh_rods: false          # also draw the rods of a surface mesh
  body: true                # draw the moving support's body (support.body), if stored
```
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field

from rodsim.config.reader import Mapping

Colour = tuple[float, float, float]
Vector3 = tuple[float, float, float]
MAX_SIDE = 8192
PANEL_COLOURS: tuple[str, ...] = ("#d9622b", "#3a7dc9", "#3c9a5f", "#9b59b6", "#c9a227")


def hex_colour(text: str) -> Colour:
    """'#rrggbb' -> (r, g, b) in 0..1."""
    return tuple(int(text[i:i + 2], 16) / 255.0 for i in (1, 3, 5))  # type: ignore[return-value]


@dataclass(frozen=True)
class CameraOverride:
    """Camera settings given in the scenario; None means fitted to the trajectory."""

    position: Vector3 | None = None
    target: Vector3 | None = None
    up: Vector3 | None = None
    fov_deg: float | None = None


@dataclass(frozen=True)
class Colours:
    rod: Colour = hex_colour(PANEL_COLOURS[0])
    stripe: Colour = hex_colour("#1f2a44")
    mesh: Colour = hex_colour("#8fb3d9")
    ghost: Colour = hex_colour("#7a7a7a")
    floor: Colour = hex_colour("#d8d8d8")
    floor_alt: Colour = hex_colour("#c4c4c4")
    body: Colour = hex_colour("#948a7e")  # the support body: a warm neutral grey


@dataclass(frozen=True)
class RenderSettings:
    """How to draw: picture size (pixels), frame rate (1/s, None = real time), colours."""

    width: int = 640
    height: int = 480
    fps: float | None = None
    every: int = 1
    camera: CameraOverride = field(default_factory=CameraOverride)
    background: Colour = (1.0, 1.0, 1.0)
    colours: Colours = field(default_factory=Colours)
    ghost_opacity: float = 0.35
    floor: bool = True
    shadows: bool = True
    mesh_rods: bool = False
    body: bool = True
    rod_colour_given: bool = False  # True when colours.rod was set (panels then share it)

    def replace(self, **changes) -> RenderSettings:
        return dataclasses.replace(self, **changes)


def _colour(section: Mapping, key: str, default: Colour) -> Colour:
    value = section.raw(key, None)
    if value is None:
        return default
    if isinstance(value, str):
        if not re.fullmatch(r"#[0-9a-fA-F]{6}", value):
            raise section.error(f"must be '#rrggbb' or [r, g, b] in 0..1, got {value!r}", key)
        return hex_colour(value)
    colour = section.vector_value(key, value, length=3)
    if not all(0.0 <= c <= 1.0 for c in colour):
        raise section.error(f"components must be in 0..1, got {list(colour)}", key)
    return colour  # type: ignore[return-value]


def _size(section: Mapping, default: tuple[int, int]) -> tuple[int, int]:
    value = section.raw("size", None)
    if value is None:
        return default
    if (not isinstance(value, list) or len(value) != 2
            or any(isinstance(v, bool) or not isinstance(v, int) for v in value)):
        raise section.error(f"must be [width, height] in whole pixels, got {value!r}", "size")
    check_size(*value, where=lambda message: section.error(message, "size"))
    return value[0], value[1]


def check_size(width: int, height: int, *, where) -> None:
    """Raise ``where(message)`` unless the size suits H.264 yuv420p (even, 16..8192)."""
    if not (16 <= width <= MAX_SIDE and 16 <= height <= MAX_SIDE):
        raise where(f"must be between 16 and {MAX_SIDE} pixels a side, got {width}x{height}")
    if width % 2 or height % 2:
        raise where(f"must be even numbers (H.264 yuv420p), got {width}x{height}; "
                    f"use {width + width % 2}x{height + height % 2}")


def parse_render_section(data, *, source: str) -> RenderSettings:
    """Validate a scenario's raw ``render:`` mapping (None: the defaults)."""
    defaults = RenderSettings()
    if data is None:
        return defaults
    section = Mapping(data, source=source, path="render")
    width, height = _size(section, (defaults.width, defaults.height))
    fps = section.take_float("fps", None, positive=True, maximum=240.0)
    every = section.take_int("every", 1, minimum=1)
    camera = CameraOverride()
    camera_section = section.child("camera", None)
    if camera_section is not None:
        fov = camera_section.take_float("fov_deg", None, minimum=1.0, maximum=150.0)
        camera = CameraOverride(
            position=camera_section.take_vector("position", None),
            target=camera_section.take_vector("target", None),
            up=camera_section.take_vector("up", None),
            fov_deg=fov,
        )
        if camera.up is not None and not any(camera.up):
            raise camera_section.error("must not be the zero vector", "up")
        if (camera.position is not None and camera.target is not None
                and camera.position == camera.target):
            raise camera_section.error("position and target must differ", "position")
        camera_section.finish()
    colours = defaults.colours
    colour_section = section.child("colours", None)
    rod_given = False
    if colour_section is not None:
        rod_given = colour_section.has("rod")
        colours = Colours(**{
            name: _colour(colour_section, name, getattr(defaults.colours, name))
            for name in ("rod", "stripe", "mesh", "ghost", "floor", "floor_alt", "body")})
        colour_section.finish()
    settings = RenderSettings(
        width=width, height=height, fps=fps, every=every, camera=camera,
        background=_colour(section, "background", defaults.background),
        colours=colours,
        ghost_opacity=section.take_float("ghost_opacity", defaults.ghost_opacity,
                                         minimum=0.05, maximum=1.0),
        floor=section.take_bool("floor", defaults.floor),
        shadows=section.take_bool("shadows", defaults.shadows),
        mesh_rods=section.take_bool("mesh_rods", defaults.mesh_rods),
        body=section.take_bool("body", defaults.body),
        rod_colour_given=rod_given,
    )
    section.finish()
    return settings
