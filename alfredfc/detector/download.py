"""``alfredfc weights download``: the detector weights a recipe names, or a published ALFRED detector by name
(``PUBLISHED_FILES``), fetched on request only.

The file is the one torchvision's weights enum names (its ``url``; the hash prefix in the file name, read with
``torch.hub.HASH_REGEX`` as ``torch.hub.load_state_dict_from_url(check_hash=True)`` does), stored where
``torch.hub`` caches it, so the build and torchvision itself find it. Unlike ``torch.hub`` the transfer resumes:
the bytes so far are kept in ``<file>.partial`` and a rerun asks for the rest (HTTP Range). The sha256 is checked
before the file takes its final name; a file that fails is deleted, never used. A published file whose publisher
gives no hash is checked against ``--sha256`` where given, else against the sha256 recorded when it first arrived
(``<file>.sha256``, written then and printed).
"""

from __future__ import annotations

import http.client
import os
import urllib.error
import urllib.request
from pathlib import Path

import torch
from tqdm import tqdm

from alfredfc.dataset.io import sha256_file, write_text_atomic
from alfredfc.errors import WeightsDownloadError

CHUNK = 1 << 16
URL_ENV = "ALFREDFC_WEIGHTS_URL"  # a mirror of the same file, instead of torchvision's URL


def published_hash_prefix(url: str) -> str:
    """The sha256 prefix torchvision publishes in a weights file's name (``...-258fb6c6.pth``)."""
    match = torch.hub.HASH_REGEX.search(os.path.basename(url))
    if match is None or not match.group(1):
        raise WeightsDownloadError(f"{url}: the file name carries no hash prefix to check the download against")
    return match.group(1)


def verify(path: Path, hash_prefix: str) -> bool:
    return sha256_file(path).startswith(hash_prefix)


def partial_path(dest: Path) -> Path:
    return dest.with_name(dest.name + ".partial")


def _open(url: str, start: int, timeout: float, dest: Path):
    """The response for the bytes from ``start`` on (None: the server says there are none left)."""
    manual = f"or fetch {url} yourself (any browser or curl) and put it at {dest}"
    request = urllib.request.Request(url, headers={"Range": f"bytes={start}-"} if start else {})
    try:
        return urllib.request.urlopen(request, timeout=timeout)
    except urllib.error.HTTPError as error:
        if error.code == 416 and start:  # Range Not Satisfiable: the partial file already holds every byte
            return None
        raise WeightsDownloadError(
            f"{url}: the server answered HTTP {error.code} {error.reason}; rerun later, {manual}"
        ) from None
    except (urllib.error.URLError, OSError) as error:
        reason = getattr(error, "reason", error)
        raise WeightsDownloadError(
            f"{url}: cannot connect ({reason}); are you offline? Rerun when the network is there, {manual}"
        ) from None


def download(
    url: str, dest: Path, hash_prefix: str, progress: bool = True, timeout: float = 30.0, expected: str = "published"
) -> Path:
    """Fetch ``url`` into ``dest`` (resuming ``dest.partial``), check its sha256 prefix (``""``: any file, for a
    publisher who gives no hash; ``expected`` says whose prefix it is), then move it into place."""
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    partial = partial_path(dest)
    start = partial.stat().st_size if partial.is_file() else 0
    response = _open(url, start, timeout, dest)
    if response is not None:
        with response:
            if start and response.status != 206:  # the server ignored the Range: it sends the whole file again
                start = 0
            length = response.headers.get("Content-Length")
            total = start + int(length) if length is not None else None
            with (
                open(partial, "ab" if start else "wb") as f,
                tqdm(
                    total=total,
                    initial=start,
                    unit="B",
                    unit_scale=True,
                    unit_divisor=1024,
                    desc=dest.name,
                    disable=not progress,
                ) as bar,
            ):
                try:
                    while block := response.read(CHUNK):
                        f.write(block)
                        bar.update(len(block))
                except (OSError, http.client.HTTPException) as error:
                    raise WeightsDownloadError(
                        f"{url}: the transfer broke off at {f.tell()} bytes ({error}); {partial} keeps them: "
                        "rerun the same command to resume"
                    ) from None
                f.flush()
                os.fsync(f.fileno())
                got = f.tell()
            if total is not None and got < total:
                raise WeightsDownloadError(
                    f"{url}: the transfer broke off at {got} of {total} bytes; {partial} "
                    "keeps them: rerun the same command to resume"
                )
    digest = sha256_file(partial)
    if not digest.startswith(hash_prefix):
        partial.unlink()
        raise WeightsDownloadError(
            f"{url}: the downloaded file's sha256 {digest[:16]}... does not start with the {expected} prefix "
            f"{hash_prefix}: the file is damaged or not the one named; it was deleted and not used. "
            "Rerun to fetch it again, or fetch it yourself and put it at " + str(dest)
        )
    os.replace(partial, dest)
    return dest


def recorded_sha256(dest: Path) -> Path:
    """Where the sha256 of a published file without a published hash is kept (``sha256sum``'s format)."""
    return dest.with_name(dest.name + ".sha256")


def fetch_published(name: str, url: str | None, pinned: str | None, progress: bool = True) -> tuple[Path, str]:
    """``PUBLISHED_FILES[name]`` into the torch hub cache (from ``url`` when given, a mirror), and its sha256.

    The hash it must have is ``pinned`` (``--sha256``), else the publisher's, else the one recorded when it was
    fetched before; with none, whatever arrives is taken, and its sha256 recorded beside it for the next time."""
    from alfredfc.detector.weights import hub_checkpoint
    from alfredfc.recipe.published import PUBLISHED_FILES

    published = PUBLISHED_FILES[name]
    dest = hub_checkpoint(published.file)
    record = recorded_sha256(dest)
    known = record.read_text(encoding="utf-8").split()[0] if record.is_file() else None
    expected = (pinned or published.sha256 or known or "").lower()
    whose = "pinned (--sha256)" if pinned else "published" if published.sha256 else "recorded" if known else ""
    if dest.is_file():
        digest = sha256_file(dest)
        if not digest.startswith(expected):
            raise WeightsDownloadError(
                f"{dest}: already there, but its sha256 {digest} does not start with the {whose} {expected}: "
                "delete it and rerun to fetch it again"
            )
    else:
        download(url or published.url, dest, expected, progress, expected=whose)
        digest = sha256_file(dest)
    write_text_atomic(record, f"{digest}  {dest.name}\n")
    return dest, digest


def recipe_download(config) -> str:
    """The file a build recipe's ``[detector]`` section reads from the torch hub cache: ``"coco"`` (torchvision's
    COCO file) or the ``PUBLISHED_FILES`` name its classes preset names; else a sentence saying why it needs none."""
    from alfredfc.recipe.published import PUBLISHED_FILES

    if config.random_init:
        return "the recipe's detector is randomly initialised (detector.random_init): no weights to download"
    if config.weights is not None:
        return f"the recipe names its own weights file ({config.weights}): nothing to download"
    published = [name for name, f in PUBLISHED_FILES.items() if f.classes == str(config.classes)]
    if published:
        return published[0]
    if config.backbone != "resnet50":
        raise WeightsDownloadError(
            f"detector.backbone = {config.backbone!r}: torchvision publishes COCO weights for resnet50 only; "
            "train a detector (`alfredfc detector train`) and name it with --detector-weights"
        )
    return "coco"
