"""Error metrics of a trajectory against a reference: pure functions, arrays in, SI units.

Positions are entity-first: a trajectory's node positions are (T, N, 3) m, a frame's
(N, 3) m, a tip signal (T, 3) m; times (T,) s. Lengths are divided by the rod length L
so that errors read "per cent of the length". Chains (a single rod) are compared by
arc length, so a run with 32 nodes can be measured against a reference with 65 or 201
points: both are resampled at the same fractions of their rest arc length.

- ``tip_error``, ``rms``: the distance of the tip from the reference tip, / L.
- ``centreline_rms``: the RMS distance of two centrelines sampled at the same arc
  fractions, / L.
- ``edge_length_change``: max |l_e(t) / l_e(0) - 1| over edges, per frame (an exact
  method keeps the lengths of an inextensible rod; the closed-form warp shortens them).
- ``dominant_frequency``: the frequency of an oscillating signal from its upward zero
  crossings (linearly interpolated), over whole periods.
- ``tail_swing``: how far a signal still moves over the end of a run, / L (settledness).
- ``energy_excess``: how far the mechanical energy rises above what the loads put in.
- ``node_metrics``: any graph against a reference run on the same graph (a
  ``nonlinear_full`` run): node distances over the rest bounding-box diagonal and over
  the reference's largest displacement, settled and over time, and the node frames'
  rotation error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


# -- geometry of chains -----------------------------------------------------------------------
def arc_fractions(rest: np.ndarray) -> np.ndarray:
    """(N,) cumulative arc length of the polyline ``rest`` (N, 3) m, divided by its total."""
    steps = np.linalg.norm(np.diff(rest, axis=0), axis=1)
    cumulative = np.concatenate([[0.0], np.cumsum(steps)])
    if cumulative[-1] <= 0.0:
        raise ValueError("a chain of zero length has no arc-length parametrisation")
    return cumulative / cumulative[-1]


def is_chain(edge_nodes: np.ndarray, node_count: int) -> bool:
    """True when the edges (E, 2) join nodes 0-1-2-...-(N-1) in order (one rod, in order)."""
    if edge_nodes.shape[0] != node_count - 1:
        return False
    ordered = np.sort(edge_nodes, axis=1)
    ordered = ordered[np.argsort(ordered[:, 0])]
    return bool(np.array_equal(ordered, np.column_stack([np.arange(node_count - 1),
                                                         np.arange(1, node_count)])))


def resample_chain(positions: np.ndarray, fractions: np.ndarray,
                   at: np.ndarray) -> np.ndarray:
    """Positions (..., N, 3) of a chain whose nodes lie at rest arc ``fractions`` (N,),
    linearly interpolated at the fractions ``at`` (P,) in [0, 1]: (..., P, 3)."""
    index = np.clip(np.searchsorted(fractions, at, side="right") - 1, 0, fractions.size - 2)
    span = fractions[index + 1] - fractions[index]
    weight = ((at - fractions[index]) / span)[:, None]
    return (1.0 - weight) * positions[..., index, :] + weight * positions[..., index + 1, :]


def interpolate_in_time(time: np.ndarray, values: np.ndarray, at: np.ndarray) -> np.ndarray:
    """``values`` (T, ...) sampled at increasing ``time`` (T,) s, linearly interpolated at
    ``at`` (S,) s inside [time[0], time[-1]]: (S, ...)."""
    if at.size and (at[0] < time[0] - 1e-9 * abs(time[-1]) or
                    at[-1] > time[-1] + 1e-9 * abs(time[-1])):
        raise ValueError(f"times {at[0]:g} to {at[-1]:g} s lie outside the reference's "
                         f"{time[0]:g} to {time[-1]:g} s")
    index = np.clip(np.searchsorted(time, at, side="right") - 1, 0, max(time.size - 2, 0))
    if time.size == 1:
        return np.repeat(values[:1], at.size, axis=0)
    span = time[index + 1] - time[index]
    weight = np.clip((at - time[index]) / span, 0.0, 1.0)
    weight = weight.reshape(weight.shape + (1,) * (values.ndim - 1))
    return (1.0 - weight) * values[index] + weight * values[index + 1]


# -- distances ----------------------------------------------------------------------------------
def tip_error(tip: np.ndarray, reference_tip: np.ndarray, length: float) -> np.ndarray:
    """|tip - reference| / L for tips (..., 3) m: (...,)."""
    return np.linalg.norm(tip - reference_tip, axis=-1) / length


def rms(values: np.ndarray) -> float:
    """Root mean square of all entries."""
    return float(np.sqrt(np.mean(np.square(values))))


def centreline_rms(curve: np.ndarray, reference: np.ndarray, length: float) -> float:
    """RMS over points (and frames) of |curve - reference| / L, both (..., P, 3) m."""
    return rms(np.linalg.norm(curve - reference, axis=-1)) / length


def edge_length_change(positions: np.ndarray, edge_nodes: np.ndarray) -> np.ndarray:
    """(T,) max over edges of |l_e(t) / l_e(rest) - 1|; rest is frame 0 of ``positions``
    (T, N, 3) m; ``edge_nodes`` (E, 2)."""
    chords = positions[:, edge_nodes[:, 1]] - positions[:, edge_nodes[:, 0]]
    lengths = np.linalg.norm(chords, axis=-1)
    return np.max(np.abs(lengths / lengths[0] - 1.0), axis=1)


def tail_swing(time: np.ndarray, signal: np.ndarray, length: float, *,
               window: float) -> float:
    """Size (/ L) of the box that ``signal`` (T, 3) m sweeps over the last ``window`` s:
    0 for a settled run."""
    tail = signal[time >= time[-1] - window]
    return float(np.linalg.norm(tail.max(axis=0) - tail.min(axis=0))) / length


# -- frequency ------------------------------------------------------------------------------------
def dominant_frequency(time: np.ndarray, signal: np.ndarray) -> float:
    """Frequency (Hz) of ``signal`` (T,) or (T, 3) m from its upward zero crossings.

    A vector signal is first projected on its direction of largest variance; the mean is
    removed. The crossings are found by linear interpolation between samples and the
    frequency is (crossings - 1) / (last - first crossing time), i.e. over whole periods.
    NaN when there are fewer than two upward crossings.
    """
    values = np.asarray(signal, dtype=float)
    if values.ndim == 2:
        centred = values - values.mean(axis=0)
        direction = np.linalg.svd(centred, full_matrices=False)[2][0]
        values = centred @ direction
    values = values - values.mean()
    upward = np.flatnonzero((values[:-1] < 0.0) & (values[1:] >= 0.0))
    if upward.size < 2:
        return math.nan
    fraction = -values[upward] / (values[upward + 1] - values[upward])
    crossings = time[upward] + fraction * (time[upward + 1] - time[upward])
    return float((crossings.size - 1) / (crossings[-1] - crossings[0]))


# -- energy ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class EnergyCheck:
    """How far a run's mechanical energy rose above the work of its loads.

    Attributes:
        excess: max over frames of (E_mech(t) - E_mech(0) - W(t)), J; <= 0 for a run that
            makes no energy (damping only removes it).
        scale: the size of the energies involved, max |E_mech| + max |W|, J.
    """

    excess: float
    scale: float

    @property
    def relative_excess(self) -> float:
        """``excess / scale`` (0 when nothing moves)."""
        return self.excess / self.scale if self.scale > 0.0 else 0.0


def energy_excess(mechanical: np.ndarray, work: np.ndarray) -> EnergyCheck:
    """Energy check of mechanical energies (T,) J (kinetic + strain) against the work
    done on the system (T,) J, both per stored frame, frame 0 the start."""
    excess = mechanical - mechanical[0] - (work - work[0])
    scale = float(np.max(np.abs(mechanical)) + np.max(np.abs(work)))
    return EnergyCheck(excess=float(np.max(excess)), scale=scale)


def unwrapped_rotations(rotations: np.ndarray, axis: int = 0) -> np.ndarray:
    """Rotation vectors (..., 3) made continuous along ``axis``: each vector, a rotation by
    |w| about w / |w|, replaced by the equivalent one (|w| + 2 pi k) along the same axis
    nearest its predecessor's.

    Along time (axis 0 of (T, P, 3)): a method that stores vectors of at most pi (a
    frame's rotation, as modal_chain does) then gives the accumulated turn of a node
    turning about a fixed axis, 10 turns and not 10 turns modulo one, where it turns less
    than pi from one stored frame to the next. Along a path of nodes from a clamped one
    (axis 1 of (T, N, 3), the nodes in the path's order) it needs only neighbours less
    than pi apart, however far a frame turns from the one before (a sudden end torque on
    the paper rod turns its tip by up to pi between frames: its 72 Hz torsion mode at 30
    frames/s)."""
    out = np.moveaxis(np.array(rotations, dtype=np.float64), axis, 0)
    for t in range(1, out.shape[0]):
        angle = np.linalg.norm(out[t], axis=-1)
        turning = angle > 0.0
        direction = np.where(turning[..., None],
                             out[t] / np.where(turning, angle, 1.0)[..., None], 0.0)
        along = np.einsum("...k,...k->...", direction, out[t - 1])
        k = np.round((along - angle) / (2.0 * np.pi))
        out[t] = np.where(turning[..., None], (angle + 2.0 * np.pi * k)[..., None] * direction,
                          out[t])
    return np.moveaxis(out, 0, axis)


def point_load_work(positions: np.ndarray, rotations: np.ndarray | None, nodes: np.ndarray,
                    force: np.ndarray, torque: np.ndarray, *,
                    path: np.ndarray | None = None) -> np.ndarray:
    """(T,) work (J) of constant dead loads on ``nodes`` (P,): ``force`` (P, 3) N through the
    displacements of ``positions`` (T, N, 3) m from frame 0, plus ``torque`` (P, 3) N m
    through the rotation vectors (T, N, 3) rad, made continuous (``unwrapped_rotations``;
    exact for rotation about a fixed axis): along ``path`` (nodes from a clamped one, which
    never turns, through every loaded node) where given, else in time."""
    moved = positions[:, nodes] - positions[:1, nodes]
    work = np.einsum("tpk,pk->t", moved, force)
    if rotations is not None and np.any(torque):
        if path is None:
            turns = unwrapped_rotations(rotations[:, nodes])
        else:
            along = unwrapped_rotations(rotations[:, path], axis=1)
            place = {int(node): index for index, node in enumerate(path)}
            turns = along[:, [place[int(node)] for node in nodes]]
        work = work + np.einsum("tpk,pk->t", turns - turns[:1], torque)
    return work


# -- whole comparisons --------------------------------------------------------------------------
def rod_length(rest: np.ndarray, edge_nodes: np.ndarray) -> float:
    """L (m): the total edge length of a chain, else the rest bounding-box diagonal."""
    if is_chain(edge_nodes, rest.shape[0]):
        return float(np.sum(np.linalg.norm(rest[edge_nodes[:, 1]] - rest[edge_nodes[:, 0]],
                                           axis=1)))
    return float(np.linalg.norm(rest.max(axis=0) - rest.min(axis=0)))


def intrinsic_metrics(time: np.ndarray, positions: np.ndarray, edge_nodes: np.ndarray, *,
                      length: float) -> dict[str, float]:
    """What needs no reference: edge length change (max over the run and at its end) and
    the tip's (last node's) swing over the last fifth of the run, / L."""
    change = edge_length_change(positions, edge_nodes)
    window = 0.2 * (time[-1] - time[0])
    return {"edge_length_change_max": float(change.max()),
            "edge_length_change_final": float(change[-1]),
            "tail_swing": tail_swing(time, positions[:, -1], length, window=window)}


def static_metrics(positions: np.ndarray, reference: np.ndarray, *, length: float,
                   reference_fractions: np.ndarray | None = None) -> dict[str, float]:
    """The last frame of a chain's ``positions`` (T, N, 3) m against a settled reference
    centreline (P, 3) m at rest arc fractions ``reference_fractions`` (P,) (default: evenly
    spaced): settled tip error and centreline RMS, / L."""
    final = positions[-1]
    fractions = (np.linspace(0.0, 1.0, reference.shape[0]) if reference_fractions is None
                 else reference_fractions)
    curve = resample_chain(final, arc_fractions(positions[0]), fractions)
    return {"settled_tip_error": float(tip_error(final[-1], reference[-1], length)),
            "centreline_rms_error": centreline_rms(curve, reference, length)}


def trajectory_metrics(time: np.ndarray, positions: np.ndarray, reference_time: np.ndarray,
                       reference_positions: np.ndarray, *, length: float,
                       chain: bool) -> dict[str, float]:
    """A run against a reference trajectory, both starting at rest at frame 0.

    ``positions`` (T, N, 3) m at ``time`` (T,) s; ``reference_positions`` (R, M, 3) m at
    ``reference_time`` (R,) s. The reference is interpolated at the run's times inside its
    time range and, for chains (``chain``) with M != N, at the run's rest arc fractions;
    otherwise the nodes must correspond one to one. Returns the settled (last common
    time) tip error and centreline RMS, their RMS over time, / L, the tip's dominant
    frequencies (Hz) and their relative difference (run / reference - 1).
    """
    if not chain and reference_positions.shape[1] != positions.shape[1]:
        raise ValueError(f"the reference has {reference_positions.shape[1]} nodes and the run "
                         f"{positions.shape[1]}; only single rods can be compared by arc length")
    if reference_positions.shape[1] != positions.shape[1]:
        reference_positions = resample_chain(reference_positions,
                                             arc_fractions(reference_positions[0]),
                                             arc_fractions(positions[0]))
    inside = time <= reference_time[-1] * (1 + 1e-12) + 1e-12
    time, positions = time[inside], positions[inside]
    reference = interpolate_in_time(reference_time, reference_positions, time)
    tip = tip_error(positions[:, -1], reference[:, -1], length)
    frequency = dominant_frequency(time, positions[:, -1])
    reference_frequency = dominant_frequency(time, reference[:, -1])
    return {"settled_tip_error": float(tip[-1]),
            "tip_rms_error": rms(tip),
            "centreline_rms_error": centreline_rms(positions[-1], reference[-1], length),
            "centreline_rms_time_error": centreline_rms(positions, reference, length),
            "compared_until_s": float(time[-1]),
            "frequency_hz": frequency, "reference_frequency_hz": reference_frequency,
            "frequency_error": frequency / reference_frequency - 1.0}


def rotation_angle(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """(...) angle (rad) of R(first)^T R(second) for rotation vectors (..., 3): how far two
    node frames are apart, whatever the branch of their rotation vectors."""
    from rodsim.rotations import exp_map

    shape = first.shape[:-1]
    a = exp_map(first.reshape(-1, 3))
    b = exp_map(second.reshape(-1, 3))
    cosine = 0.5 * (np.einsum("nij,nij->n", a, b) - 1.0)
    return np.arccos(np.clip(cosine, -1.0, 1.0)).reshape(shape)


def node_metrics(time: np.ndarray, positions: np.ndarray, reference_time: np.ndarray,
                 reference_positions: np.ndarray, *, rotations: np.ndarray | None = None,
                 reference_rotations: np.ndarray | None = None) -> dict[str, float]:
    """A run against a reference on the same graph, node by node.

    ``positions`` (T, N, 3) m at ``time`` (T,) s, ``reference_positions`` (R, N, 3) m at
    ``reference_time`` (R,) s, interpolated at the run's times inside its range; both start
    at rest at frame 0. Scales: D, the rest bounding-box diagonal, and U, the largest node
    displacement of the reference over the compared times. Returns at the last common time
    (settled) the largest and RMS node distance over D and the largest over U; over time
    the RMS over frames of each frame's largest distance over U; with both rotations
    (T, N, 3) and (R, N, 3) rad, the largest angle between node frames (rad), settled and
    over the run (rotation vectors are not interpolated: only common frame times count).
    """
    if reference_positions.shape[1] != positions.shape[1]:
        raise ValueError(f"the reference has {reference_positions.shape[1]} nodes and the run "
                         f"{positions.shape[1]}; a node comparison needs the same graph")
    inside = time <= reference_time[-1] * (1 + 1e-12) + 1e-12
    time, positions = time[inside], positions[inside]
    reference = interpolate_in_time(reference_time, reference_positions, time)
    rest = reference_positions[0]
    diagonal = float(np.linalg.norm(rest.max(axis=0) - rest.min(axis=0)))
    displacement = float(np.linalg.norm(reference - rest, axis=-1).max())
    distance = np.linalg.norm(positions - reference, axis=-1)  # (T, N)
    scale = displacement if displacement > 0 else math.nan
    result = {
        "node_error_max_diagonal": float(distance[-1].max() / diagonal),
        "node_error_rms_diagonal": float(np.sqrt(np.mean(distance[-1] ** 2)) / diagonal),
        "node_error_max_displacement": float(distance[-1].max() / scale),
        "node_error_time_rms_displacement": float(np.sqrt(np.mean(distance.max(axis=1) ** 2))
                                                  / scale),
        "reference_displacement_max_m": displacement,
        "compared_until_s": float(time[-1]),
    }
    if rotations is not None and reference_rotations is not None:
        rotations = rotations[inside]
        common = np.flatnonzero(np.isclose(time[:, None], reference_time[None, :],
                                           rtol=0, atol=1e-9).any(axis=1))
        match = np.argmin(np.abs(reference_time[None, :] - time[common, None]), axis=1)
        angle = rotation_angle(rotations[common], reference_rotations[match])
        if angle.size:
            result["rotation_error_max_rad"] = float(angle[-1].max())
            result["rotation_error_time_max_rad"] = float(angle.max())
    return result


def frequency_metrics(time: np.ndarray, positions: np.ndarray,
                      reference_frequency: float) -> dict[str, float]:
    """The tip's dominant frequency (Hz) against ``reference_frequency`` (Hz)."""
    frequency = dominant_frequency(time, positions[:, -1])
    return {"frequency_hz": frequency, "reference_frequency_hz": float(reference_frequency),
            "frequency_error": frequency / reference_frequency - 1.0}


def twist_metrics(positions: np.ndarray, rotations: np.ndarray, axis: np.ndarray,
                  reference_twist: float, *, length: float) -> dict[str, float]:
    """Settled twist of the tip about the rod ``axis`` (3,) unit, read from its rotation
    vector (unwrapped, so several turns count), against ``reference_twist`` (rad); and how
    far the tip left the straight rest axis, / L (a pure twist keeps the rod straight)."""
    twist = float(rotations[-1, -1] @ axis)
    return {"twist_rad": twist, "reference_twist_rad": float(reference_twist),
            "twist_error": abs(twist - reference_twist) / abs(reference_twist),
            "settled_tip_error": float(tip_error(positions[-1, -1], positions[0, -1], length))}
