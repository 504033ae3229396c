"""Exceptions of the package.

Every error that a user can cause derives from :class:`PipelineError`; the command line
prints such an error as one line and exits with code 2, never with a traceback.
"""

from __future__ import annotations


class PipelineError(Exception):
    """Base class of the errors a user can cause (bad input, impossible requests)."""


class InvalidParameter(PipelineError, ValueError):
    """An argument has an impossible value.

    Parameters
    ----------
    name : str
        The argument (or study key path) at fault, e.g. ``"sides"`` or ``"shapes[1].m"``.
    value : object
        The offending value.
    reason : str
        What is expected instead, e.g. ``"must be >= 3"``.
    """

    def __init__(self, name: str, value, reason: str):
        self.name = name
        self.value = value
        self.reason = reason
        super().__init__(f"{name} = {value!r}: {reason}")


class BackendUnavailable(PipelineError, RuntimeError):
    """The requested array backend (CuPy) cannot be used on this machine."""


class PackingError(PipelineError, RuntimeError):
    """A packer could not produce the requested configuration (step budget, divergence)."""


class StudyError(PipelineError):
    """A study file is malformed; the message names the key path and the value."""


class StoreError(PipelineError):
    """A results store cannot be used (made by another study, unreadable, locked)."""
