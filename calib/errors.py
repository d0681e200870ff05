"""Exceptions raised by calib.

Every error that a user can cause derives from :class:`CalibrationError`, so a
robot script can catch one type.  The command line turns each of them into a
single line on stderr and a documented exit code (see :mod:`calib.cli.main`, the only place
the exit codes are defined).
"""

from __future__ import annotations


class CalibrationError(Exception):
    """Base class of every error that calib raises on purpose. Its text is always one line (any
    line break in a message, such as that of a printed array, becomes a space)."""

    def __str__(self) -> str:
        text = super().__str__()
        return " ".join(part.strip() for part in text.splitlines()) if "\n" in text or "\r" in text else text


class InputError(CalibrationError, ValueError):
    """An argument or a file has the wrong shape, type or value.

    Parameters
    ----------
    message : str
        What is wrong, in one line.
    source : str, optional
        The file or argument the problem is in; it is put in front of the message.
    """

    def __init__(self, message: str, source: str | None = None):
        self.source = source
        self.detail = message
        super().__init__(f"{source}: {message}" if source else message)

    def with_source(self, source: str) -> InputError:
        """Return the same error, naming ``source`` as the input it came from."""
        if self.source:
            return self
        return type(self)(self.detail, source)


class DegenerateConfigurationError(CalibrationError):
    """The data cannot determine the unknowns: too few points, rank loss, or a
    near-singular system.

    Attributes
    ----------
    rank : int or None
        Numerical rank of the linear system, where one was formed.
    condition_number : float or None
        Its 2-norm condition number (after column equilibration), where formed.
    """

    def __init__(self, message: str, *, rank: int | None = None,
                 condition_number: float | None = None):
        self.rank = rank
        self.condition_number = condition_number
        super().__init__(message)


class UsageError(Exception):
    """Command-line options that do not go together (exit code 2), such as an output that is
    one of the inputs. Raised by the command line only, never by the library's solvers."""


class PointsBehindCameraError(DegenerateConfigurationError):
    """Every point is behind the camera (camera-frame z ≤ 0) in the solved pose: the
    pixels cannot be images of these world points, usually through a sign or axis
    error in the world coordinates, or points paired with the wrong pixels."""


class ImageError(InputError):
    """An image file cannot be read or decoded."""


class MaskNotFoundError(CalibrationError):
    """The mask was not found in an image."""
