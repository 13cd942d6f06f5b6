"""Bounded decoding of untrusted JSON and YAML documents.

Every limit is checked before the work it bounds: the size before decoding, the nesting
depth before parsing (so no ``RecursionError``), the expanded node count and the alias
budget while composing YAML (so an alias bomb or a huge list is refused before it is
built). Refusals raise a project error (:class:`~agrefine.errors.MessageFormatError` for
JSON, :class:`~agrefine.errors.ProblemError` for YAML, or the ``error`` class the caller
passes) whose message names the source and, where known, the line.

:func:`loads_json` also refuses what :func:`json.loads` lets through: ``NaN`` and
``Infinity`` constants, numbers that overflow to infinity, integers of more than 4300
digits, lone surrogates, and duplicate keys (a signed document must have one meaning).
:func:`load_yaml_bounded` is PyYAML's ``SafeLoader`` (no tags that build objects) with
budgets, and refuses duplicate keys (merge keys ``<<`` may still be overridden).
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Optional, Union

import numpy as np
import yaml
from yaml.composer import ComposerError
from yaml.constructor import ConstructorError
from yaml.events import AliasEvent

from ..errors import MessageFormatError, ProblemError

__all__ = [
    "JSON_MAX_BYTES", "JSON_MAX_DEPTH", "JSON_MAX_ITEMS", "MAX_DEPTH_LIMIT",
    "YAML_MAX_ALIASES", "YAML_MAX_BYTES", "YAML_MAX_DEPTH", "YAML_MAX_NODES",
    "load_yaml_bounded", "loads_json", "nesting_depth", "read_yaml_bounded",
]

JSON_MAX_BYTES = 8 * 2**20
"""Default size limit of a JSON document, bytes of UTF-8."""
JSON_MAX_DEPTH = 32
"""Default nesting limit of a JSON document (``[]`` is depth 1)."""
JSON_MAX_ITEMS = 2_000_000
"""Default limit on the values of a JSON document (containers and scalars, keys excluded)."""
YAML_MAX_BYTES = 2**20
"""Default size limit of a YAML document, bytes of UTF-8."""
YAML_MAX_DEPTH = 32
"""Default nesting limit of a YAML document (a top-level mapping is depth 1)."""
YAML_MAX_NODES = 100_000
"""Default limit on the nodes of a YAML document with every alias expanded (it bounds the
time of PyYAML's pure-Python composer; a generated 256-room building has 9 662)."""
YAML_MAX_ALIASES = 100
"""Default limit on the aliases (``*name``) of a YAML document."""
MAX_DEPTH_LIMIT = 200
"""Largest ``max_depth`` a caller may ask for: well within Python's recursion limit."""

Text = Union[str, bytes, bytearray, memoryview]


def _line_of(data: bytes, offset: int) -> int:
    return data.count(b"\n", 0, offset) + 1


def _utf8(data: Text, max_bytes: int, error: type, where: str) -> tuple:
    """``(bytes, str)`` of ``data`` after the size and UTF-8 checks."""
    if isinstance(data, str):
        if len(data) > max_bytes:          # each character is at least one byte
            raise error(f"{where}: larger than {max_bytes} bytes")
        try:
            raw = data.encode("utf-8")
        except UnicodeEncodeError as exc:
            raise error(f"{where}: not UTF-8 (lone surrogate at line "
                        f"{data.count(chr(10), 0, exc.start) + 1})") from None
    else:
        raw = bytes(data)
    if len(raw) > max_bytes:
        raise error(f"{where}: {len(raw)} bytes, larger than {max_bytes}")
    if isinstance(data, str):
        return raw, data
    try:
        return raw, raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{where}: not UTF-8 at line {_line_of(raw, exc.start)} "
                    f"(byte {exc.start})") from None


def _check_depth_limit(max_depth: int) -> None:
    if not 1 <= max_depth <= MAX_DEPTH_LIMIT:
        raise ValueError(f"max_depth must be in 1..{MAX_DEPTH_LIMIT}, got {max_depth}")


def nesting_depth(raw: bytes) -> int:
    """Largest ``[``/``{`` nesting of JSON text ``raw`` (bytes), counted outside strings.

    Vectorised (numpy), linear in ``len(raw)``, memory proportional to the number of
    quotes, backslashes and brackets. On valid JSON it is the exact depth; on any text it
    is at least the depth the JSON parser reaches before it stops, because a quote is taken
    as escaped exactly when an odd run of backslashes precedes it, as the parser does (a
    backslash outside a string stops the parser where it stands).
    """
    b = np.frombuffer(raw, dtype=np.uint8)
    brackets = np.flatnonzero((b == 0x5B) | (b == 0x5D) | (b == 0x7B) | (b == 0x7D))
    if brackets.size == 0:
        return 0
    quotes = np.flatnonzero(b == 0x22)
    slashes = np.flatnonzero(b == 0x5C)
    if slashes.size and quotes.size:
        new_run = np.ones(slashes.size, dtype=bool)
        new_run[1:] = np.diff(slashes) != 1
        run_start = slashes[np.maximum.accumulate(np.where(new_run, np.arange(slashes.size), 0))]
        run_len = slashes - run_start + 1          # backslashes in the run ending here
        j = np.minimum(np.searchsorted(slashes, quotes - 1), slashes.size - 1)
        before = np.where(slashes[j] == quotes - 1, run_len[j], 0)
        quotes = quotes[before % 2 == 0]
    outside = np.searchsorted(quotes, brackets) % 2 == 0
    kept = brackets[outside]
    step = np.where((b[kept] == 0x5B) | (b[kept] == 0x7B), 1, -1).astype(np.int32)
    return max(int(np.cumsum(step).max(initial=0)), 0)


class _Refused(Exception):
    """Raised inside the JSON parser's hooks; turned into the caller's error."""


def _refuse_constant(name: str):
    raise _Refused(f"non-finite number {name}")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise _Refused(f"number {text[:40]} overflows to infinity")
    return value


def _unique_pairs(pairs: list) -> dict:
    out = dict(pairs)
    if len(out) != len(pairs):
        seen = set()
        for key, _ in pairs:
            if key in seen:
                raise _Refused(f"duplicate key {key[:80]!r}")
            seen.add(key)
    return out


def _has_surrogate(text: str) -> bool:
    if text.isascii():
        return False
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return True
    return False


def _walk(doc: Any, max_items: int, error: type, where: str) -> None:
    """Refuse more than ``max_items`` values (keys excluded), or a string UTF-8 cannot encode.

    Iterative, and it stops at the first refusal; an escaped lone surrogate (``"\\ud800"``)
    would otherwise crash the first writer or publisher of the document.
    """
    count, stack = 0, [doc]
    while stack:
        value = stack.pop()
        count += 1
        if count > max_items:
            raise error(f"{where}: more than {max_items} values")
        if isinstance(value, dict):
            stack.extend(value.values())
            strings = [key for key in value if isinstance(key, str)]
        elif isinstance(value, (list, tuple)):
            stack.extend(value)
            continue
        else:
            strings = [value] if isinstance(value, str) else []
        for text in strings:
            if _has_surrogate(text):
                raise error(f"{where}: a string holds a lone surrogate "
                            f"({text[:40].encode('utf-8', 'backslashreplace').decode()!r})")


def loads_json(data: Text, max_bytes: int = JSON_MAX_BYTES, max_depth: int = JSON_MAX_DEPTH,
               max_items: int = JSON_MAX_ITEMS, *, what: str = "JSON document",
               error: type = MessageFormatError) -> Any:
    """Parse one JSON document from ``str`` or UTF-8 ``bytes`` within the given bounds.

    ``max_bytes`` (UTF-8 size) is checked before decoding, ``max_depth`` (nesting of
    arrays and objects, at most :data:`MAX_DEPTH_LIMIT`) before parsing, ``max_items``
    (values, keys excluded) after. Refusals raise ``error`` (a project error type) with a
    message starting with ``what``; nothing else is raised for any input.
    """
    _check_depth_limit(max_depth)
    raw, text = _utf8(data, max_bytes, error, what)
    depth = nesting_depth(raw)
    if depth > max_depth:
        raise error(f"{what}: nested {depth} deep, more than {max_depth}")
    try:
        doc = json.loads(text, parse_constant=_refuse_constant, parse_float=_finite_float,
                         object_pairs_hook=_unique_pairs)
    except _Refused as exc:
        raise error(f"{what}: {exc}") from None
    except json.JSONDecodeError as exc:
        raise error(f"{what}: not JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}") from None
    except ValueError as exc:              # e.g. an integer of more than 4300 digits
        raise error(f"{what}: {exc}") from None
    _walk(doc, max_items, error, what)
    return doc


class _OverBudget(ComposerError):
    """A YAML document exceeds a budget (depth, nodes, aliases) or aliases itself."""


class _Bounds:
    """Counts nodes (aliases expanded), depth and aliases while composing (a loader mixin)."""

    def __init__(self, stream: str, max_nodes: int, max_depth: int, max_aliases: int):
        super().__init__(stream)
        self.anchors = {}           # the composer's (libyaml's loader does not run Composer.__init__)
        self.max_nodes, self.max_depth, self.max_aliases = max_nodes, max_depth, max_aliases
        self.nodes = self.depth = self.aliases = 0
        self.expanded = {}          # id(node) -> nodes it stands for, once composed

    def _count(self, n: int, mark) -> None:
        self.nodes += n
        if self.nodes > self.max_nodes:
            raise _OverBudget(None, None, f"more than {self.max_nodes} nodes "
                                "(aliases expanded)", mark)

    def compose_node(self, parent, index):
        """Compose one node, refusing it if it exceeds the depth, node or alias budget."""
        if self.check_event(AliasEvent):
            event = self.peek_event()
            node = self.anchors.get(event.anchor)
            if node is not None:            # an unknown anchor is reported by PyYAML
                self.aliases += 1
                if self.aliases > self.max_aliases:
                    raise _OverBudget(None, None,
                                        f"more than {self.max_aliases} aliases", event.start_mark)
                if id(node) not in self.expanded:
                    raise _OverBudget(None, None, f"alias *{event.anchor} refers to a node "
                                        "that contains it", event.start_mark)
                self._count(self.expanded[id(node)], event.start_mark)
            return super().compose_node(parent, index)
        mark = self.peek_event().start_mark
        self.depth += 1
        if self.depth > self.max_depth:
            raise _OverBudget(None, None, f"nested more than {self.max_depth} deep", mark)
        before = self.nodes
        self._count(1, mark)
        node = super().compose_node(parent, index)
        self.depth -= 1
        self.expanded[id(node)] = self.nodes - before
        return node

    def construct_mapping(self, node, deep=False):
        """A dict of a mapping node; a key given twice (outside merges) is refused."""
        if isinstance(node, yaml.MappingNode):
            seen = set()
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=deep)
                try:
                    duplicate = key in seen
                    seen.add(key)
                except TypeError:           # unhashable: reported by PyYAML below
                    continue
                if duplicate:
                    raise ConstructorError("while constructing a mapping", node.start_mark,
                                           f"duplicate key {str(key)[:80]!r}", key_node.start_mark)
        return super().construct_mapping(node, deep=deep)


class _BoundedLoader(_Bounds, yaml.SafeLoader):
    """``SafeLoader`` with the budgets of :class:`_Bounds`: the reference, and every error message."""


_FastBoundedLoader = None
if yaml.__with_libyaml__:  # the same composer, constructor and budgets on libyaml's events (faster)
    class _FastBoundedLoader(_Bounds, yaml.CSafeLoader, yaml.composer.Composer):  # noqa: F811
        get_single_node = yaml.composer.Composer.get_single_node  # PyYAML's composer, not libyaml's


def load_yaml_bounded(data: Text, max_bytes: int = YAML_MAX_BYTES,
                      max_aliases: int = YAML_MAX_ALIASES, max_nodes: int = YAML_MAX_NODES,
                      max_depth: int = YAML_MAX_DEPTH, *, source: Optional[str] = None,
                      error: type = ProblemError, hint: str = "") -> Any:
    """Parse one YAML document (``str`` or UTF-8 ``bytes``) with PyYAML's safe loader, bounded.

    Refused with ``error`` (default :class:`~agrefine.errors.ProblemError`), the message
    starting with ``source`` (a file name, or "YAML document") and naming the line and
    column: more than ``max_bytes`` bytes (checked before decoding), non-UTF-8 or
    non-printable characters, nesting deeper than ``max_depth``, more than ``max_aliases``
    aliases, more than ``max_nodes`` nodes with every alias expanded (checked while
    composing, so an alias bomb or a huge list is never built), a recursive alias, a
    duplicate key, malformed YAML, or a scalar that cannot be built (a 13th month, an
    integer of more than 4300 digits). ``hint`` ends the message of a refusal for the bytes
    or the nodes (how to raise them: :mod:`agrefine.budget`).
    """
    _check_depth_limit(max_depth)
    where = source or "YAML document"
    raw, text = _utf8(data, max_bytes, error, where)
    if _FastBoundedLoader is not None:  # whatever it refuses, the reference loader below explains
        try:
            doc = _FastBoundedLoader(text, max_nodes=max_nodes, max_depth=max_depth,
                                     max_aliases=max_aliases).get_single_data()
            _walk(doc, max_nodes, error, where)
            return doc
        except Exception:  # noqa: BLE001 - the reference loader decides
            pass
    loader = None
    try:
        loader = _BoundedLoader(text, max_nodes=max_nodes, max_depth=max_depth,
                                max_aliases=max_aliases)
        doc = loader.get_single_data()
    except yaml.reader.ReaderError as exc:
        raise error(f"{where}: {exc.reason} at line "
                    f"{text.count(chr(10), 0, exc.position) + 1}") from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        kind = "refused" if isinstance(exc, _OverBudget) else "malformed YAML"
        more = hint if kind == "refused" and "nodes" in str(exc.problem) else ""
        raise error(f"{where}: {kind}{at}: {exc.problem or exc.context}{more}") from None
    except yaml.YAMLError as exc:
        raise error(f"{where}: malformed YAML: {exc}") from None
    except (ValueError, OverflowError) as exc:      # a scalar no Python value has
        raise error(f"{where}: {exc}") from None
    finally:
        if loader is not None:
            loader.dispose()
    _walk(doc, max_nodes, error, where)
    return doc


def read_yaml_bounded(path, max_bytes: int = YAML_MAX_BYTES, *, what: str = "file",
                      error: type = ProblemError, hint: str = "", **limits) -> Any:
    """Read and parse the YAML file ``path`` with :func:`load_yaml_bounded`.

    At most ``max_bytes + 1`` bytes are read; an unreadable file raises ``error`` naming
    ``what`` and the path. ``limits`` are the other keywords of :func:`load_yaml_bounded`.
    """
    path = Path(path)
    try:
        with path.open("rb") as f:
            raw = f.read(max_bytes + 1)
            size = max(len(raw), os.fstat(f.fileno()).st_size)
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror}") from None
    if len(raw) > max_bytes:  # the file's size, not the bytes read to find out
        raise error(f"{path}: {size} bytes, larger than {max_bytes}{hint}")
    return load_yaml_bounded(raw, max_bytes, source=str(path), error=error, hint=hint, **limits)
