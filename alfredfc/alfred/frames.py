"""Where an episode's frames are on disk, and reading them as 300x300 RGB.

The JSON lists frames as '%09d.png'; ALFRED's full download stores them as ``raw_images/%09d.jpg``. Both
extensions are accepted (.jpg first). Only the frames the pipeline reads need to exist: users may prune
``raw_images/``.

Frame size: a larger square frame (e.g. a 600x600 replay image) is scaled down to 300x300 with INTER_AREA, a
uniform scale that keeps the 300x300 RLE masks and boxes aligned and averages pixels without inventing any; a
non-square frame cannot be aligned with them, and a smaller one (a 1x1 JPEG) would have to be scaled up, inventing
the detail the masks and the detector see: both are rejected as 'bad_frame_size', as is a header claiming a side
beyond ``MAX_FRAME_SIDE`` (read before decoding: ``alfred.files.header_size``). Grey, 16-bit (values x257) and
opaque-alpha frames are read as the colour they hold exactly (``alfred.files.PIXEL_RULE``).
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from alfredfc.alfred.files import decode_image, read_input
from alfredfc.alfred.records import FRAME_SIZE, Episode
from alfredfc.errors import EpisodeError

RAW_IMAGES = "raw_images"
FRAME_EXTENSIONS = (".jpg", ".png")  # in order of preference


def frames_dir(episode: Episode) -> Path:
    return episode.episode_dir / RAW_IMAGES


def frame_file_name(image_name: str, frames_directory: Path | None) -> str:
    """The on-disk name of a listed frame: the existing .jpg or .png, else the .jpg of the full download."""
    found = _existing_frame(image_name, frames_directory) if frames_directory is not None else None
    return found.name if found is not None else Path(image_name).stem + FRAME_EXTENSIONS[0]


def frame_path(episode: Episode, image_index: int) -> Path:
    """Path of ``episode.image_names[image_index]`` on disk; EpisodeError 'missing_frame' when neither file exists."""
    directory = frames_dir(episode)
    found = _existing_frame(episode.image_names[image_index], directory)
    if found is None:
        stem = Path(episode.image_names[image_index]).stem
        raise EpisodeError("missing_frame", f"{directory}: neither {stem}.jpg nor {stem}.png exists")
    return found


def load_frame(path: Path) -> np.ndarray:
    """HxWx3 uint8 RGB at 300x300; 'missing_frame', 'bad_frame' (not a readable file, empty, corrupt, not a colour
    image of its extension's kind), 'bad_frame_size' (not square, smaller than 300x300 or, by its header, larger
    than MAX_FRAME_SIDE)."""
    image = decode_image(read_input(path, "missing_frame", "bad_frame"), path, "bad_frame", "bad_frame_size")
    if image.shape[0] != FRAME_SIZE:
        image = cv2.resize(image, (FRAME_SIZE, FRAME_SIZE), interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def _existing_frame(image_name: str, directory: Path) -> Path | None:
    """The first candidate name that is there (whatever it is: load_frame says what is wrong with it); an
    unreadable directory is a 'bad_frame' rather than frames that seem missing."""
    stem = Path(image_name).stem
    for extension in FRAME_EXTENSIONS:
        candidate = directory / (stem + extension)
        try:
            os.lstat(candidate)
        except (FileNotFoundError, NotADirectoryError):
            continue
        except OSError as error:
            raise EpisodeError("bad_frame", f"{directory}: cannot be read ({error.strerror or error})") from None
        return candidate
    return None
