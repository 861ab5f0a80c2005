"""Exceptions of beesight's own, so callers never have to catch a bare cv2.error."""


class BeesightError(Exception):
    """Base of every error beesight raises on purpose."""


class ConfigError(BeesightError):
    """A configuration file or value is invalid.

    ``source`` is the file (or ``"<code>"`` for values built in Python), ``key`` the dotted
    key path; both are part of the message.
    """

    def __init__(self, reason: str, *, key: str = "", source: str = "<code>") -> None:
        self.reason = reason
        self.key = key
        self.source = source
        where = f"{source}: key '{key}'" if key else source
        super().__init__(f"{where}: {reason}")

    def located(self, *, source: str, prefix: str) -> "ConfigError":
        """The same error re-anchored under ``prefix`` in ``source``."""
        key = f"{prefix}.{self.key}" if prefix and self.key else (prefix or self.key)
        return ConfigError(self.reason, key=key, source=source)


class FrameError(BeesightError):
    """A camera frame cannot be used (empty, wrong dtype or channels, size change, bad time)."""


class FrameSizeChangedError(FrameError):
    """A stream's frame size changed: the flow must start again from the new size."""


class RatesError(BeesightError):
    """Body angular rates are missing or not finite."""


class MissingExtraError(BeesightError):
    """A command needs an optional part of the install (an extra) that is not there."""

    def __init__(self, extra: str, missing: list[str]) -> None:
        self.extra = extra
        self.missing = missing
        super().__init__(
            f"this command needs the '{extra}' extra: pip install 'beesight[{extra}]' "
            f"(missing: {', '.join(missing)})"
        )
