"""Errors a user can act on.

Every error that the CLI turns into a one-line message derives from :class:`OmnivoError`.
The message should name the file (or argument) and the problem.
"""


class OmnivoError(Exception):
    """Base class of errors reported to the user as one line, without a traceback."""


class SequenceError(OmnivoError):
    """A sequence folder, its calibration or one of its files is unusable."""


class ConfigError(OmnivoError):
    """A configuration file or a configuration mapping is invalid."""


class InputError(OmnivoError):
    """An image pair, an argument or an array passed by the user is invalid."""


class TrajectoryError(OmnivoError):
    """A trajectory file (TUM, KITTI, EuRoC) is missing or malformed; the message names the file and line."""
