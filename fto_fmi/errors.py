"""The project's exceptions: every error raised by fto_fmi derives from :class:`FtoError`."""

from __future__ import annotations


class FtoError(Exception):
    """Base class of all fto_fmi errors; its message is one line saying what, where and what to do."""


class ParameterError(FtoError, ValueError):
    """An observer, robot, scenario or FMU parameter is out of range or has the wrong shape."""


class SampleError(FtoError, ValueError):
    """Joint samples are malformed: wrong shapes, non-finite values, non-increasing time, name mismatch."""


class LogError(FtoError):
    """A log cannot be read or decoded; the message names the file and the place (topic, frame, index)."""


class CoreError(FtoError):
    """An observer run failed: the compiled core or an FMU reported an error, or an observer's state
    diverged (core and NumPy reference alike)."""


class BusError(FtoError):
    """A CAN bus cannot be opened or used (interface missing, channel down, server unreachable)."""
