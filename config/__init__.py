"""Shared plumbing every stage may import (errors, the TOML schema) and the built-in
configuration as package data: defaults, fuzzy models, worlds, example missions."""
