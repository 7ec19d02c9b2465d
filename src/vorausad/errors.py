"""User-facing error types. The CLI turns each into one line on stderr and exit code 2.

Programming errors are not wrapped: they stay ordinary exceptions with tracebacks.
"""

from __future__ import annotations


class VorausadError(Exception):
    """Base class of every error caused by the user's input (files, options, models)."""


class DataError(VorausadError):
    """A data file or table is missing, malformed, or inconsistent (names file, cycle, signal)."""


class ConfigError(VorausadError):
    """An option or parameter value is invalid (unknown name, out of range)."""


class ModelFileError(VorausadError):
    """A saved model folder is missing, corrupt, foreign, or does not match the data."""


class TrainingError(VorausadError):
    """Training could not go on (e.g. the loss became NaN)."""
