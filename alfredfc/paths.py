"""Where the files that ship with the package live: recipes/ and manifests/.

In the repository they sit at the top level; a wheel carries them inside the package (pyproject.toml maps the
packages ``alfredfc.recipes`` and ``alfredfc.manifests`` onto those folders), so an installed alfredfc finds them
beside its modules and a checkout (or an editable install) finds them beside the package folder.
"""

from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent


def _shipped(name: str) -> Path:
    inside = PACKAGE_DIR / name
    return inside if inside.is_dir() else PACKAGE_DIR.parent / name


RECIPES_DIR = _shipped("recipes")
MANIFESTS_DIR = _shipped("manifests")
DEFAULT_RECIPE = RECIPES_DIR / "alfred-fc.toml"
DATASHEET = PACKAGE_DIR.parent / "DATASHEET.md"  # the export's dataset card is made of it (a checkout's file)
ALFRED_LICENSE = PACKAGE_DIR / "export" / "LICENSE-ALFRED"  # ALFRED's MIT notice, carried by every export
