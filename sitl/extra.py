"""The SITL's dependencies are the ``sim`` extra (``pip install 'beesight[sim]'``); a board's
plain install flies without them. A SITL command run without them says which extra to install."""

from __future__ import annotations

import functools
import importlib.util
from collections.abc import Callable

from beesight.config.errors import MissingExtraError

SIM_MODULES = {
    "jsbsim": "jsbsim",
    "moderngl": "moderngl",
    "skimage": "scikit-image",
    "matplotlib": "matplotlib",
}
"""Import name -> distribution of what ``beesight[sim]`` installs."""


def missing_sim_modules() -> list[str]:
    """The distributions of the ``sim`` extra that are not installed."""
    return [dist for mod, dist in SIM_MODULES.items() if importlib.util.find_spec(mod) is None]


def needs_sim(command: Callable) -> Callable:
    """``command`` that first checks the ``sim`` extra is installed (a MissingExtraError
    naming it and what is missing otherwise)."""

    @functools.wraps(command)
    def checked(*args, **kwargs):
        missing = missing_sim_modules()
        if missing:
            raise MissingExtraError("sim", missing)
        return command(*args, **kwargs)

    return checked
