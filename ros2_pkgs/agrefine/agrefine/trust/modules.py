"""Trusted model modules: a problem file runs the code it names, so only from modules the user trusts.

A problem file names code (``system.model: "module:callable"``): a model factory is imported only
from a trusted module (:func:`trusted_modules`: :data:`DEFAULT_TRUSTED_MODULES`, the
``AGREFINE_TRUSTED_MODULES`` environment variable, ``--trust-module``), never from a name the file
alone chose.
"""
from __future__ import annotations

import importlib
import importlib.util
import inspect
import os
import re

from ..errors import ProblemError, shown

__all__ = ["trusted_modules", "load_factory", "DEFAULT_TRUSTED_MODULES", "TRUSTED_MODULES_ENV"]

#: Modules whose callables ``system.model`` may name without being trusted explicitly.
DEFAULT_TRUSTED_MODULES = ("agrefine_sim.building", "agrefine_sim.robots", "agrefine_sim.dcdc")
#: Environment variable: more trusted modules, comma-separated (a package trusts its submodules).
TRUSTED_MODULES_ENV = "AGREFINE_TRUSTED_MODULES"

_MODULE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*\Z")


def trusted_modules(extra=()) -> tuple:
    """The modules ``system.model`` may import from: the defaults, ``$AGREFINE_TRUSTED_MODULES``
    (comma-separated) and ``extra`` (the CLI's ``--trust-module``). A package trusts its submodules."""
    env = os.environ.get(TRUSTED_MODULES_ENV, "").split(",")
    return tuple(dict.fromkeys(m.strip() for m in (*DEFAULT_TRUSTED_MODULES, *env, *extra) if m.strip()))


def load_factory(ref, where, trusted=None):
    """The model factory named by ``'module:callable'``, refused unless ``module`` is trusted.

    trusted: module names (default :func:`trusted_modules`); ``module`` must be one of them
    or inside one, checked before anything is imported. The callable must be a public
    function or class defined in that module (not one it imports, such as ``os.system``).
    """
    if not isinstance(ref, str) or ref.count(":") != 1:
        raise ProblemError(f"{where}: expected 'module:callable', got {shown(ref)}")
    mod_name, _, attr = ref.partition(":")
    if not _MODULE.match(mod_name) or not attr.isidentifier() or attr.startswith("_"):
        raise ProblemError(f"{where}: expected 'module:callable' with a public callable, got {shown(ref)}")
    top = mod_name.split(".")[0]
    if importlib.util.find_spec(top) is None:  # finding a top-level module runs none of its code
        raise ProblemError(f"{where}: cannot import module {mod_name!r}: no module named {top!r}")
    trusted = trusted_modules() if trusted is None else tuple(trusted)
    if not any(mod_name == t or mod_name.startswith(t + ".") for t in trusted):
        raise ProblemError(f"{where}: module {mod_name!r} is not trusted (trusted: {', '.join(trusted)}); "
                           f"a problem file runs the code it names: trust a module with --trust-module "
                           f"{mod_name} or {TRUSTED_MODULES_ENV}")
    try:
        module = importlib.import_module(mod_name)
    except ImportError as exc:
        raise ProblemError(f"{where}: cannot import module {mod_name!r}: {exc}") from None
    factory = getattr(module, attr, None)
    if factory is None:
        raise ProblemError(f"{where}: module {mod_name!r} has no attribute {attr!r}")
    if not (inspect.isfunction(factory) or inspect.isclass(factory)) or factory.__module__ != mod_name:
        raise ProblemError(f"{where}: {ref!r} is not a model factory (a function or class defined in "
                           f"{mod_name})")
    return factory
