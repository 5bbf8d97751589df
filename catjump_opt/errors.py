"""Exceptions with messages that name the offending key or value."""

from __future__ import annotations


class CatjumpError(Exception):
    """Base class of every error raised on purpose by catjump_opt."""


class ConfigError(CatjumpError, ValueError):
    """A configuration value is missing, unknown, of the wrong type or non-physical.

    Parameters
    ----------
    path : str
        Key path of the offending value, e.g. ``robot.m[2]`` or ``phases[2].duration.max``.
    message : str
        What is wrong with it.
    """

    def __init__(self, path: str, message: str):
        self.path = path
        self.message = message
        super().__init__(f"{path}: {message}" if path else message)


class SingularityError(CatjumpError, ValueError):
    """A map was evaluated too close to a kinematic singularity."""


class SimulationError(CatjumpError, RuntimeError):
    """The simulation diverged or produced a non-finite state."""
