"""Missions: the scripting API (:class:`Mission`), legs and their navigation, take-off, the
pre-flight checks, the run folder. ``from beesight.companion.mission import Mission``."""

__all__ = ["LegResult", "LinkError", "Mission", "MissionError", "MissionEvent"]
__all__ += ["PilotTookOver", "StopRequested"]


def __getattr__(name: str):
    """The API's names, imported on first use (the package's modules import each other)."""
    if name in __all__:
        from beesight.companion.mission import api

        return getattr(api, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
