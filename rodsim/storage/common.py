"""Shared pieces of every rodsim HDF5 file: atomic writes, digests, schema checks.

Every file carries root attributes ``kind`` (graph, modes or trajectory),
``schema_version``, ``rodsim_version``, ``created`` and, where it has them,
``config_text`` and the digests of its inputs.
"""

from __future__ import annotations

import contextlib
import datetime
import hashlib
import os
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path

import numpy as np

from rodsim import __version__
from rodsim.errors import InputError


def sha256_file(path: str | os.PathLike) -> str:
    """Hex sha256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def digest_arrays(arrays: Mapping[str, object]) -> str:
    """Hex sha256 of named arrays and scalars, independent of file layout and order.

    Arrays are hashed by name, dtype, shape and C-ordered bytes, so equal content
    gives an equal digest across runs and machines of the same endianness.
    """
    digest = hashlib.sha256()
    for name in sorted(arrays):
        value = arrays[name]
        digest.update(name.encode())
        if isinstance(value, str):
            digest.update(b"s" + value.encode())
            continue
        array = np.ascontiguousarray(value)
        digest.update(f"{array.dtype.str}{array.shape}".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


def check_writable_output(path: str | os.PathLike) -> Path:
    """Fail early, before any work, if ``path`` cannot be written as an output file.

    Refuses folders and existing non-regular files (a device such as /dev/null would be
    replaced by the rename), and proves the folder takes new files by making one.
    """
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path}: is a folder; give a file name for the output")
    if path.exists() and not path.is_file():
        raise InputError(f"{path}: is not a regular file (a device, pipe or socket); give "
                         "the path of a file to write")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        if parent.exists():
            raise InputError(f"{path}: {parent} is a file, not a folder; give an output path "
                             "inside a folder")
        raise InputError(f"{path}: folder {parent} does not exist; create it first")
    if not os.access(parent, os.W_OK):
        raise InputError(f"{path}: folder {parent} is not writable")
    handle, probe = make_temporary(path)
    os.close(handle)
    probe.unlink(missing_ok=True)
    return path


def make_temporary(path: Path, *, suffix: str = ".tmp") -> tuple[int, Path]:
    """(fd, name) of a new empty file beside ``path``, with the permissions a plain
    ``open`` would give it (mkstemp's are 0600, which would hide shared caches)."""
    try:
        handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix,
                                             dir=path.parent if str(path.parent) else ".")
    except OSError as error:
        raise InputError(f"{path}: cannot create files in folder {path.parent} "
                         f"({error.strerror or error.__class__.__name__}); choose another "
                         "output folder") from None
    umask = os.umask(0)
    os.umask(umask)
    os.fchmod(handle, 0o666 & ~umask)
    return handle, Path(temporary)


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only on success.

    A failure (or Ctrl-C) removes the temporary file and leaves any existing
    ``path`` untouched. The rename is atomic on POSIX file systems, so two writers
    of the same cache never leave a half-written file: the last one wins whole.
    """
    path = check_writable_output(path)
    handle, temporary = make_temporary(path)
    os.close(handle)
    try:
        yield temporary
        seal(temporary)
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


# -- the seal: a checksum trailer after the HDF5 data ----------------------------------------
# HDF5's parser can crash the process (a segmentation fault, no exception) on a damaged
# file, so a rodsim file carries a CRC-32 of its bytes in a trailer after the HDF5 data
# (which the HDF5 library ignores) and readers check it before HDF5 sees the file. A
# file without a trailer (written before it, or rewritten in place by another tool) is
# read unchecked.
HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
SEAL_MAGIC = b"RODSIM-SEAL-1 "
SEAL_SIZE = 48  # magic, crc32 (8 hex), size (16 hex), padding, newline


def _crc32(handle, size: int) -> int:
    import zlib

    crc, left = 0, size
    while left > 0:
        block = handle.read(min(left, 1 << 22))
        if not block:
            break
        crc = zlib.crc32(block, crc)
        left -= len(block)
    return crc


def _trailer(handle, file_size: int) -> tuple[int, int] | None:
    """(crc, size) of the seal at the end of an open file, or None when it has none."""
    if file_size < SEAL_SIZE:
        return None
    handle.seek(file_size - SEAL_SIZE)
    tail = handle.read(SEAL_SIZE)
    if not tail.startswith(SEAL_MAGIC):
        return None
    try:
        crc, size = tail[len(SEAL_MAGIC):].split()[:2]
        return int(crc, 16), int(size, 16)
    except ValueError:
        return -1, -1  # a damaged trailer: nothing matches it


def seal(path: str | os.PathLike) -> None:
    """Append the checksum trailer to a finished HDF5 file (replacing an old trailer);
    other files are left as they are."""
    path = Path(path)
    with open(path, "r+b") as handle:
        if handle.read(len(HDF5_SIGNATURE)) != HDF5_SIGNATURE:
            return
        size = handle.seek(0, os.SEEK_END)
        if _trailer(handle, size) is not None:
            size -= SEAL_SIZE
            handle.truncate(size)
        handle.seek(0)
        crc = _crc32(handle, size)
        handle.seek(size)
        handle.write((SEAL_MAGIC + f"{crc:08x} {size:016x}".encode()).ljust(SEAL_SIZE - 1)
                     + b"\n")


def check_seal(path: Path, *, command: str) -> None:
    """Refuse a sealed file whose bytes no longer match their checksum (cut short,
    damaged or edited in place)."""
    try:
        with open(path, "rb") as handle:
            file_size = handle.seek(0, os.SEEK_END)
            trailer = _trailer(handle, file_size)
            if trailer is None:
                return
            crc, size = trailer
            handle.seek(0)
            matches = size == file_size - SEAL_SIZE and _crc32(handle, size) == crc
    except OSError as error:
        raise InputError(f"{path}: cannot read ({error.strerror})") from None
    if not matches:
        raise InputError(f"{path}: damaged (its bytes do not match the checksum written with "
                         f"it: cut short, corrupted or edited in place); remake it with "
                         f"{command}")


def write_provenance(h5file, *, kind: str, schema_version: int, **attributes) -> None:
    """Write the root attributes every rodsim file carries."""
    h5file.attrs["kind"] = kind
    h5file.attrs["schema_version"] = schema_version
    h5file.attrs["rodsim_version"] = __version__
    h5file.attrs["created"] = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    for name, value in attributes.items():
        h5file.attrs[name] = value


@contextlib.contextmanager
def open_input(path: str | os.PathLike, *, kind: str, schema_version: int, command: str,
               oldest: int | None = None):
    """Open a rodsim HDF5 input for reading, refusing wrong kinds and newer schemas.

    ``command`` is the command that makes such a file, named in the fix
    (e.g. ``"rodsim modes"``); ``oldest``: the oldest schema still read (default
    ``schema_version``: older files are refused).
    """
    import h5py

    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file; make it with {command}")
    if path.is_dir():
        raise InputError(f"{path}: is a folder, expected a {kind} HDF5 file")
    check_seal(path, command=command)
    try:
        # No HDF5 file lock: rodsim files are never changed in place (they are renamed in
        # whole), and a run's writer still holds its flock for an instant after the rename.
        h5file = h5py.File(path, "r", locking=False)
    except OSError as error:
        raise InputError(
            f"{path}: not a readable HDF5 file ({error.__class__.__name__}); "
            f"remake it with {command}"
        ) from None
    try:
        with h5file:
            yield from _checked(h5file, path, kind=kind, schema_version=schema_version,
                                command=command, oldest=oldest)
    except OSError as error:
        if error.errno is not None:  # a real I/O error of the consumer, not HDF5's
            raise
        detail = " ".join(str(error).split())[:80]
        raise InputError(f"{path}: corrupt HDF5 content ({detail}); remake it with "
                         f"{command}") from None


def _walk(h5file) -> None:
    """Touch every object's metadata (attributes, dataset shapes and types): damaged
    metadata fails here, as one clear error, and not deep inside a consumer."""
    import h5py

    def visit(name, item) -> None:
        if item is None:
            raise OSError(f"object {name!r} cannot be opened")
        dict(item.attrs.items())
        if isinstance(item, h5py.Dataset):
            _ = item.shape, item.dtype

    dict(h5file.attrs.items())
    h5file.visititems(visit)


def _checked(h5file, path: Path, *, kind: str, schema_version: int, command: str,
             oldest: int | None = None):
    """The body of ``open_input``: structure, kind and schema checks, then the file."""
    try:
        _walk(h5file)
    except Exception as error:  # any failure to read metadata is a damaged file
        detail = " ".join(str(error).split())[:80] or error.__class__.__name__
        raise InputError(f"{path}: corrupt HDF5 metadata ({detail}); remake it with "
                         f"{command}") from None
    found_kind = h5file.attrs.get("kind")
    if found_kind != kind:
        raise InputError(
            f"{path}: is a {found_kind or 'non-rodsim'} file, expected a {kind} file "
            f"made by {command}"
        )
    version = int(h5file.attrs.get("schema_version", -1))
    if version > schema_version:
        raise InputError(
            f"{path}: {kind} schema version {version} is newer than this rodsim reads "
            f"({schema_version}); upgrade rodsim or remake the file with {command}"
        )
    if version < (schema_version if oldest is None else oldest):
        raise InputError(
            f"{path}: {kind} schema version {version} is older than {schema_version}; "
            f"remake it with {command}"
        )
    try:
        yield h5file
    except KeyError as error:
        raise InputError(
            f"{path}: missing dataset or attribute {error}; remake it with {command}"
        ) from None
