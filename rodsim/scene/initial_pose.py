"""A run's start away from the rest shape, checked against the model before anything
steps: the rest shape turned rigidly (``initial.rotation``, a pendulum's start angle) or a
previous run's stored frame (``initial.from``: chained experiments, restarting from a
settled state). A start far from equilibrium is fine; one the constraints cannot hold,
or a frame of another graph, is refused with one line naming the key and the fix."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rodsim.config.scenario import ScenarioConfig
from rodsim.errors import InputError
from rodsim.rotations import exp_map

# The methods that start from a turned rest shape: the geometrically exact full model.
TURNED_START_METHODS = ("nonlinear_full",)
# ... and from a stored frame: also the modal methods, when the frame is a shape of their
# modes (a frame of a run with the same modes: ``LinearModalStepper.initial_state``).
STORED_START_METHODS = ("nonlinear_full", "modal_warping", "modal_warping_edges",
                        "modal_warping_explicit", "linear_modal")


@dataclass(frozen=True)
class InitialPose:
    """Where a run starts: node positions ``position`` (N, 3) m and node frames
    ``rotation`` (N, 3, 3) (each turning its rest frame), world axes; ``where`` names the
    scenario key (for a method's own refusal)."""

    position: np.ndarray
    rotation: np.ndarray
    where: str = "initial"


def initial_pose(scenario: ScenarioConfig, graph, fixed_dof: np.ndarray
                 ) -> InitialPose | None:
    """The scenario's ``InitialPose`` on ``graph`` with fixed DOFs (N, 6) bool (None
    without ``initial.rotation`` or ``initial.from``). Raises ``InputError`` where the
    method cannot start posed, with a moving support, for a frame of another graph or
    without rotations, and where the pose moves a fixed DOF off its support."""
    config = scenario.initial_turn or scenario.initial_from
    if config is None:
        return None
    where = f"{scenario.source}: {config.key_path}"
    methods = TURNED_START_METHODS if scenario.initial_turn else STORED_START_METHODS
    if scenario.method not in methods:
        raise InputError(f"{where}: method {scenario.method} starts from the rest shape; use "
                         f"method: {' or '.join(methods)}, or drop it")
    if scenario.support is not None:
        raise InputError(f"{where}: a posed start with a moving support is not supported; "
                         "drop support: or this key")
    rest = graph.node_position
    if scenario.initial_turn is not None:
        turn = scenario.initial_turn
        rotation = exp_map(turn.angle * np.asarray(turn.axis))
        center = np.asarray(turn.center, dtype=np.float64)
        pose = InitialPose(position=(rest - center) @ rotation.T + center,
                           rotation=np.repeat(rotation[None], rest.shape[0], axis=0),
                           where=where)
    else:
        pose = _stored_pose(scenario.initial_from, graph, where)
    _check_fixed(pose, rest, fixed_dof, where)
    return pose


def _stored_pose(config, graph, where: str) -> InitialPose:
    """The pose of ``initial.from``'s frame, refusing another graph's trajectory."""
    from rodsim.storage.trajectory_file import read_trajectory

    try:
        stored = read_trajectory(config.file, graph=graph)
    except InputError as error:
        raise InputError(f"{where}: {error}") from None
    if stored.node_rotation is None:
        raise InputError(f"{where}: {config.file.name} stores no rotations; rerun it with "
                         "output.fields [position, rotation]")
    count = stored.time.shape[0]
    if config.time is not None:
        frame = int(np.argmin(np.abs(stored.time - config.time)))
    else:
        frame = -1 if config.frame is None else config.frame
        if not -count <= frame < count:
            raise InputError(f"{where}: frame {frame} is not in {config.file.name} "
                             f"({count} frames); give -{count} .. {count - 1}")
    return InitialPose(position=np.array(stored.node_position[frame], dtype=np.float64),
                       rotation=exp_map(stored.node_rotation[frame]), where=where)


def _check_fixed(pose: InitialPose, rest: np.ndarray, fixed_dof: np.ndarray, where: str):
    """Refuse a pose that moves a fixed position or turns a fixed rotation."""
    size = float(np.linalg.norm(rest.max(axis=0) - rest.min(axis=0))) or 1.0
    turned = np.linalg.norm(pose.rotation - np.eye(3), axis=(1, 2)) > 1e-9
    clamped = np.flatnonzero(fixed_dof[:, 3:].any(axis=1) & turned)
    if clamped.size:
        raise InputError(f"{where}: node {int(clamped[0])} has fixed rotations (clamped), which "
                         "the start would turn off its support; pin it (fix: position) or "
                         "start it unturned")
    moved = pose.position - rest  # only the fixed directions must stay put
    pinned = np.flatnonzero((fixed_dof[:, :3] & (np.abs(moved) > 1e-9 * size)).any(axis=1))
    if pinned.size:
        node = int(pinned[0])
        raise InputError(f"{where}: the start moves fixed node {node} by "
                         f"{np.linalg.norm(moved[node]):.3g} m along its fixed directions; "
                         f"give center: its position {rest[node].tolist()}")
