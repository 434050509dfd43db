"""Reading files named by a user (task YAMLs, demonstration bags) without crashing or blocking.

A path from a request or a command line may be anything: a name too long for the file system, a
directory, /dev/zero, a FIFO with no writer, a socket. Only regular files within a size bound are
read, and they are opened with O_NONBLOCK, so that a FIFO swapped in after the check cannot block the
reader either (the opened descriptor is checked again). Every refusal is an InputFileError whose
message starts with the field the path came from.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

NAME_MAX = 255          # bytes per path component (ext4, xfs, btrfs, tmpfs)
PATH_MAX = 4096         # bytes per path (Linux)
MIB = 1024 * 1024
# The bundled task YAMLs are under 10 KB, the bundled bags under 400 KB, a 2-minute 30 Hz
# recording of 20 objects about 10 MB: the bounds leave room and keep one read well within memory.
MAX_TASK_BYTES = 1 * MIB
MAX_BAG_BYTES = 256 * MIB

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))


class InputFileError(ValueError):
    """A path that names no readable regular file within the bound; the message names the field."""


def _kind(mode: int) -> str:
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def _check_name(field: str, path: str) -> None:
    encoded = os.fsencode(path)
    if not encoded:
        raise InputFileError(f"{field}: empty path")
    if b"\0" in encoded:
        raise InputFileError(f"{field}: the path contains a NUL byte")
    if len(encoded) > PATH_MAX:
        raise InputFileError(f"{field}: the path is {len(encoded)} bytes long (at most {PATH_MAX})")
    longest = max(encoded.split(b"/"), key=len)
    if len(longest) > NAME_MAX:
        raise InputFileError(f"{field}: a name in the path is {len(longest)} bytes long (at most {NAME_MAX})")


def _os_error(field: str, path: str, exc: OSError) -> InputFileError:
    if exc.errno == errno.ENOENT:
        return InputFileError(f"{field}: {path} not found")
    return InputFileError(f"{field}: cannot open {path} ({exc.strerror or exc})")


def check_regular_file(field: str, path: str | os.PathLike, max_bytes: int) -> os.stat_result:
    """The stat of `path` when it is a regular file of at most max_bytes; InputFileError otherwise."""
    text = os.fspath(path)
    _check_name(field, text)
    try:
        info = os.stat(text)
    except OSError as exc:
        raise _os_error(field, text, exc) from None
    if not stat.S_ISREG(info.st_mode):
        raise InputFileError(f"{field}: {text} is {_kind(info.st_mode)}, not a regular file")
    if info.st_size > max_bytes:
        raise InputFileError(f"{field}: {text} is {info.st_size / MIB:.1f} MiB, over the "
                             f"{max_bytes / MIB:g} MiB bound")
    return info


def read_regular_file(field: str, path: str | os.PathLike, max_bytes: int) -> bytes:
    """The bytes of a regular file of at most max_bytes, read without blocking on what it turns out to be."""
    text = os.fspath(path)
    check_regular_file(field, text, max_bytes)
    try:
        fd = os.open(text, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC | getattr(os, "O_NOCTTY", 0))
    except OSError as exc:
        raise _os_error(field, text, exc) from None
    with os.fdopen(fd, "rb", closefd=True) as f:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):   # replaced between the stat and the open
            raise InputFileError(f"{field}: {text} is {_kind(info.st_mode)}, not a regular file")
        try:
            data = f.read(max_bytes + 1)
        except OSError as exc:     # /proc/self/mem: a "regular file" whose read fails (EIO)
            raise InputFileError(f"{field}: cannot read {text} ({exc.strerror or exc})") from None
    if len(data) > max_bytes:
        raise InputFileError(f"{field}: {text} grew over the {max_bytes / MIB:g} MiB bound while being read")
    return data


def path_exists(path: str | os.PathLike) -> bool:
    """Path.exists() that answers False instead of raising for names the OS refuses (too long, NUL)."""
    try:
        return Path(path).exists()
    except (OSError, ValueError):
        return False
