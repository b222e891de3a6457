"""Frame sinks: an H.264 MP4 (yuv420p) through imageio-ffmpeg, and a folder of PNG frames.

Both write beside their destination and move into place only when every frame is in,
so a failed or interrupted render leaves no video and no half folder of frames.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from rodsim.errors import InputError
from rodsim.storage.common import check_writable_output

FRAME_PATTERN = "frame_{:05d}.png"
CRF = 18  # x264 constant rate factor: visually lossless for flat-shaded pictures


class _StagedSink:
    """A sink written beside its destination: ``close`` moves it into place, ``discard``
    drops it; as a context manager, an exception discards."""

    def close(self) -> None:
        raise NotImplementedError

    def discard(self) -> None:
        raise NotImplementedError

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, traceback) -> None:
        if exc_type is None:
            self.close()
        else:
            self.discard()


class Mp4Writer(_StagedSink):
    """Stream RGB frames (height, width, 3) uint8 into an MP4, moved onto ``path`` on close."""

    def __init__(self, path: str | Path, *, width: int, height: int, fps: float) -> None:
        import imageio_ffmpeg

        self.path = check_writable_output(path)
        self.width, self.height = width, height
        handle, temporary = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp",
                                             dir=self.path.parent)
        os.close(handle)
        self.temporary = Path(temporary)
        self.frame_count = 0
        self._writer = imageio_ffmpeg.write_frames(
            str(self.temporary), (width, height), fps=fps, codec="libx264",
            pix_fmt_out="yuv420p", quality=None, macro_block_size=1,
            output_params=["-f", "mp4", "-crf", str(CRF), "-preset", "veryfast",
                           "-movflags", "+faststart"])
        self._writer.send(None)  # start ffmpeg

    def write(self, frame: np.ndarray) -> None:
        if frame.shape != (self.height, self.width, 3) or frame.dtype != np.uint8:
            raise ValueError(f"frame of shape {frame.shape} {frame.dtype}, expected "
                             f"({self.height}, {self.width}, 3) uint8")
        self._writer.send(np.ascontiguousarray(frame))
        self.frame_count += 1

    def close(self) -> None:
        """Finish encoding and move the file into place."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
            os.replace(self.temporary, self.path)

    def discard(self) -> None:
        if self._writer is not None:
            try:
                self._writer.close()
            except Exception:  # ffmpeg may already be gone; the file is dropped anyway
                pass
            self._writer = None
        self.temporary.unlink(missing_ok=True)


def check_frames_dir(path: str | Path) -> Path:
    """Refuse a frames folder that holds anything but earlier frames (they are replaced)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{path}: is a file; --frames-dir needs a folder")
    if path.is_dir():
        foreign = [p.name for p in path.iterdir()
                   if not (p.name.startswith("frame_") and p.suffix == ".png")]
        if foreign:
            raise InputError(f"{path}: holds other files than frame_*.png ({foreign[0]}, ...); "
                             "give a new or empty folder for --frames-dir")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"{path}: folder {parent} does not exist; create it first")
    return path


class PngFolder(_StagedSink):
    """Write frames as ``frame_00000.png`` ... into a new folder that replaces ``path``."""

    def __init__(self, path: str | Path) -> None:
        self.path = check_frames_dir(path)
        self.temporary = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.",
                                               dir=self.path.parent))
        self.frame_count = 0

    def write(self, frame: np.ndarray) -> None:
        from PIL import Image

        # compression level 1: 12 ms instead of 17 ms (level 6) for a 960x360 frame, 1.6x larger
        Image.fromarray(frame).save(self.temporary / FRAME_PATTERN.format(self.frame_count),
                                    compress_level=1)
        self.frame_count += 1

    def close(self) -> None:
        if self.path.exists():
            old = self.path.with_name(f".{self.path.name}.old")
            shutil.rmtree(old, ignore_errors=True)
            os.replace(self.path, old)
            os.replace(self.temporary, self.path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(self.temporary, self.path)

    def discard(self) -> None:
        shutil.rmtree(self.temporary, ignore_errors=True)
