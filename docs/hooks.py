"""MkDocs hook: the API reference reads the source as the package ``beesight.*`` (the
checkout maps ``beesight.X`` onto the top-level folder ``X``; griffe wants a folder tree)."""

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("config", "vision", "control", "companion", "sitl")
SOURCE = ROOT / "build" / "docs-src"


def on_config(config, **kwargs):
    tree = SOURCE / "beesight"
    tree.mkdir(parents=True, exist_ok=True)
    for name in PACKAGES:
        link = tree / name
        if not link.exists():
            link.symlink_to(ROOT / name, target_is_directory=True)
    return config
