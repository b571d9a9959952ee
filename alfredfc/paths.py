"""Where the files that ship with the package live: recipes/, manifests/ and DATASHEET.md.

In the repository they sit at the top level; a wheel carries them inside the package (pyproject.toml maps the
packages ``alfredfc.recipes``, ``alfredfc.manifests`` and ``alfredfc.datasheet`` onto them), so an installed
alfredfc finds them beside its modules and a checkout (or an editable install) finds them beside the package folder.
"""

from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent


def _shipped(inside: str, top_level: str) -> Path:
    """``inside`` the installed package when it is there, else ``top_level`` of the checkout."""
    return PACKAGE_DIR / inside if (PACKAGE_DIR / inside).exists() else PACKAGE_DIR.parent / top_level


RECIPES_DIR = _shipped("recipes", "recipes")
MANIFESTS_DIR = _shipped("manifests", "manifests")
DEFAULT_RECIPE = RECIPES_DIR / "alfred-fc.toml"
DEFAULT_TRAIN_RECIPE = RECIPES_DIR / "shefu.toml"
DATASHEET = _shipped("datasheet/DATASHEET.md", "DATASHEET.md")  # the export's dataset card is made of it
ALFRED_LICENSE = PACKAGE_DIR / "export" / "LICENSE-ALFRED"  # ALFRED's MIT notice, carried by every export
