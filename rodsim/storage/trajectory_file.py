"""The trajectory HDF5 file (``rodsim run``).

Layout (schema 2; schema 1 files, without ``/support``, are still read)::

    /time               (T,) float64  s
    /node/position      (T, N, 3) float64  m, world positions
    /node/rotation      (T, N, 3) float64  rad, rotation vectors (axis * angle) of node frames
    /node/velocity      (T, N, 3) float64  m/s (only when the scenario stores it)
    /energy/<name>      (T,) float64  J: kinetic, strain, gravity, work, ...
    /support/...        the moving support's pose per frame and its body to draw, when the
                        scenario has a support (``rodsim.storage.support_record``)
    root attrs          kind="trajectory", schema_version, method, kernels (the code it
                        stepped with: numpy, numba, python), mode_count, dt, steps,
                        wall_time_s and cpu_time_s (the time-stepping loop only: wall
                        time and its thread's CPU time, each less the time spent
                        storing frames), complete (bool), status,
                        graph_digest, modes_digest, scenario_text, rodsim_version, created

Frames are appended as the run goes (datasets grow along T), into a partial file
``.TRAJ.h5.<random>.partial`` beside the output that is renamed onto it when the writer
closes. ``complete`` is False when the run stopped early (divergence, interruption); such
a file still holds every frame stored before the stop.

Checkpoints (``rodsim run --resume``)::

    /checkpoint/slot<k>        k = 0, 1, written in turn; attrs sequence, frame_count,
                               digest (sha256 of the slot's datasets, frame_count, sequence)
        step, start_energy, unconverged_steps, iteration_count, wall_time_s,
        cpu_time_s             scalars (cpu_time_s absent in checkpoints written before
                               it was added: read as NaN)
        state/<field>          the ``methods.base.State`` fields (absent where None)

A checkpoint is written after the frames of its step, every few seconds and when a run
is interrupted, and the file is flushed after it. Of the two slots the newest whose digest
holds is used, so a process killed while writing one falls back to the other; a resumed run
drops the frames stored after its checkpoint. The writer holds an exclusive ``flock`` on
its partial file, so ``--resume`` can tell a live run's file from a killed one's.
"""

from __future__ import annotations

import contextlib
import fcntl
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rodsim.storage import support_record
from rodsim.storage.common import (
    check_seal,
    check_writable_output,
    digest_arrays,
    make_temporary,
    open_input,
    seal,
    write_provenance,
)

KIND = "trajectory"
SCHEMA_VERSION = 2  # 2: /support (pose per frame, body)
OLDEST_READ = 1  # the oldest schema read_trajectory and open_trajectory accept
MADE_BY = "rodsim run"
PARTIAL_SUFFIX = ".partial"
CHECKPOINT_SCALARS = ("step", "start_energy", "unconverged_steps", "iteration_count",
                      "wall_time_s", "cpu_time_s")
OPTIONAL_SCALARS = ("cpu_time_s",)  # added later: a checkpoint without it still resumes
# Root attributes that must match for a run to be continued by --resume.
RESUME_KEYS = ("method", "dt", "steps", "every", "graph_digest", "modes_digest",
               "scenario_text")


def partial_files(path: str | Path) -> list[Path]:
    """The partial files of runs writing (or killed while writing) ``path``, newest first."""
    path = Path(path)
    found = path.parent.glob(f".{path.name}.*{PARTIAL_SUFFIX}")
    return sorted(found, key=lambda p: p.stat().st_mtime, reverse=True)


def _try_lock(path: Path) -> int | None:
    """An fd holding an exclusive flock on ``path``, or None when another process holds it."""
    try:
        fd = os.open(path, os.O_RDWR)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


def remove_stale_partials(path: str | Path) -> int:
    """Delete partial files of ``path`` that no live run holds; returns how many."""
    removed = 0
    for partial in partial_files(path):
        fd = _try_lock(partial)
        if fd is not None:
            partial.unlink(missing_ok=True)
            os.close(fd)
            removed += 1
    return removed


class TrajectoryWriter:
    """Append frames of a run to a new trajectory file.

    Use as a context manager. ``close(complete=...)`` (or leaving the block) flushes the
    file and renames it onto ``path``; an exception inside the block removes the
    temporary file and leaves an existing ``path`` untouched, unless ``keep_partial``
    was called first (then the partial file is kept, marked incomplete).

    ``support``: True or a ``support_record.SupportBody`` stores the support's pose with
    every frame (``append(..., support=pose)``) and the body, if one is given.
    """

    def __init__(self, path: str | Path, *, node_count: int, fields: tuple[str, ...] = (
            "position", "rotation"), energies: tuple[str, ...] = (), attributes: dict,
            resume: ResumePoint | None = None,
            support: bool | support_record.SupportBody = False) -> None:
        import shutil

        import h5py

        self.path = check_writable_output(path)
        self._lock = None
        if resume is not None and resume.source != self.path:
            # A killed run's partial file: ours now (its lock is held by resume).
            self.temporary, self._lock = resume.source, resume.take_lock()
        else:
            while True:
                handle, self.temporary = make_temporary(self.path, suffix=PARTIAL_SUFFIX)
                # Another run's remove_stale_partials may take the new file for a killed
                # run's between its creation and the lock (and hold or remove it): then
                # make another.
                try:
                    fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    if os.fstat(handle).st_nlink > 0:
                        break
                except BlockingIOError:
                    pass
                os.close(handle)
            self._lock = handle
            if resume is not None:  # the output itself stays untouched until we finish
                shutil.copyfile(resume.source, self.temporary)
        chunk_frames = max(1, min(64, (1 << 20) // max(1, node_count * 24)))
        self.fields = fields
        self.energies = energies
        self.support = support is not False
        self._sequence = 0
        try:
            # locking=False: the flock above marks the file as ours (HDF5's own would clash)
            if resume is None:
                self.h5 = h5py.File(self.temporary, "w", locking=False)
                write_provenance(self.h5, kind=KIND, schema_version=SCHEMA_VERSION,
                                 complete=False, status="running", **attributes)
                self.h5.create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8",
                                       chunks=(1024,))
                for name in fields:
                    self.h5.create_dataset(f"node/{name}", shape=(0, node_count, 3),
                                           maxshape=(None, node_count, 3), dtype="f8",
                                           chunks=(chunk_frames, node_count, 3))
                for name in energies:
                    self.h5.create_dataset(f"energy/{name}", shape=(0,), maxshape=(None,),
                                           dtype="f8", chunks=(1024,))
                if self.support:
                    support_record.create(self.h5, None if support is True else support)
                self.frame_count = 0
            else:
                self.h5 = h5py.File(self.temporary, "r+", locking=False)
                self.frame_count = resume.frame_count
                self._sequence = resume.sequence
                for dataset in self._datasets():  # drop frames stored after the checkpoint
                    dataset.resize((self.frame_count, *dataset.shape[1:]))
                self.h5.attrs["complete"] = False
                self.h5.attrs["status"] = "running"
            self.h5.flush()  # readable from the start, even if the process is killed
        except BaseException:
            self._release(remove=True)
            raise
        self._keep_partial = False
        self._buffer_size = chunk_frames
        self._buffer_count = 0
        self._buffer_time = np.empty(chunk_frames)
        self._buffer = {name: np.empty((chunk_frames, node_count, 3)) for name in fields}
        self._buffer_energy = {name: np.empty(chunk_frames) for name in energies}
        self._buffer_pose = {name: np.empty((chunk_frames, 3)) for name in (
            support_record.POSE_NAMES if self.support else ())}

    def append(self, time: float, *, energy: dict[str, float] | None = None,
               support: tuple[np.ndarray, np.ndarray] | None = None,
               **arrays: np.ndarray) -> None:
        """Store one frame: ``arrays`` maps each field name to its (N, 3) array;
        ``support`` is the support's (rotation vector, translation) (``pose_of``), given
        when the writer stores a support.

        Frames are copied into a buffer of one HDF5 chunk and written a chunk at a time
        (a resize and write per frame costs more than a fast step); ``flush`` and
        ``close`` write what is buffered.
        """
        if self._buffer_count == self._buffer_size:
            self._write_buffer()
        slot = self._buffer_count
        self._buffer_time[slot] = time
        for name in self.fields:
            self._buffer[name][slot] = arrays[name]
        for name in self.energies:
            self._buffer_energy[name][slot] = (energy or {})[name]
        if self.support:
            for name, value in zip(support_record.POSE_NAMES, support, strict=True):
                self._buffer_pose[name][slot] = value
        self._buffer_count += 1
        self.frame_count += 1

    def _write_buffer(self) -> None:
        count = self._buffer_count
        if not count:
            return
        start = self.frame_count - count
        stop = self.frame_count
        self.h5["time"].resize((stop,))
        self.h5["time"][start:stop] = self._buffer_time[:count]
        for name in self.fields:
            dataset = self.h5[f"node/{name}"]
            dataset.resize((stop, *dataset.shape[1:]))
            dataset[start:stop] = self._buffer[name][:count]
        for name in self.energies:
            dataset = self.h5[f"energy/{name}"]
            dataset.resize((stop,))
            dataset[start:stop] = self._buffer_energy[name][:count]
        for name, buffer in self._buffer_pose.items():
            dataset = self.h5[name]
            dataset.resize((stop, 3))
            dataset[start:stop] = buffer[:count]
        self._buffer_count = 0

    def _datasets(self):
        yield self.h5["time"]
        for name in self.fields:
            yield self.h5[f"node/{name}"]
        for name in self.energies:
            yield self.h5[f"energy/{name}"]
        for name in support_record.POSE_NAMES if self.support else ():
            yield self.h5[name]

    def checkpoint(self, checkpoint) -> None:
        """Store a ``simulate.Checkpoint`` taken after the frames appended so far, in the
        older of the two slots, and flush the file."""
        self._write_buffer()
        arrays = _checkpoint_arrays(checkpoint)
        sequence = self._sequence + 1
        name = f"checkpoint/slot{sequence % 2}"
        if name in self.h5:
            del self.h5[name]
        group = self.h5.create_group(name)
        for key, value in arrays.items():
            group[key] = value
        group.attrs["sequence"] = sequence
        group.attrs["frame_count"] = self.frame_count
        group.attrs["digest"] = _slot_digest(arrays, self.frame_count, sequence)
        self._sequence = sequence
        self.h5.flush()

    def set_attributes(self, **attributes) -> None:
        for name, value in attributes.items():
            self.h5.attrs[name] = value

    def flush(self) -> None:
        self._write_buffer()
        self.h5.flush()

    def keep_partial(self, status: str) -> None:
        """Keep what was stored when the block ends by an exception (marked incomplete)."""
        self._keep_partial = True
        self.h5.attrs["status"] = status

    def close(self, *, complete: bool, status: str = "complete") -> None:
        if self.h5.id.valid:
            try:
                self._write_buffer()
                if complete and "checkpoint" in self.h5:
                    del self.h5["checkpoint"]
                self.h5.attrs["complete"] = complete
                self.h5.attrs["status"] = status
                self.h5.close()
                seal(self.temporary)
                os.replace(self.temporary, self.path)
            except BaseException:  # e.g. a full disk: leave nothing half-written behind
                self.discard()
                raise
            self._release(remove=False)

    def discard(self) -> None:
        if self.h5.id.valid:
            self.h5.close()
        self._release(remove=True)

    def _release(self, *, remove: bool) -> None:
        if remove:
            self.temporary.unlink(missing_ok=True)
        if self._lock is not None:
            os.close(self._lock)
            self._lock = None

    def __enter__(self) -> TrajectoryWriter:
        return self

    def __exit__(self, exc_type, exc, traceback) -> None:
        if exc_type is None:
            self.close(complete=True)
        elif self._keep_partial:
            self.close(complete=False, status=str(self.h5.attrs["status"]))
        else:
            self.discard()


def _checkpoint_arrays(checkpoint) -> dict[str, np.ndarray]:
    """The datasets of a checkpoint slot: scalars as 0-d arrays, ``state/<field>``."""
    from dataclasses import fields

    arrays = {name: np.asarray(getattr(checkpoint, name),
                               dtype=np.float64 if name.endswith(("_energy", "_s")) else np.int64)
              for name in CHECKPOINT_SCALARS}
    for item in fields(checkpoint.state):
        value = getattr(checkpoint.state, item.name)
        if value is not None:
            arrays[f"state/{item.name}"] = np.asarray(value, dtype=np.float64)
    return arrays


def _slot_digest(arrays: dict, frame_count: int, sequence: int) -> str:
    return digest_arrays({**arrays, "frame_count": np.int64(frame_count),
                          "sequence": np.int64(sequence)})


def _read_slot(group, frame_limit: int):
    """(sequence, frame_count, Checkpoint) of a slot, or None when it is torn or corrupt."""
    from rodsim.methods.base import State
    from rodsim.simulate import Checkpoint

    try:
        arrays = {name: group[name][()] for name in CHECKPOINT_SCALARS
                  if name in group or name not in OPTIONAL_SCALARS}
        arrays.update({f"state/{name}": data[()] for name, data in group["state"].items()})
        sequence, frame_count = int(group.attrs["sequence"]), int(group.attrs["frame_count"])
        digest = str(group.attrs["digest"])
    except (KeyError, OSError, ValueError, TypeError):
        return None
    if digest != _slot_digest({k: np.asarray(v) for k, v in arrays.items()}, frame_count,
                              sequence) or not 0 < frame_count <= frame_limit:
        return None
    state = {name.removeprefix("state/"): value for name, value in arrays.items()
             if name.startswith("state/")}
    state["time"], state["work"] = float(state["time"]), float(state.get("work", 0.0))
    try:
        checkpoint = Checkpoint(
            step=int(arrays["step"]), state=State(**state),
            start_energy=float(arrays["start_energy"]),
            unconverged_steps=int(arrays["unconverged_steps"]),
            iteration_count=int(arrays["iteration_count"]),
            wall_time_s=float(arrays["wall_time_s"]),
            cpu_time_s=float(arrays.get("cpu_time_s", math.nan)))
    except TypeError:  # a field this rodsim's State does not know
        return None
    return sequence, frame_count, checkpoint


@dataclass(frozen=True, eq=False)
class ResumePoint:
    """A stored run that ``rodsim run --resume`` can continue.

    ``source``: the output itself (interrupted) or a killed run's partial file;
    ``checkpoint``: a ``simulate.Checkpoint``; ``frame_count`` frames stored up to it;
    ``complete``: the source is a finished run (nothing to continue); ``kernels``: the
    code it stepped with (``methods.registry``; None in files older than that record),
    which the resumed run uses again.
    """

    source: Path
    checkpoint: object
    frame_count: int
    sequence: int
    complete: bool = False
    kernels: str | None = None
    lock: list = field(default_factory=list)  # the fd locking a partial source

    def take_lock(self) -> int | None:
        return self.lock.pop() if self.lock else None

    def release(self) -> None:
        while self.lock:
            os.close(self.lock.pop())


def _resume_candidate(path: Path, attributes: dict) -> tuple[str, object]:
    """("ok", ResumePoint) | ("complete", None) | (reason, None) for one stored file."""
    import h5py

    from rodsim.errors import InputError

    try:
        check_seal(path, command=MADE_BY)  # a killed run's partial file has no seal yet
        h5 = h5py.File(path, "r", locking=False)
    except InputError:
        return "is damaged (its checksum does not match)", None
    except OSError:
        return "is not a readable HDF5 file (killed before its first checkpoint?)", None
    with h5:
        found = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in h5.attrs.items()}
        if found.get("kind") != KIND or int(found.get("schema_version", -1)) != SCHEMA_VERSION:
            return f"is not a trajectory of schema {SCHEMA_VERSION}", None
        differ = [key for key in RESUME_KEYS if found.get(key) != attributes.get(key)]
        if differ:
            return f"was run with other inputs ({', '.join(differ)} differ)", None
        if found.get("complete"):
            return "complete", None
        try:
            lengths = [h5["time"].shape[0]] + [h5[f"node/{name}"].shape[0]
                                               for name in h5["node"]]
        except (KeyError, OSError):
            return "has no readable frames", None
        best = None
        for name in ("slot0", "slot1"):
            if f"checkpoint/{name}" in h5:
                slot = _read_slot(h5[f"checkpoint/{name}"], min(lengths))
                if slot is not None and (best is None or slot[0] > best[0]):
                    best = slot
        if best is None:
            return f"holds no checkpoint (status: {found.get('status', 'unknown')})", None
    sequence, frame_count, checkpoint = best
    kernels = found.get("kernels")
    return "ok", ResumePoint(source=path, checkpoint=checkpoint, frame_count=frame_count,
                             sequence=sequence, kernels=str(kernels) if kernels else None)


def find_resume_point(path: str | Path, *, attributes: dict) -> ResumePoint | None:
    """The furthest stored run of ``path`` that matches ``attributes`` (``RESUME_KEYS``).

    Looks at ``path`` (complete or interrupted) and at partial files that no live run
    holds (a killed run's file without a usable checkpoint is skipped as stale). Returns
    None when there is nothing to continue; a ``ResumePoint`` with ``complete`` set when
    ``path`` is already finished with these inputs; raises ``InputError`` naming the file
    and what is wrong when stored runs exist but none can be continued.
    """
    from rodsim.errors import InputError

    path = Path(path)
    points: list[ResumePoint] = []
    refusals = []
    if path.is_file():
        reason, point = _resume_candidate(path, attributes)
        if reason == "complete":
            return ResumePoint(source=path, checkpoint=None, frame_count=0, sequence=0,
                               complete=True)
        if point is None:
            refusals.append(f"{path.name} {reason}")
        else:
            points.append(point)
    for partial in partial_files(path):
        lock = _try_lock(partial)
        if lock is None:
            refusals.append(f"{partial.name} is being written by a live rodsim run")
            continue
        reason, point = _resume_candidate(partial, attributes)
        if point is None:
            os.close(lock)
            if reason.startswith("was run with"):
                refusals.append(f"{partial.name} {reason}")
            continue  # killed before a usable checkpoint: nothing to continue
        point.lock.append(lock)
        points.append(point)
    if not points:
        if refusals:
            raise InputError(f"{path}: cannot resume: {'; '.join(refusals)}; rerun without "
                             "--resume to start over (or restore the original inputs)")
        return None
    best = max(points, key=lambda point: point.checkpoint.step)
    for point in points:
        if point is not best:
            point.release()
    return best


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A stored trajectory.

    Attributes:
        time: (T,) s.
        node_position: (T, N, 3) m.
        node_rotation: (T, N, 3) rad rotation vectors, or None when not stored.
        energy: name -> (T,) J.
        node_velocity: (T, N, 3) m/s, or None when not stored.
        attributes: the root attributes (method, mode_count, dt, steps, wall_time_s, ...).
        support: the moving support's pose per frame and body
            (``support_record.SupportTrack``), or None without a support.
    """

    time: np.ndarray
    node_position: np.ndarray
    node_rotation: np.ndarray | None
    energy: dict[str, np.ndarray] = field(default_factory=dict)
    attributes: dict = field(default_factory=dict)
    node_velocity: np.ndarray | None = None
    support: support_record.SupportTrack | None = None

    @property
    def complete(self) -> bool:
        return bool(self.attributes.get("complete", False))

    @property
    def frame_count(self) -> int:
        return int(self.time.shape[0])


def _attributes_for(h5, path: str | Path, graph) -> dict:
    """The file's attributes as Python values, after refusing it when ``graph`` (a
    ``RodGraph`` or None) is not the graph it was computed on."""
    from rodsim.errors import InputError

    attributes = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in h5.attrs.items()}
    if graph is not None and attributes.get("graph_digest") != graph.digest():
        raise InputError(f"{path}: was computed on another graph than the one given; "
                         "pass the --graph it was run with, or rerun rodsim run")
    return attributes


def read_trajectory(path: str | Path, *, graph=None, frames: slice | None = None) -> Trajectory:
    """Read a trajectory (optionally a slice of its frames).

    With ``graph`` given, refuses a trajectory that was computed on another graph.
    """
    frames = frames if frames is not None else slice(None)
    with open_input(path, kind=KIND, schema_version=SCHEMA_VERSION, command=MADE_BY,
                    oldest=OLDEST_READ) as h5:
        attributes = _attributes_for(h5, path, graph)
        node = h5["node"]
        support = support_record.read(h5)
        if support is not None:
            support = support_record.SupportTrack(body=support.body,
                                                  rotation=support.rotation[frames],
                                                  translation=support.translation[frames])
        return Trajectory(
            time=h5["time"][frames],
            node_position=node["position"][frames],
            node_rotation=node["rotation"][frames] if "rotation" in node else None,
            energy={k: v[frames] for k, v in h5["energy"].items()} if "energy" in h5 else {},
            attributes=attributes,
            node_velocity=node["velocity"][frames] if "velocity" in node else None,
            support=support,
        )


class TrajectoryFrames:
    """A trajectory file opened for reading frames on demand (big runs are not loaded whole).

    Made by ``open_trajectory``; valid inside its ``with`` block. ``time`` (T,) s and
    ``attributes`` are read at once; ``read(frames)`` reads positions (n, N, 3) m and
    rotation vectors (n, N, 3) rad (or None when not stored) of a slice or index array;
    ``support`` the support's pose of every frame and its body (or None), read at once.
    """

    def __init__(self, h5, attributes: dict) -> None:
        self._node = h5["node"]
        self.time: np.ndarray = h5["time"][()]
        self.attributes = attributes
        self.frame_count = int(self.time.shape[0])
        self.node_count = int(self._node["position"].shape[1])
        self.has_rotation = "rotation" in self._node
        self.support = support_record.read(h5)

    def read(self, frames: slice | np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Positions and rotation vectors of ``frames`` (a slice, or sorted unique indices)."""
        if not isinstance(frames, slice):
            frames = np.asarray(frames, dtype=np.int64)
        positions = self._node["position"][frames]
        rotations = self._node["rotation"][frames] if self.has_rotation else None
        return positions, rotations


@contextlib.contextmanager
def open_trajectory(path: str | Path, *, graph=None):
    """Open a trajectory lazily; yields ``TrajectoryFrames``. Same checks as ``read_trajectory``."""
    with open_input(path, kind=KIND, schema_version=SCHEMA_VERSION, command=MADE_BY,
                    oldest=OLDEST_READ) as h5:
        attributes = _attributes_for(h5, path, graph)
        yield TrajectoryFrames(h5, attributes)
