"""Errors agrefine reports to users.

:class:`ProblemError` is a user error (bad problem file, inconsistent
decomposition, …): the CLI prints its message without a traceback and exits
with status 2. The others signal results that cannot be used as asked.
"""

__all__ = ["shown", "one_line", "ProblemError", "NotMonotone", "ControllerFileError", "CompositionError", "OutputError",
           "OutsideGuarantee", "BudgetError",
           "KeystoreError", "MessageFormatError", "AuthenticationError", "DuplicateMessage"]


class ProblemError(ValueError):
    """The problem description is invalid; the message names the key or index."""


class NotMonotone(ProblemError):
    """The model is not monotone on the checked domain (for any orthant order, or in an input or
    disturbance): the monotone reach method does not apply to it."""


class ControllerFileError(ProblemError):
    """A controller file is malformed, of another version, or of another problem."""


class CompositionError(ProblemError):
    """Local controllers cannot be composed (missing subsystem, other problem)."""


class OutputError(ProblemError):
    """An output file (``--json``, controller files) could not be written; none was half written."""


class BudgetError(ProblemError):
    """The work of a command is beyond its budget (refused before it starts), or its time or memory
    budget ran out (:mod:`agrefine.budget`); the message names the budget and how to raise it."""


class OutsideGuarantee(RuntimeError):
    """The state is not in the valid set of the current plan step: no guaranteed input."""


class KeystoreError(ProblemError):
    """A keystore is missing, malformed, unsafe (a readable private key) or would be overwritten."""


class MessageFormatError(ValueError):
    """A document received on the wire is refused: too large, too deep, not UTF-8, not JSON, …"""


class AuthenticationError(MessageFormatError):
    """A message is refused as unauthenticated: unsigned, unknown or unexpected signer, bad
    signature, another topic, problem or run, or a replayed sequence number."""


class DuplicateMessage(AuthenticationError):
    """The very envelope already accepted, delivered again (a latched sample after a reconnection):
    nothing new, ignored without a report."""


def shown(value, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters (messages stay one short line)."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def one_line(text, limit: int = 200) -> str:
    """``text`` (e.g. an exception's message) on one line, cut to ``limit`` characters."""
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."
