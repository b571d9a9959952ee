"""Reading one input file of an ALFRED root, whatever is at its path.

Every file the build reads (traj_data.json, frames, replay masks, augmented_traj_data.json) comes through here,
so each way a path can be wrong gives one EpisodeError naming the file and what is wrong with it: missing, a
dangling symlink or a loop, a directory, a FIFO or device (checked before it is read: a FIFO would block the read
forever), unreadable, and for images empty, of another kind than its extension, undecodable, not 8-bit 3-channel
or not square.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

import cv2
import numpy as np

from alfredfc.errors import EpisodeError

# extension -> (the bytes an image file of that kind starts with, those it ends with: a truncated JPEG decodes, grey
# below the cut)
IMAGE_MARKERS = {".jpg": (b"\xff\xd8\xff", b"\xff\xd9"), ".jpeg": (b"\xff\xd8\xff", b"\xff\xd9"),
                 ".png": (b"\x89PNG\r\n\x1a\n", b"IEND\xaeB`\x82")}
_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"))


def read_input(path: Path, missing: str, bad: str) -> bytes:
    """The bytes of the regular file at ``path``; EpisodeError ``missing`` when nothing is there, ``bad`` when
    something that cannot be read as a file is."""
    path = Path(path)
    try:
        _check_kind(path, os.stat(path).st_mode, bad)
        # O_NONBLOCK: a FIFO swapped in after the stat opens at once instead of waiting for a writer
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
        try:
            _check_kind(path, os.fstat(fd).st_mode, bad)
            with os.fdopen(fd, "rb", closefd=False) as f:
                return f.read()
        finally:
            os.close(fd)
    except (FileNotFoundError, NotADirectoryError):
        if os.path.islink(path):
            raise EpisodeError(bad, f"{path}: a dangling symlink (to {os.readlink(path)})") from None
        raise EpisodeError(missing, f"{path}: no such file") from None
    except OSError as error:
        if error.errno == errno.ELOOP:
            raise EpisodeError(bad, f"{path}: a symlink loop") from None
        raise EpisodeError(bad, f"{path}: cannot be read ({error.strerror or error})") from None


def _check_kind(path: Path, mode: int, bad: str) -> None:
    if not stat.S_ISREG(mode):
        kind = next((name for test, name in _KINDS if test(mode)), "something else")
        raise EpisodeError(bad, f"{path}: {kind}, not a regular file")


def decode_image(data: bytes, path: Path, bad: str, bad_size: str | None = None) -> np.ndarray:
    """HxWx3 uint8 (cv2's BGR) of an image file's bytes; EpisodeError ``bad`` when empty, of another kind than its
    extension says, undecodable, not 8-bit with 3 channels, or not square (frames and masks must align with the
    square 300x300 RLE masks: ``bad_size`` when given)."""
    if not data:
        raise EpisodeError(bad, f"{path}: the file is empty")
    extension = Path(path).suffix.lower()
    start, end = IMAGE_MARKERS.get(extension, (b"", b""))
    if not data.startswith(start):
        raise EpisodeError(bad, f"{path}: not {extension[1:].upper()} data (the file starts with {data[:8]!r})")
    if not data.rstrip(b"\0").endswith(end):
        raise EpisodeError(bad, f"{path}: truncated (no {extension[1:].upper()} end marker, {len(data)} bytes)")
    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise EpisodeError(bad, f"{path}: not a decodable image")
    channels = 1 if image.ndim == 2 else image.shape[2]
    if image.dtype != np.uint8 or channels != 3:
        raise EpisodeError(bad, f"{path}: {channels} channel(s) of {image.dtype}, not 3 of uint8 (a colour image)")
    height, width = image.shape[:2]
    if height != width:
        raise EpisodeError(bad_size or bad,
                           f"{path}: {width}x{height} is not square, cannot align with the 300x300 masks")
    return image
