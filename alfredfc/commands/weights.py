"""Download detector weights (``weights download``): torchvision's COCO Faster R-CNN file (what the recipe's
``[detector]`` reads by default), or a published ALFRED-trained Mask R-CNN by name (moca: MOCA's weight_maskrcnn.pt,
alfworld-objects: ALFWorld's mrcnn_alfred_objects_sep13_004.pth), from its publisher's URL into the torch hub cache,
resumable. torchvision's file is checked against the hash prefix in its name; a publisher who gives no hash gets the
sha256 of what arrived printed and recorded beside it (``--sha256`` pins one). Nothing else in alfredfc downloads;
a build never does."""

from __future__ import annotations

import argparse

from alfredfc.paths import DEFAULT_RECIPE
from alfredfc.recipe.flags import add_recipe_arguments
from alfredfc.recipe.published import PUBLISHED_FILES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="weights_command", required=True, metavar="SUBCOMMAND")
    download = sub.add_parser("download", help="fetch detector weights into the torch hub cache", description=__doc__)
    download.add_argument(
        "name",
        nargs="?",
        choices=("coco", *PUBLISHED_FILES),
        help="which file: coco (torchvision's), "
        + ", ".join(f"{name} ({f.url})" for name, f in PUBLISHED_FILES.items())
        + "; default: the one the recipe's [detector] reads",
    )
    add_recipe_arguments(download, DEFAULT_RECIPE, ())
    download.add_argument(
        "--url",
        help="fetch the same file from this mirror instead of the publisher's URL "
        "(or set ALFREDFC_WEIGHTS_URL for torchvision's); the hash is still checked",
    )
    download.add_argument(
        "--sha256", help="the sha256 (or a prefix) the file must have, where its publisher gives none"
    )
    download.add_argument("--no-progress", action="store_true", help="no progress bar")
    download.set_defaults(command_prog=download.prog)


def run(args: argparse.Namespace) -> int:
    from alfredfc.detector.download import recipe_download
    from alfredfc.recipe.build import BuildRecipe
    from alfredfc.recipe.flags import recipe_from_args

    name = args.name or recipe_download(recipe_from_args(args, BuildRecipe, ()).detector)
    if name in PUBLISHED_FILES:
        return run_published(name, args)
    if name == "coco":
        return run_coco(args)
    print(name)  # why the recipe needs no download
    return 0


def run_coco(args: argparse.Namespace) -> int:
    import os

    from alfredfc.detector.download import URL_ENV, download, published_hash_prefix, verify
    from alfredfc.detector.weights import COCO_WEIGHTS, coco_hub_path
    from alfredfc.errors import WeightsDownloadError

    url, dest = args.url or os.environ.get(URL_ENV) or COCO_WEIGHTS.url, coco_hub_path()
    hash_prefix = published_hash_prefix(COCO_WEIGHTS.url)  # torchvision's, whichever server sends the bytes
    if dest.is_file():
        if not verify(dest, hash_prefix):
            raise WeightsDownloadError(
                f"{dest}: already there, but its sha256 does not start with the published "
                f"{hash_prefix}: delete it and rerun to fetch it again"
            )
        print(f"{dest}: already in the torch hub cache (sha256 {hash_prefix}... checked)")
        return 0
    print(f"fetching {url}\n      -> {dest}")
    download(url, dest, hash_prefix, progress=not args.no_progress)
    print(f"{dest}: sha256 {hash_prefix}... checked; `alfredfc build` now finds it")
    return 0


def run_published(name: str, args: argparse.Namespace) -> int:
    from alfredfc.detector.download import fetch_published

    published = PUBLISHED_FILES[name]
    print(f"fetching {args.url or published.url}")
    dest, digest = fetch_published(name, args.url, args.sha256, progress=not args.no_progress)
    pinned = "" if published.sha256 or args.sha256 else f"; its publisher gives no hash: pin it with --sha256 {digest}"
    print(f"{dest}: sha256 {digest} (recorded in {dest.name}.sha256){pinned}")
    print(f"build with it: alfredfc build --detector-classes {published.classes} ... (or --detector-weights {dest})")
    return 0
