"""Worlds: the obstacle model, world files, collision geometry, seeded conditions, top-down maps."""
