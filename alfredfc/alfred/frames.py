"""Where an episode's frames are on disk, and reading them as 300x300 RGB.

The JSON lists frames as '%09d.png'; ALFRED's full download stores them as ``raw_images/%09d.jpg``. Both
extensions are accepted (.jpg first). Only the frames the pipeline reads need to exist: users may prune
``raw_images/``.

Frame size: a square frame of another size (e.g. a 600x600 replay image) is resized to 300x300 with INTER_AREA, a
uniform scale that keeps the 300x300 RLE masks and boxes aligned; a non-square frame cannot be aligned with them
and is rejected as 'bad_frame_size'.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from alfredfc.alfred.records import FRAME_SIZE, Episode, EpisodeError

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
    """HxWx3 uint8 RGB at 300x300; 'missing_frame', 'bad_frame' (empty/corrupt), 'bad_frame_size' (not square)."""
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise EpisodeError("missing_frame", f"{path}: no such file") from None
    except OSError as error:
        raise EpisodeError("bad_frame", f"{path}: cannot be read ({error.strerror or error})") from None
    if not data:
        raise EpisodeError("bad_frame", f"{path}: the file is empty")
    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise EpisodeError("bad_frame", f"{path}: not a decodable image")
    height, width = image.shape[:2]
    if height != width:
        raise EpisodeError("bad_frame_size", f"{path}: {width}x{height} is not square, cannot align with 300x300 masks")
    if height != FRAME_SIZE:
        image = cv2.resize(image, (FRAME_SIZE, FRAME_SIZE), interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def _existing_frame(image_name: str, directory: Path) -> Path | None:
    stem = Path(image_name).stem
    for extension in FRAME_EXTENSIONS:
        candidate = directory / (stem + extension)
        if candidate.is_file():
            return candidate
    return None
