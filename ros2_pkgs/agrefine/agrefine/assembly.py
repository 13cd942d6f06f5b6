"""Assembly of the composed controller ``C_c^X`` from local controllers as they arrive.

The coordinator's side of composition, ROS-free: controller documents of the subsystems
``S_1 … S_m`` arrive one by one (in any order, possibly of another problem); once every
subsystem has a solved controller they are composed
(:class:`~agrefine.composition.ComposedController`) and the guaranteed region
``V_1^0 ⋒ … ⋒ V_m^0`` is summarised (:func:`agrefine.wire.region_document`). A failed
subsystem or a failed composition is a refusal: no composed controller, no actuation.

Nothing received is trusted: every solved controller is first certified with the sound
operator (:func:`agrefine.certify.certify_controller`, as ``agrefine certify`` does; a few
milliseconds for a building8 subsystem, bounded in work and memory by the problem's own bounds,
and by a ``deadline``), and one that does not certify, or is refused by those bounds, is
refused like a malformed one (:class:`IgnoredController`, naming the first failing entry or the
bound); it is never composed. The three stages are separate so that a node can certify off its
executor thread: :meth:`ControllerAssembly.prepare` (decode and check the document),
:func:`certify` (pure: no state of the assembly), :meth:`ControllerAssembly.accept` (record,
compose); :meth:`ControllerAssembly.add` runs the three.
"""
from __future__ import annotations

from typing import Dict, List, Optional

from . import wire
from .certify import certify_controller
from .composition import ComposedController
from .controller import LocalController
from .errors import MessageFormatError, ProblemError
from .io.bounded import loads_json

__all__ = ["ControllerAssembly", "IgnoredController", "certify"]


class IgnoredController(ProblemError):
    """A controller document that is malformed or of another problem (reported, ignored)."""


class ControllerAssembly:
    """The local controllers of ``problem``'s subsystems received so far, and their composition.

    ``controllers``: ``{name: LocalController}``; ``composed`` and ``region`` (the guaranteed
    region document) are set once every subsystem has a solved, certified controller.
    ``refusals``: ``{name: why its last controller was ignored}``.
    """

    def __init__(self, problem):
        self.problem = problem
        self.names = [s.name for s in problem.subsystems]
        self.controllers: Dict[str, LocalController] = {}
        self.refusals: Dict[str, str] = {}
        self.composed: Optional[ComposedController] = None
        self.region: Optional[dict] = None

    @property
    def received(self) -> List[str]:
        """Subsystems with a controller, in the problem's order."""
        return [n for n in self.names if n in self.controllers]

    @property
    def missing(self) -> List[str]:
        """Subsystems without a controller yet."""
        return [n for n in self.names if n not in self.controllers]

    def add(self, name: str, doc, deadline: Optional[float] = None) -> Optional[str]:
        """Record the controller document ``doc`` (a dict, or JSON text) of subsystem ``name``:
        :meth:`prepare`, :func:`certify` (until ``deadline``, a :func:`time.monotonic` time),
        :meth:`accept`.

        Returns the reason for refusing the run (the subsystem failed, or the composition
        failed), else ``None``; composes when the last controller arrives. Raises
        :class:`IgnoredController` for a malformed document (JSON text is parsed within
        :func:`~agrefine.io.bounded.loads_json`'s bounds), one of another problem or of another
        subsystem, or one that does not certify.
        """
        ctrl = self.prepare(name, doc)
        try:
            certify(self.problem, ctrl, deadline)
        except IgnoredController as exc:
            raise self.refuse(name, str(exc)) from None
        return self.accept(name, ctrl)

    def prepare(self, name: str, doc) -> LocalController:
        """The decoded controller document ``doc`` of ``name``, checked to be of this problem and
        of that subsystem; :class:`IgnoredController` otherwise (noted for :meth:`timeout_reason`)."""
        try:
            if isinstance(doc, (str, bytes)):
                doc = loads_json(doc, what=f"controller document of {name}")
            ctrl = LocalController(doc if isinstance(doc, dict) else {})
        except (ProblemError, MessageFormatError) as exc:  # WireError, ControllerFileError
            raise self.refuse(name, f"{name}: malformed controller document ({exc})") from None
        except (ValueError, TypeError, IndexError, KeyError, AttributeError, ArithmeticError, MemoryError,
                RecursionError) as exc:  # anything else a hostile document makes the decoder raise
            raise self.refuse(name, f"{name}: malformed controller document ({type(exc).__name__}: "
                                    f"{str(exc)[:200]})") from None
        if ctrl.problem_hash != self.problem.hash:
            raise self.refuse(name, f"controller of subsystem {name} is for problem {ctrl.problem_hash}, "
                                     f"this coordinator runs problem {self.problem.hash}; ignored")
        if ctrl.name != name:
            raise self.refuse(name, f"controller of subsystem {ctrl.name} received as {name}'s; ignored")
        return ctrl

    def accept(self, name: str, ctrl: LocalController) -> Optional[str]:
        """Record the prepared, certified controller ``ctrl`` of ``name``; compose when it is the last.
        Returns the reason for refusing the run (the subsystem failed, the composition failed or is
        too large), else ``None``."""
        self.refusals.pop(name, None)
        self.controllers[name] = ctrl
        if ctrl.status != "solved":
            return f"subsystem {name} failed: {ctrl.reason}; no guaranteed composed controller"
        if self.missing:
            return None
        try:
            composed = ComposedController([self.controllers[n] for n in self.names])
            self.region = wire.region_document(composed)
        except ProblemError as exc:  # CompositionError
            return f"cannot compose: {exc}"
        except MemoryError as exc:  # the composition's own bound (composition.compose)
            return f"cannot compose: {exc}"
        self.composed = composed
        return None

    def refuse(self, name: str, why: str) -> IgnoredController:
        """Note why a controller of ``name`` was ignored (for :meth:`timeout_reason`); the error."""
        if name in self.names:
            self.refusals[name] = why
        return IgnoredController(why)

    def timeout_reason(self, seconds: float) -> str:
        """Why the run is refused when not every controller arrived within ``seconds``."""
        refused = "".join(f" ({self.refusals[n]})" for n in self.missing if n in self.refusals)
        return (f"no controller from {', '.join(self.missing)} within {seconds:g} s{refused}; "
                "no guaranteed composed controller")

    def summaries(self) -> Dict[str, dict]:
        """``{name: {status, reason, evaluations, refinement_sequence, seconds}}`` (run summary)."""
        return {n: c.data.summary() for n, c in self.controllers.items()}


def certify(problem, ctrl: LocalController, deadline: Optional[float] = None) -> None:
    """Certify a solved controller ``ctrl`` of ``problem`` (:func:`agrefine.certify.certify_controller`,
    until ``deadline``); :class:`IgnoredController` naming the first failing entry or why it was
    refused. A failed controller is not certified (it is never composed). Pure: safe in a thread."""
    if ctrl.status != "solved":
        return
    cert = certify_controller(problem, ctrl, deadline)
    if cert.refused is not None:
        raise IgnoredController(f"controller of {ctrl.name} refused by certification: {cert.refused}; ignored")
    if not cert.ok:
        raise IgnoredController(f"controller of {ctrl.name} does not certify ({cert.failed} of {cert.checked} "
                                f"entries fail; first: {cert.failures[0]}); ignored")
