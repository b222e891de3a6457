"""Render trajectories to a video: panels side by side, optional ghost, one frame at a time.

Trajectories are read lazily in batches of frames (a 1,000-frame run of a big mesh is
never loaded whole). The first panel's trajectory sets the clock: every ``every``-th
stored frame is drawn, and the other trajectories show their frame nearest in time
(their last one once they end). One camera, fitted to every trajectory over its whole
run, is shared by all panels so that they compare at the same scale.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rodsim.geometry.graph import RodGraph
from rodsim.render.camera import Camera, fit_camera
from rodsim.render.settings import PANEL_COLOURS, RenderSettings, hex_colour

BATCH_FRAMES = 32
FIT_FRAMES = 48  # frames sampled over the run to fit the camera
FIT_NODES = 20000  # at most this many nodes per sampled frame
LABEL_HEIGHT_FRACTION = 1.0 / 24.0


@dataclass(frozen=True)
class Motion:
    """A trajectory file and the graph it was computed on."""

    trajectory: Path
    graph: RodGraph


@dataclass(frozen=True)
class Panel:
    """One picture of the side-by-side video: a motion, its label, an optional ghost."""

    motion: Motion
    label: str | None = None
    ghost: Motion | None = None


@dataclass(frozen=True)
class RenderReport:
    """What was rendered and how long each stage took (s, wall clock)."""

    frame_count: int
    width: int
    height: int
    fps: float
    platform: str
    seconds_total: float
    seconds_setup: float
    seconds_geometry: float
    seconds_draw: float
    seconds_output: float
    camera: Camera
    shader_programs: int  # compiled by pyrender; constant once warm (see gl.py, fact 3)
    incomplete: tuple[str, ...] = ()  # trajectories whose run stopped early

    @property
    def ms_per_frame(self) -> float:
        return 1e3 * (self.seconds_total - self.seconds_setup) / max(1, self.frame_count)

    def summary(self) -> str:
        per = 1e3 / max(1, self.frame_count)
        return (f"{self.frame_count} frames {self.width}x{self.height} at {self.fps:g} fps "
                f"({self.platform}) in {self.seconds_total:.1f} s: "
                f"{self.ms_per_frame:.1f} ms/frame (geometry {self.seconds_geometry * per:.1f}, "
                f"draw {self.seconds_draw * per:.1f}, "
                f"encode and write {self.seconds_output * per:.1f}), "
                f"set-up {self.seconds_setup:.1f} s")


class _Feed:
    """Frames of one open trajectory, read in batches, by output frame number."""

    def __init__(self, frames, schedule: np.ndarray) -> None:
        self.frames = frames
        self.schedule = schedule  # (output_frame_count,) stored frame index per output frame
        self._batch_start = -1
        self._cache: dict[int, tuple[np.ndarray, np.ndarray | None]] = {}

    def get(self, output_frame: int) -> tuple[np.ndarray, np.ndarray | None]:
        start = output_frame - output_frame % BATCH_FRAMES
        if start != self._batch_start:
            wanted = np.unique(self.schedule[start:start + BATCH_FRAMES])
            contiguous = wanted[-1] - wanted[0] + 1 == wanted.size
            selection = slice(int(wanted[0]), int(wanted[-1]) + 1) if contiguous else wanted
            positions, rotations = self.frames.read(selection)
            self._cache = {int(index): (positions[k], None if rotations is None
                                        else rotations[k])
                           for k, index in enumerate(wanted)}
            self._batch_start = start
        return self._cache[int(self.schedule[output_frame])]


def nearest_frames(times: np.ndarray, clock: np.ndarray) -> np.ndarray:
    """Index into ``times`` (sorted, s) of the stored frame nearest each ``clock`` time."""
    right = np.clip(np.searchsorted(times, clock), 1, max(1, len(times) - 1))
    left = right - 1
    if len(times) == 1:
        return np.zeros(len(clock), dtype=np.int64)
    choose_right = np.abs(times[right] - clock) < np.abs(clock - times[left])
    return np.where(choose_right, right, left).astype(np.int64)


def video_fps(times: np.ndarray, *, every: int) -> float:
    """Real-time frame rate (1/s) of every ``every``-th stored frame, in 1..240."""
    step = float(np.median(np.diff(times))) if len(times) > 1 else 1.0 / 30.0
    if not np.isfinite(step) or step <= 0:
        step = 1.0 / 30.0
    return float(np.clip(round(1.0 / (step * every), 3), 1.0, 240.0))


def _sample_points(feed_frames, schedule: np.ndarray, *, body: bool = False) -> np.ndarray:
    """Node positions of frames sampled over the run (and the body's, with ``body``)."""
    picks = np.unique(schedule[np.linspace(0, len(schedule) - 1,
                                           min(FIT_FRAMES, len(schedule))).astype(int)])
    positions, _ = feed_frames.read(picks)
    stride = max(1, positions.shape[1] // FIT_NODES)
    points = positions[:, ::stride].reshape(-1, 3)
    track = feed_frames.support
    if not body or track is None or track.body is None or not len(track.rotation):
        return points
    from rodsim.render.body import body_geometry, moved

    rest = body_geometry(track.body, (1.0, 1.0, 1.0))[0]
    rest = rest[::max(1, len(rest) // 2000)]
    picks = np.minimum(picks, len(track.rotation) - 1)
    moved_points = [moved(rest, rotation, track.translation[index]) for index, rotation
                    in zip(picks, track.rotation_matrices(picks), strict=True)]
    return np.concatenate([points, *moved_points])


def _body_drawing(frames, feed, settings: RenderSettings, *, shadow, origins):
    """The ``render.body.BodyDrawing`` of a panel's trajectory, or None when it stores no
    body (or the render section hides it)."""
    track = frames.support
    if not settings.body or track is None or track.body is None or not len(track.rotation):
        return None
    from rodsim.render.body import BodyDrawing

    index = min(int(feed.schedule[0]), len(track.rotation) - 1)
    return BodyDrawing(track.body, colour=settings.colours.body,
                       rotation=track.rotation_matrices([index])[0],
                       translation=track.translation[index], shadow=shadow, origins=origins)


def choose_camera(points: np.ndarray, *, settings: RenderSettings, aspect: float, up,
                  padding: float) -> Camera:
    """The fitted camera, with whatever the scenario's render.camera fixes put in."""
    override = settings.camera
    up = tuple(override.up) if override.up is not None else tuple(up)
    fov = override.fov_deg if override.fov_deg is not None else 35.0
    fitted = fit_camera(points, aspect=aspect, up=up, fov_deg=fov, padding=padding)
    position, target = np.asarray(fitted.position), np.asarray(fitted.target)
    if override.target is not None and override.position is None:
        position = position + (np.asarray(override.target) - target)
    if override.position is not None:
        position = np.asarray(override.position)
    if override.target is not None:
        target = np.asarray(override.target)
    return Camera(position=tuple(position), target=tuple(target), up=up, fov_deg=fov)


def _label_font(height: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=max(10, int(height * LABEL_HEIGHT_FRACTION)))
    except TypeError:  # Pillow < 10.1 has only the fixed bitmap font
        return ImageFont.load_default()


def _draw_labels(picture: np.ndarray, labels: list[tuple[int, str]], font) -> np.ndarray:
    from PIL import Image, ImageDraw

    image = Image.fromarray(picture)
    draw = ImageDraw.Draw(image)
    margin = max(4, picture.shape[0] // 60)
    for left, text in labels:
        draw.text((left + margin, margin), text, fill=(30, 30, 30), font=font)
    return np.asarray(image)


def render_video(panels: list[Panel], settings: RenderSettings, *, output: str | Path,
                 frames_dir: str | Path | None = None, up=(0.0, 1.0, 0.0),
                 on_frame=None, show_progress: bool = True) -> RenderReport:
    """Draw ``panels`` side by side into the MP4 ``output`` (and PNGs in ``frames_dir``).

    Args:
        panels: one or more panels, left to right.
        settings: size, fps, every, camera, colours (see ``RenderSettings``).
        up: world up direction when the scenario's camera does not fix it.
        on_frame: called with the output frame number after each frame is written.
    """
    from rodsim.progress import progress
    from rodsim.render.drawing import GraphDrawing, tube_padding
    from rodsim.render.gl import OffscreenCanvas
    from rodsim.render.scene import PanelScene, floor_mesh, key_light_direction
    from rodsim.render.shadows import FloorShadow
    from rodsim.render.video import Mp4Writer, PngFolder
    from rodsim.storage.trajectory_file import open_trajectory

    started = time.perf_counter()
    width, height = settings.width, settings.height
    panel_width = width // len(panels)
    aspect = panel_width / height
    with contextlib.ExitStack() as stack:
        opened = {}
        for motion in [m for p in panels for m in (p.motion, p.ghost) if m is not None]:
            if motion not in opened:
                opened[motion] = stack.enter_context(
                    open_trajectory(motion.trajectory, graph=motion.graph))
        main = opened[panels[0].motion]
        if main.frame_count == 0:
            from rodsim.errors import InputError

            raise InputError(f"{panels[0].motion.trajectory}: holds no frames; rerun rodsim run")
        clock_index = np.arange(0, main.frame_count, settings.every)
        clock = main.time[clock_index]
        feeds = {}
        for motion, frames in opened.items():
            if frames.frame_count == 0:
                from rodsim.errors import InputError

                raise InputError(f"{motion.trajectory}: holds no frames; rerun rodsim run")
            feeds[motion] = _Feed(frames, nearest_frames(frames.time, clock))
        fps = settings.fps or video_fps(main.time, every=settings.every)

        padding = max(tube_padding(m.graph, mesh_rods=settings.mesh_rods) for m in feeds)
        bodies = {p.motion for p in panels} if settings.body else set()
        points = np.concatenate([_sample_points(f.frames, f.schedule, body=m in bodies)
                                 for m, f in feeds.items()])
        camera = choose_camera(points, settings=settings, aspect=aspect, up=up,
                               padding=padding)
        floor = None
        up_unit = np.asarray(camera.up, dtype=np.float64) / np.linalg.norm(camera.up)
        if settings.floor:
            heights = points @ up_unit
            extent = float(max(np.ptp(points, axis=0).max(), padding, 1e-3))
            level = heights.min() - padding - 0.02 * extent
            target = np.asarray(camera.target)
            centre = target + (level - target @ up_unit) * up_unit

        shadow = None
        if settings.floor and settings.shadows:
            shadow = FloorShadow(point=centre, normal=up_unit,
                                 light=key_light_direction(camera), lift=2e-3 * extent)
        # translucent layers are drawn farthest node first: shadows, then ghosts
        view = -camera.axes()[2]
        origins = {layer: tuple(np.asarray(camera.position) + k * camera.distance * view)
                   for layer, k in (("object", 1.0), ("ghost", 2.0), ("shadow", 3.0))}

        canvas = stack.enter_context(OffscreenCanvas(panel_width, height))
        scenes, drawings, body_drawings = [], [], []
        for index, panel in enumerate(panels):
            if settings.floor:
                floor = floor_mesh(centre=centre, up=up_unit, size=4.0 * extent,
                                   colours=settings.colours)
            scene = PanelScene(camera=camera, aspect=aspect, background=settings.background,
                               floor=floor)
            rod = None if (settings.rod_colour_given or len(panels) == 1) else hex_colour(
                PANEL_COLOURS[index % len(PANEL_COLOURS)])
            panel_drawings = []
            layers = ((panel.motion, 1.0, "object"), (panel.ghost, settings.ghost_opacity,
                                                        "ghost"))
            for motion, opacity, layer in layers:
                if motion is None:
                    continue
                position, rotation = feeds[motion].get(0)
                drawing = GraphDrawing(motion.graph, first_position=position,
                                       first_rotation=rotation, colours=settings.colours,
                                       rod=rod, opacity=opacity,
                                       mesh_rods=settings.mesh_rods, shadow=shadow,
                                       origins=(origins[layer], origins["shadow"]))
                for mesh in drawing.meshes:
                    scene.add(mesh)
                panel_drawings.append((motion, drawing))
            body = _body_drawing(opened[panel.motion], feeds[panel.motion], settings,
                                 shadow=shadow, origins=(origins["object"], origins["shadow"]))
            if body is not None:
                for mesh in body.meshes:
                    scene.add(mesh)
            scenes.append(scene)
            drawings.append(panel_drawings)
            body_drawings.append(body)
        labels = [(index * panel_width, panel.label) for index, panel in enumerate(panels)
                  if panel.label]
        font = _label_font(height) if labels else None
        background = np.round(np.asarray(settings.background) * 255).astype(np.uint8)
        picture = np.empty((height, width, 3), dtype=np.uint8)
        picture[:] = background

        sinks = [stack.enter_context(Mp4Writer(output, width=width, height=height, fps=fps))]
        if frames_dir is not None:
            sinks.append(stack.enter_context(PngFolder(frames_dir)))
        bar = stack.enter_context(progress(len(clock), "render", unit="frame")
                                  if show_progress else contextlib.nullcontext(_NoBar()))
        setup_done = time.perf_counter()
        geometry = draw = write = 0.0
        for frame in range(len(clock)):
            for index, scene in enumerate(scenes):
                tick = time.perf_counter()
                for motion, drawing in drawings[index]:
                    position, rotation = feeds[motion].get(frame)
                    drawing.update(canvas, position, rotation)
                if body_drawings[index] is not None:
                    _move_body(body_drawings[index], canvas, opened[panels[index].motion],
                               feeds[panels[index].motion].schedule[frame])
                tock = time.perf_counter()
                left = index * panel_width
                picture[:, left:left + panel_width] = scene.render(canvas)
                geometry += tock - tick
                draw += time.perf_counter() - tock
            tick = time.perf_counter()
            final = _draw_labels(picture, labels, font) if labels else picture
            for sink in sinks:
                sink.write(final)
            write += time.perf_counter() - tick
            bar.update(1)
            if on_frame is not None:
                on_frame(frame)
        programs = canvas.program_count
        incomplete = tuple(f"{motion.trajectory} ({frames.attributes.get('status', '?')})"
                           for motion, frames in opened.items()
                           if not frames.attributes.get("complete", True))
        tick = time.perf_counter()
    write += time.perf_counter() - tick  # closing: ffmpeg flushes, files move into place
    return RenderReport(
        frame_count=len(clock), width=width, height=height, fps=fps,
        platform=canvas.platform, seconds_total=time.perf_counter() - started,
        seconds_setup=setup_done - started, seconds_geometry=geometry, seconds_draw=draw,
        seconds_output=write, camera=camera,
        shader_programs=programs, incomplete=incomplete)


def _move_body(drawing, canvas, frames, stored_frame: int) -> None:
    """Put a panel's body at the support pose of its stored frame."""
    track = frames.support
    index = min(int(stored_frame), len(track.rotation) - 1)
    drawing.update(canvas, track.rotation_matrices([index])[0], track.translation[index])


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass
