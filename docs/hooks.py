"""MkDocs hook: the API reference reads the source as the package ``beesight.*`` (the
checkout maps ``beesight.X`` onto the top-level folder ``X``; griffe wants a folder tree).
The tree is made when MkDocs loads this hook, before mkdocstrings reads its ``paths``."""

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("config", "vision", "control", "companion", "sitl")
SOURCE = ROOT / "build" / "docs-src"


def _link_tree() -> None:
    tree = SOURCE / "beesight"
    tree.mkdir(parents=True, exist_ok=True)
    for name in PACKAGES:
        link = tree / name
        if not link.exists():
            link.symlink_to(ROOT / name, target_is_directory=True)


_link_tree()


def on_config(config, **kwargs):
    _link_tree()
    return config
