"""Named exceptions of the solver core. Every bad input raises one of these."""
import difflib


class IKError(Exception):
    """Base class of every error the solver core raises on purpose."""


class ConfigError(IKError, ValueError):
    """A robot description or parameter file is inconsistent or incomplete.

    ``parameter`` names the offending entry when one can be named.
    """

    def __init__(self, message, parameter=None):
        super().__init__(message if parameter is None else f"{parameter}: {message}")
        self.parameter = parameter


class EmptyChainError(ConfigError):
    """The kinematic chain has no movable joint."""


class InvalidTargetError(IKError, ValueError):
    """The target pose is not a finite rigid transform."""


class InvalidSeedError(IKError, ValueError):
    """The seed has the wrong length, is not finite, or lies outside the limits."""


class InvalidOptionError(IKError, ValueError):
    """An unknown solver option, or a value outside its allowed range."""


def nearest(name: str, known) -> str | None:
    """The name of ``known`` nearest ``name`` (difflib's ratio, at least 0.6), or None."""
    match = difflib.get_close_matches(name, list(known), n=1)
    return match[0] if match else None


def closest(name: str, known) -> str:
    """The end of an "unknown ..." message: "did you mean 'x'?" with the known name
    nearest ``name``, or the known names when none is near."""
    match = nearest(name, known)
    return f"did you mean {match!r}?" if match else f"known: {', '.join(sorted(known))}"
