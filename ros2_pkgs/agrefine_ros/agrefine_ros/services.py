"""The services' types (``agrefine_interfaces/srv``), if that package is installed.

:func:`service_types` returns the ``ControlInput`` and ``SubsystemStatus`` service classes, or
``None`` when ``agrefine_interfaces`` is not importable (an install without the rosidl build, such
as the Docker image): the nodes then serve no service and say so, and everything else works.
"""
from __future__ import annotations

from typing import Any, NamedTuple, Optional

__all__ = ["ServiceTypes", "service_types"]


class ServiceTypes(NamedTuple):
    """The service classes of ``agrefine_interfaces.srv``."""

    ControlInput: Any
    SubsystemStatus: Any


def service_types() -> Optional[ServiceTypes]:
    """The service classes, or ``None`` if ``agrefine_interfaces`` is not installed."""
    try:
        from agrefine_interfaces.srv import ControlInput, SubsystemStatus
    except ImportError:
        return None
    return ServiceTypes(ControlInput, SubsystemStatus)
