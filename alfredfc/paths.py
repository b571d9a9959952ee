"""Where the files that ship beside the package live (recipes/, manifests/ at the repository root)."""

from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parent.parent
RECIPES_DIR = PROJECT_ROOT / "recipes"
MANIFESTS_DIR = PROJECT_ROOT / "manifests"
DEFAULT_RECIPE = RECIPES_DIR / "alfred-fc.toml"
