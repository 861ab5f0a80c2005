"""The mission's own error."""

from beesight.config.errors import BeesightError


class MissionError(BeesightError):
    """A mission step did not complete."""
