"""Errors agrefine reports to users.

:class:`ProblemError` is a user error (bad problem file, inconsistent
decomposition, …): the CLI prints its message without a traceback and exits
with status 2. The others signal results that cannot be used as asked.
"""

__all__ = ["ProblemError", "ControllerFileError", "CompositionError", "OutsideGuarantee"]


class ProblemError(ValueError):
    """The problem description is invalid; the message names the key or index."""


class ControllerFileError(ProblemError):
    """A controller file is malformed, of another version, or of another problem."""


class CompositionError(ProblemError):
    """Local controllers cannot be composed (missing subsystem, other problem)."""


class OutsideGuarantee(RuntimeError):
    """The state is not in the valid set of the current plan step: no guaranteed input."""
