"""Scenario YAML (``rodsim run`` and ``rodsim render``) as frozen dataclasses, SI units.

``load_scenario(path)`` reads and validates a file; every error is an ``InputError``
naming the file and the key path.

| key | meaning | default |
|---|---|---|
| `method` | `modal_warping`, `..._edges`, `..._explicit`, `linear_modal`, `linear_full` | 1st |
| `time` | `dt` (s) and `duration` (s, whole steps), or `dt` and `steps` | |
| `damping` | Rayleigh `mass` (1/s), `stiffness` (s): C = mass M + stiffness K | `0, 0` |
| `loads.gravity` | `[gx, gy, gz]` (m/s^2), or `{acceleration: [..], profile}` | none |
| `loads.point[]` | `nodes: [..]` or `select:` (as constraints), `force` (N), `torque` (N m) | |
| `...point[].frame` | `world` (fixed direction) or `node` (turns with the node) | `world` |
| `...point[].profile` | time profile multiplying the load (below) | `constant` |
| `initial.velocity[]` | `nodes`/`select` (all), `velocity`, `angular_velocity`, `center` | 0 |
| `initial.rotation` | `{axis, angle (rad), center (m)}`: rest shape turned, nonlinear_full | none |
| `initial.from` | `{file: TRAJ.h5, frame (-1: last) or time (s)}`: a stored frame's shape | none |
| `handles[]` | `nodes`/`select`, own `rotation`/`translation`/`keyframes`; nonlinear_full | none |
| `support.rotation` | `{axis, rate (rad/s), center (m), profile}` of the rigid support | none |
| `support.translation` | `{velocity (m/s), profile}`; combines with `rotation` | none |
| `support.keyframes[]` | `{time (s), position (m), rotation (rad vector)}`, C2 spline | none |
| `support.body` | `{sphere: {radius, center}}`, `{box: {size, center}}` or `{mesh: FILE}` | none |
| `solver` | `iterations`, `tolerance` (warping), `spectral_radius` (linear_full) | `8, 1e-8, .5` |
| `output` | `every` k-th step; `fields`: `position, rotation, velocity`; `energy` | see below |
| `checks` | `energy_factor`: divergence when energy exceeds this times its scale | `1e6` |
| `render` | kept as given for `rodsim render`, which validates it | `{}` |

Profiles: `constant`; `{ramp: {start, duration}}` 0 -> 1 linearly; `{smooth_ramp: {start,
duration}}` the C1 cubic 3s^2 - 2s^3; `{sine: {frequency, phase}}` sin(2 pi f t + phase);
`{pulse: {start, duration}}` 1 inside, 0 outside. Initial velocities: v = velocity +
angular_velocity x (x - center), rotation rates = angular_velocity; later entries win.
Keyframes: the first is `{time: 0}` at rest; the body is at rest at the first and last.
Support body: the shape of the moving body, in world coordinates at rest (t = 0), for
``rodsim render`` to draw with the support's motion. It is kinematic: it does not touch
the rods (no contact). ``mesh`` is an OBJ or OFF file, relative to the scenario's folder.
Output defaults: `every: 1`, `fields: [position, rotation]`, `energy: true`.

Methods: ``modal_warping`` rotates the loads by the end-of-step node frames (solved by
Newton iterations on the modal force), ``modal_warping_explicit`` by the previous step's
frames (the straightforward method, kept for comparison), ``modal_warping_edges`` is
``modal_warping`` with positions stitched edge by edge (keeps rod lengths; see
``rodsim.methods.warping.reconstruct``), ``linear_modal`` uses the same
modes without warping, ``linear_full`` all DOFs with implicit generalized-alpha
(spectral radius 1 is Newmark's average acceleration). A moving ``support`` runs the rod
in the body's frame with its inertial (gravity, translational, Euler, centrifugal and
Coriolis) forces; the trajectory holds world positions. Initial velocities are in world
axes for every method (with a support, taken relative to it at t = 0 by the methods that
compute in its frame).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from rodsim.config.common import ZERO, ProfileConfig, _read_node_choice, _read_profile, _unit
from rodsim.config.motion import HandleConfig, SupportConfig, _read_handles, _read_support
from rodsim.config.reader import Mapping, load_yaml_text
from rodsim.config.structure import NodeSelector, Vector3

# The names rodsim.methods.registry maps to steppers (a test keeps the two equal); the
# first is the default.
METHODS = ("modal_warping", "modal_warping_edges", "modal_warping_explicit", "linear_modal",
           "linear_full", "modal_chain", "nonlinear_full", "modal_exact")
ANALYSES = ("dynamic", "static")
STATIC_METHODS = ("nonlinear_full",)  # the methods with a static solve
FIELDS = ("position", "rotation", "velocity")
FRAMES = ("world", "node")


@dataclass(frozen=True)
class GravityConfig:
    acceleration: Vector3  # m/s^2
    profile: ProfileConfig = ProfileConfig()


@dataclass(frozen=True)
class PointLoadConfig:
    """``force`` (N) and ``torque`` (N m) on every selected node, in the world or node frame."""

    selector: NodeSelector
    force: Vector3
    torque: Vector3
    frame: str
    profile: ProfileConfig
    key_path: str


@dataclass(frozen=True)
class LoadsConfig:
    gravity: GravityConfig | None = None
    point: tuple[PointLoadConfig, ...] = ()


@dataclass(frozen=True)
class DampingConfig:
    """Rayleigh damping C = mass * M + stiffness * K: ``mass`` in 1/s, ``stiffness`` in s."""

    mass: float = 0.0
    stiffness: float = 0.0


@dataclass(frozen=True)
class TimeConfig:
    dt: float  # s
    steps: int

    @property
    def duration(self) -> float:
        return self.dt * self.steps


@dataclass(frozen=True)
class InitialVelocityConfig:
    """v = velocity + angular_velocity x (x - center) on the selected nodes (None: all)."""

    selector: NodeSelector | None
    velocity: Vector3
    angular_velocity: Vector3
    center: Vector3
    key_path: str


@dataclass(frozen=True)
class InitialTurnConfig:
    """``initial.rotation``: the run starts from the rest shape turned by ``angle`` (rad)
    about ``axis`` (unit) through ``center`` (m), a pendulum's start angle."""

    axis: Vector3
    angle: float
    center: Vector3
    key_path: str


@dataclass(frozen=True)
class InitialFromConfig:
    """``initial.from``: the run starts from the positions and rotations of one stored
    frame of a previous run's trajectory ``file`` (``frame`` index, -1 the last, or the
    frame nearest ``time`` s)."""

    file: Path
    frame: int | None
    time: float | None
    key_path: str


@dataclass(frozen=True)
class SolverConfig:
    """``iterations`` and relative ``tolerance`` of modal_warping's implicit force rotation;
    ``spectral_radius`` of linear_full's generalized-alpha (1: no numerical damping)."""

    iterations: int = 8
    tolerance: float = 1e-8
    spectral_radius: float = 0.5


@dataclass(frozen=True)
class OutputConfig:
    every: int = 1
    fields: tuple[str, ...] = ("position", "rotation")
    energy: bool = True


@dataclass(frozen=True)
class ChecksConfig:
    energy_factor: float = 1e6


@dataclass(frozen=True)
class StaticConfig:
    """``analysis: static``: the equilibrium under the loads by load stepping.

    ``increments``: the first load steps (1 / increments each; halved where Newton fails,
    grown back where it converges easily). ``time`` (s): take the loads' profiles and the
    support's pose at this time; None: every load at its full value, supports at rest.
    """

    increments: int = 10
    time: float | None = None


@dataclass(frozen=True)
class ScenarioConfig:
    loads: LoadsConfig
    damping: DampingConfig
    time: TimeConfig | None  # None only with analysis: static
    method: str
    output: OutputConfig
    initial_velocity: tuple[InitialVelocityConfig, ...] = ()
    initial_turn: InitialTurnConfig | None = None
    initial_from: InitialFromConfig | None = None
    support: SupportConfig | None = None
    handles: tuple[HandleConfig, ...] = ()
    solver: SolverConfig = SolverConfig()
    checks: ChecksConfig = ChecksConfig()
    render: dict = field(default_factory=dict, hash=False)
    source: str = "scenario"
    text: str = ""
    analysis: str = "dynamic"
    static: StaticConfig | None = None


# -- readers ------------------------------------------------------------------------------
def _read_loads(node: Mapping | None) -> LoadsConfig:
    if node is None:
        return LoadsConfig()
    gravity = None
    if node.has("gravity"):
        value = node.raw("gravity")
        if isinstance(value, dict):
            spec = node.child("gravity")
            gravity = GravityConfig(spec.take_vector("acceleration"), _read_profile(spec))
            spec.finish()
        else:
            gravity = GravityConfig(node.vector_value("gravity", value))
    points = []
    for item in node.children("point", []):
        selector = _read_node_choice(item, required=True)
        point = PointLoadConfig(
            selector=selector,
            force=item.take_vector("force", ZERO),
            torque=item.take_vector("torque", ZERO),
            frame=item.take_choice("frame", FRAMES, "world"),
            profile=_read_profile(item),
            key_path=item.path,
        )
        item.finish()
        points.append(point)
    node.finish()
    return LoadsConfig(gravity=gravity, point=tuple(points))


def _read_time(node: Mapping) -> TimeConfig:
    dt = node.take_float("dt", positive=True)
    if node.has("duration") == node.has("steps"):
        raise node.error("give exactly one of duration (s) or steps")
    if node.has("steps"):
        steps = node.take_int("steps", minimum=1)
    else:
        duration = node.take_float("duration", positive=True)
        steps = round(duration / dt)
        # 5.0 / 0.0333333333 is 150.0000003: accept such rounding, refuse real remainders.
        if steps < 1 or not math.isclose(steps * dt, duration, rel_tol=1e-6, abs_tol=0.0):
            raise node.error(f"duration {duration:g} s is not a whole number of steps of dt "
                             f"{dt:g} s; make it a multiple of dt or give steps", "duration")
    node.finish()
    return TimeConfig(dt=dt, steps=steps)


def _read_initial(node: Mapping | None, folder: Path
                  ) -> tuple[tuple[InitialVelocityConfig, ...], InitialTurnConfig | None,
                             InitialFromConfig | None]:
    """``initial``: its velocities, its turn of the rest shape and the stored frame it
    starts from (None when absent)."""
    if node is None:
        return (), None, None
    start = None
    if node.has("from"):
        source = node.child("from")
        name = source.take_str("file")
        path = folder / name
        if not path.is_file():
            raise source.error(f"no such file {str(path)!r} (relative to the scenario's "
                               "folder); give a trajectory made by rodsim run", "file")
        if source.has("frame") and source.has("time"):
            raise source.error("give frame or time, not both")
        start = InitialFromConfig(
            file=path, frame=source.take_int("frame", None) if source.has("frame") else None,
            time=(source.take_float("time", nonnegative=True) if source.has("time")
                  else None),
            key_path=source.path)
        source.finish()
    turn = None
    rotation = node.child("rotation", None)
    if rotation is not None:
        turn = InitialTurnConfig(axis=_unit(rotation, "axis"),
                                 angle=rotation.take_float("angle"),
                                 center=rotation.take_vector("center", ZERO),
                                 key_path=rotation.path)
        rotation.finish()
        if start is not None:
            raise node.error("give rotation or from, not both")
    entries = []
    for item in node.children("velocity", []):
        entries.append(InitialVelocityConfig(
            selector=_read_node_choice(item, required=False),
            velocity=item.take_vector("velocity", ZERO),
            angular_velocity=item.take_vector("angular_velocity", ZERO),
            center=item.take_vector("center", ZERO),
            key_path=item.path,
        ))
        item.finish()
    node.finish()
    return tuple(entries), turn, start


def _read_output(node: Mapping | None) -> OutputConfig:
    if node is None:
        return OutputConfig()
    fields = node.raw("fields", list(OutputConfig.fields))
    if not isinstance(fields, list) or not fields:
        raise node.error(f"must be a non-empty list of {', '.join(FIELDS)}, got {fields!r}",
                         "fields")
    for name in fields:
        if name not in FIELDS:
            raise node.error(f"unknown field {name!r}; choose from {', '.join(FIELDS)}",
                             "fields")
    if "position" not in fields:
        raise node.error("must include position (every trajectory stores positions)", "fields")
    config = OutputConfig(every=node.take_int("every", 1, minimum=1),
                          fields=tuple(dict.fromkeys(fields)),
                          energy=node.take_bool("energy", True))
    node.finish()
    return config


def _read_solver(node: Mapping | None) -> SolverConfig:
    if node is None:
        return SolverConfig()
    config = SolverConfig(
        iterations=node.take_int("iterations", 8, minimum=1, maximum=100),
        tolerance=node.take_float("tolerance", 1e-8, positive=True),
        spectral_radius=node.take_float("spectral_radius", 0.5, minimum=0.0, maximum=1.0))
    node.finish()
    return config


def _read_checks(node: Mapping | None) -> ChecksConfig:
    if node is None:
        return ChecksConfig()
    config = ChecksConfig(energy_factor=node.take_float("energy_factor", 1e6, positive=True))
    node.finish()
    return config


def _read_static(node: Mapping | None) -> StaticConfig:
    if node is None:
        return StaticConfig()
    config = StaticConfig(increments=node.take_int("increments", 10, minimum=1, maximum=10000),
                          time=(node.take_float("time", nonnegative=True)
                                if node.has("time") else None))
    node.finish()
    return config


def _read_damping(node: Mapping | None) -> DampingConfig:
    if node is None:
        return DampingConfig()
    config = DampingConfig(mass=node.take_float("mass", 0.0, nonnegative=True),
                           stiffness=node.take_float("stiffness", 0.0, nonnegative=True))
    node.finish()
    return config


def load_scenario(path: str | Path) -> ScenarioConfig:
    """Read and validate a scenario YAML file."""
    path = Path(path)
    text, data = load_yaml_text(path)
    root = Mapping(data, source=path.name)
    render = root.raw("render", {})
    if not isinstance(render, dict):
        raise root.error("must be a mapping of render settings", "render")
    analysis = root.take_choice("analysis", ANALYSES, "dynamic")
    static = None
    if analysis == "static":
        static = _read_static(root.child("static", None))
    elif root.has("static"):
        raise root.error("is read only with analysis: static; add analysis: static or "
                         "remove it", "static")
    method = root.take_choice("method", METHODS, "modal_warping")
    if analysis == "static" and method not in STATIC_METHODS:
        raise root.error(f"method {method} has no static solve; use method: "
                         f"{' or '.join(STATIC_METHODS)} with analysis: static", "analysis")
    initial_velocity, initial_turn, initial_from = _read_initial(root.child("initial", None),
                                                                 path.parent)
    if analysis == "static" and (initial_turn or initial_from):
        raise root.error("a static analysis loads the rest shape; drop initial.rotation and "
                         "initial.from, or use analysis: dynamic", "initial")
    handles = _read_handles(root.children("handles", []))
    if analysis == "static" and handles:
        raise root.error("handles move in time; drop them for analysis: static, or use "
                         "analysis: dynamic", "handles")
    config = ScenarioConfig(
        loads=_read_loads(root.child("loads", None)),
        damping=_read_damping(root.child("damping", None)),
        time=(_read_time(root.child("time")) if analysis == "dynamic" or root.has("time")
              else None),
        method=method,
        output=_read_output(root.child("output", None)),
        initial_velocity=initial_velocity,
        initial_turn=initial_turn,
        initial_from=initial_from,
        support=_read_support(root.child("support", None), path.parent),
        handles=handles,
        solver=_read_solver(root.child("solver", None)),
        checks=_read_checks(root.child("checks", None)),
        render=render,
        source=path.name,
        text=text,
        analysis=analysis,
        static=static,
    )
    root.finish()
    return config
