"""Boolean switches read from the environment: one parser for every ``AGREFINE_*`` flag.

:func:`env_flag` reads one flag: ``1``/``true``/``yes``/``on`` are true, ``0``/``false``/
``no``/``off`` and the empty string are false (case and surrounding blanks ignored), an unset
variable is ``default``; any other value is refused with :class:`EnvFlagError`, a user error
naming the variable (the CLI prints it as one line, exit status 2), never guessed.

The flags: ``AGREFINE_NO_KERNEL`` (numpy instead of the optional C kernels,
:mod:`agrefine.search.pairs`, :mod:`agrefine_sim.building`) and ``AGREFINE_FORK_SERVER``
(agrefine_ros's launcher forks its nodes from a pre-importing server; default true).
"""
from __future__ import annotations

import os
from typing import Mapping, Optional

from .errors import ProblemError

__all__ = ["EnvFlagError", "FALSE", "TRUE", "env_flag", "parse_flag"]

TRUE = ("1", "true", "yes", "on")
"""Values read as true (lower case, blanks stripped)."""
FALSE = ("0", "false", "no", "off", "")
"""Values read as false; the empty string is false (``FLAG=`` switches a flag off)."""


class EnvFlagError(ProblemError):
    """An environment flag has a value that is neither true nor false."""


def parse_flag(name: str, value: str) -> bool:
    """``value`` of flag ``name`` as a bool (see the module docstring); :class:`EnvFlagError` if neither."""
    word = value.strip().lower()
    if word in TRUE:
        return True
    if word in FALSE:
        return False
    shown = value if len(value) <= 40 else value[:37] + "..."
    raise EnvFlagError(f"environment variable {name}={shown!r}: expected one of "
                       f"{', '.join(TRUE)} (true) or {', '.join(v or repr(v) for v in FALSE)} (false)")


def env_flag(name: str, default: bool = False, environ: Optional[Mapping[str, str]] = None) -> bool:
    """Flag ``name`` of ``environ`` (default ``os.environ``): its bool, ``default`` if unset."""
    env = os.environ if environ is None else environ
    value = env.get(name)
    return default if value is None else parse_flag(name, value)
