"""Reading one input file of an ALFRED root, whatever is at its path.

Every file the build reads (traj_data.json, frames, replay masks, augmented_traj_data.json) comes through here,
so each way a path can be wrong gives one EpisodeError naming the file and what is wrong with it: missing, a
dangling symlink or a loop, a directory, a FIFO or device (checked before it is read: a FIFO would block the read
forever), unreadable, and for images empty, of another kind than its extension, undecodable, of pixels that do not
convert exactly to 8-bit colour (``PIXEL_RULE``), not square, smaller than 300x300 or larger than MAX_FRAME_SIDE
(``SIZE_RULE``). An image's size is read from its header (PNG's IHDR, JPEG's SOF) before any pixel is decoded: a
file of a few kilobytes whose header claims 40000 x 30000 would otherwise make the decoder allocate gigabytes.
"""

from __future__ import annotations

import errno
import os
import stat
import struct
from pathlib import Path

import cv2
import numpy as np

from alfredfc.alfred.records import FRAME_SIZE, MAX_FRAME_SIDE
from alfredfc.errors import EpisodeError

# extension -> (the bytes an image file of that kind starts with, those it ends with: a truncated JPEG decodes, grey
# below the cut)
IMAGE_MARKERS = {
    ".jpg": (b"\xff\xd8\xff", b"\xff\xd9"),
    ".jpeg": (b"\xff\xd8\xff", b"\xff\xd9"),
    ".png": (b"\x89PNG\r\n\x1a\n", b"IEND\xaeB`\x82"),
}
_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISFIFO, "a FIFO"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
)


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
    extension says, undecodable, or of pixels that do not convert exactly to 8-bit colour; ``bad_size`` (else
    ``bad``) when not a square of at least 300x300 (see ``SIZE_RULE``).

    Exact conversions are made, nothing else (``PIXEL_RULE``): 16-bit values that are all 8-bit values x257 (what
    an 8-to-16-bit conversion writes) become those 8-bit values, grey becomes three equal channels, an alpha channel
    that is opaque everywhere is dropped."""
    if not data:
        raise EpisodeError(bad, f"{path}: the file is empty")
    extension = Path(path).suffix.lower()
    start, end = IMAGE_MARKERS.get(extension, (b"", b""))
    if not data.startswith(start):
        raise EpisodeError(bad, f"{path}: not {extension[1:].upper()} data (the file starts with {data[:8]!r})")
    if not data.rstrip(b"\0").endswith(end):
        raise EpisodeError(bad, f"{path}: truncated (no {extension[1:].upper()} end marker, {len(data)} bytes)")
    claimed = header_size(data, extension)
    if claimed is None and extension in IMAGE_MARKERS:
        raise EpisodeError(bad, f"{path}: no {extension[1:].upper()} header giving the image's size")
    if claimed is not None:
        _check_size(claimed, path, bad_size or bad, "its header claims")
    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise EpisodeError(bad, f"{path}: not a decodable image")
    image = _to_colour(_to_8_bit(image, path, bad), path, bad)
    height, width = image.shape[:2]
    if claimed is None:
        _check_size((width, height), path, bad_size or bad, "it is")
    elif claimed != (width, height):
        raise EpisodeError(
            bad, f"{path}: its header claims {claimed[0]}x{claimed[1]} but it decodes to {width}x{height}"
        )
    return image


SIZE_RULE = (
    f"a frame or instance mask must be 300x300 or a larger square of at most {MAX_FRAME_SIDE}x{MAX_FRAME_SIDE}, "
    "which is scaled down to 300x300"
)


def _check_size(size: tuple[int, int], path: Path, bad_size: str, claim: str) -> None:
    """EpisodeError ``bad_size`` unless ``size`` (width, height) is a square within SIZE_RULE."""
    width, height = size
    if height != width:
        raise EpisodeError(
            bad_size, f"{path}: {claim} {width}x{height}, not square, cannot align with the 300x300 masks"
        )
    if height < FRAME_SIZE:
        raise EpisodeError(
            bad_size,
            f"{path}: {claim} {width}x{height}, smaller than the {FRAME_SIZE}x{FRAME_SIZE} "
            "masks; scaling it up would invent detail (" + SIZE_RULE + ")",
        )
    if height > MAX_FRAME_SIDE:
        raise EpisodeError(
            bad_size,
            f"{path}: {claim} {width}x{height}, beyond the pixel budget of {MAX_FRAME_SIDE}x{MAX_FRAME_SIDE} "
            f"(ALFRED's frames are {FRAME_SIZE}x{FRAME_SIZE}); not decoded",
        )


# JPEG's start-of-frame markers (SOF0..SOF15 but DHT, JPG and DAC, which share the range); markers without a length
_JPEG_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
_JPEG_STANDALONE = frozenset((0x01, *range(0xD0, 0xD9)))


def header_size(data: bytes, extension: str) -> tuple[int, int] | None:
    """(width, height) as the header of a PNG (IHDR) or JPEG (the first SOF segment) states it, read without
    decoding a pixel; None when the extension is another or the header is not there."""
    if extension == ".png":
        if data[12:16] != b"IHDR" or len(data) < 24:
            return None
        return struct.unpack(">II", data[16:24])
    if extension not in (".jpg", ".jpeg"):
        return None
    at = 2  # after SOI
    while at + 4 <= len(data):
        if data[at] != 0xFF:
            return None
        marker = data[at + 1]
        if marker == 0xFF:  # a fill byte
            at += 1
        elif marker in _JPEG_STANDALONE:
            at += 2
        elif marker in _JPEG_SOF:
            height, width = struct.unpack(">HH", data[at + 5 : at + 9]) if at + 9 <= len(data) else (None, None)
            return None if width is None else (width, height)
        elif marker == 0xDA:  # the scan starts: no SOF before it
            return None
        else:
            at += 2 + struct.unpack(">H", data[at + 2 : at + 4])[0]
    return None


PIXEL_RULE = (
    "8-bit colour, or pixels that convert to it exactly: 16-bit values that are 8-bit values x257, grey, "
    "an opaque alpha channel"
)


def _to_8_bit(image: np.ndarray, path: Path, bad: str) -> np.ndarray:
    if image.dtype == np.uint8:
        return image
    if image.dtype == np.uint16:
        if not (image % 257).any():
            return (image // 257).astype(np.uint8)
        example = int(image.flat[np.flatnonzero(image % 257)[0]])
        raise EpisodeError(
            bad, f"{path}: 16-bit values that are not 8-bit values x257 (e.g. {example}), no exact 8-bit colour"
        )
    raise EpisodeError(bad, f"{path}: pixels of {image.dtype}, not 8-bit colour ({PIXEL_RULE})")


def _to_colour(image: np.ndarray, path: Path, bad: str) -> np.ndarray:
    channels = 1 if image.ndim == 2 else image.shape[2]
    if channels in (2, 4):
        alpha = image[..., -1]
        if (alpha != 255).any():
            raise EpisodeError(
                bad,
                f"{path}: {channels} channels with an alpha channel that is not opaque "
                f"({int((alpha != 255).sum())} pixels), no exact colour",
            )
        image, channels = image[..., :-1], channels - 1
    if channels == 1:
        return cv2.cvtColor(np.ascontiguousarray(image.reshape(image.shape[:2])), cv2.COLOR_GRAY2BGR)
    if channels == 3:
        return np.ascontiguousarray(image)
    raise EpisodeError(bad, f"{path}: {channels} channel(s), not a colour image ({PIXEL_RULE})")
