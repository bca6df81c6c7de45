"""Bounded JSON / YAML parsing for every document gaitdeck reads from outside: parameter files,
robot profiles, request bodies, bridge messages.

A document from a stranger must not cost more than its size: the limits hold before and while
parsing, not after. What is refused, with the line and column or the field path:

* more than ``max_bytes`` of text;
* nesting deeper than ``max_depth``;
* more than ``max_nodes`` values once YAML aliases are expanded (a 300-byte "billion laughs"
  file is a few aliases of aliases; its expansion is counted without being built);
* more than ``max_aliases`` aliases, and integers of more than ``max_int_digits`` digits;
* a key that appears twice in one mapping (JSON and YAML would silently keep the last);
* NaN and infinity literals in JSON where ``allow_nan`` is false.

Error messages quote at most :data:`QUOTE_CHARS` characters of the input (:func:`quote`).
"""

from __future__ import annotations

import json
import reprlib
from dataclasses import dataclass
from typing import Any

import yaml

from .errors import InputError

QUOTE_CHARS = 200
_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxdict, _REPR.maxlist, _REPR.maxtuple, _REPR.maxset = 3, 6, 6, 6, 6
_REPR.maxstring, _REPR.maxother, _REPR.maxlong = 80, 80, 40


def quote(value: Any, limit: int = QUOTE_CHARS) -> str:
    """``repr(value)`` cut to at most ``limit`` characters, in bounded time and memory whatever
    the value holds (an alias bomb's shared lists are not walked out)."""
    text = _REPR.repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def clip(text: str, limit: int = QUOTE_CHARS) -> str:
    """``text`` cut to at most ``limit`` characters (for messages that embed another message)."""
    return text if len(text) <= limit else text[: limit - 3] + "..."


class DocumentError(InputError):
    """A document that cannot be read: not JSON / YAML, or over one of its limits. ``field`` is
    the dotted path where known ("" for the whole document)."""


class DocumentTooLargeError(DocumentError):
    """A document larger than the reader takes (HTTP 413)."""


@dataclass(frozen=True)
class Limits:
    """What one document may cost. The defaults fit a robot profile; a parameter set is far
    smaller (see ``gait.params_io.PARAMS_LIMITS``)."""

    max_bytes: int = 1 << 20
    max_depth: int = 32
    max_nodes: int = 200_000
    max_aliases: int = 200
    max_int_digits: int = 30
    allow_nan: bool = True  # NaN reaches the schema, which names the field that holds it


DEFAULT_LIMITS = Limits()


def parse_document(text: str | bytes, fmt: str = "auto", limits: Limits = DEFAULT_LIMITS, what: str = "document") -> Any:
    """Parse ``text`` as JSON, YAML or (``auto``) JSON when it starts with ``{`` or ``[``, else YAML.
    Raises :class:`DocumentError` naming the place and the reason."""
    size = len(text) if isinstance(text, bytes) or text.isascii() else len(text.encode("utf-8", "surrogatepass"))
    if size > limits.max_bytes:
        raise DocumentTooLargeError("", f"the {what} is {size} bytes; at most {limits.max_bytes} are read")
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as e:
            raise DocumentError("", f"the {what} is not UTF-8 text (byte {e.start})") from None
    if fmt == "json" or (fmt == "auto" and text.lstrip()[:1] in ("{", "[")):
        return parse_json(text, limits, what)
    if fmt not in ("yaml", "auto"):
        raise ValueError(f"fmt must be json, yaml or auto, not {fmt!r}")
    return parse_yaml(text, limits, what)


# ---------------------------------------------------------------------------------------- JSON
class _BigInt:
    __slots__ = ("digits",)

    def __init__(self, digits: int):
        self.digits = digits


def _field(path: list) -> str:
    return ".".join(str(p) for p in path)


def parse_json(text: str, limits: Limits = DEFAULT_LIMITS, what: str = "document") -> Any:
    def pairs(items):
        out = {}
        for key, value in items:
            if key in out:
                raise DocumentError(key, f"the key {quote(key)} appears twice in one object")
            out[key] = value
        return out

    def integer(s: str):
        digits = len(s) - (s[0] == "-")
        return int(s) if digits <= limits.max_int_digits else _BigInt(digits)

    def constant(name: str):
        if limits.allow_nan:
            return float(name)
        raise DocumentError("", f"{name} is not JSON (NaN and infinity have no JSON form)")

    try:
        doc = json.loads(text, object_pairs_hook=pairs, parse_int=integer, parse_constant=constant)
    except DocumentError:
        raise
    except RecursionError:
        raise DocumentError("", f"the {what} nests deeper than {limits.max_depth} levels") from None
    except ValueError as e:  # JSONDecodeError carries the line and column
        raise DocumentError("", f"the {what} is not valid JSON: {clip(str(e), 160)}") from None
    _check_tree(doc, limits, what)
    return doc


def _check_tree(doc: Any, limits: Limits, what: str) -> None:
    """Depth, size and integer digits of a parsed tree, without recursion."""
    stack = [(doc, [], 1)]
    nodes = 0
    while stack:
        value, path, depth = stack.pop()
        nodes += 1
        if nodes > limits.max_nodes:
            raise DocumentError("", f"the {what} holds more than {limits.max_nodes} values")
        if depth > limits.max_depth:
            raise DocumentError(_field(path), f"nests deeper than {limits.max_depth} levels")
        if isinstance(value, _BigInt):
            raise DocumentError(_field(path), f"an integer of {value.digits} digits (at most {limits.max_int_digits})")
        if isinstance(value, dict):
            stack.extend((v, path + [k], depth + 1) for k, v in value.items())
        elif isinstance(value, list):
            stack.extend((v, path + [i], depth + 1) for i, v in enumerate(value))


# ---------------------------------------------------------------------------------------- YAML
def _at(mark) -> str:
    return f"line {mark.line + 1}, column {mark.column + 1}" if mark is not None else "somewhere"


class _BoundedLoader(yaml.SafeLoader):
    """PyYAML's safe loader with the limits checked while composing (depth, aliases) and on
    the composed graph before anything is built (expanded size); duplicate keys and huge
    integers are refused while constructing."""

    limits: Limits = DEFAULT_LIMITS

    def __init__(self, stream):
        super().__init__(stream)
        self._depth = 0
        self._aliases = 0

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > self.limits.max_aliases:
                raise DocumentError("", f"{_at(self.peek_event().start_mark)}: more than {self.limits.max_aliases} "
                                        "aliases (*name)")
        self._depth += 1
        try:
            if self._depth > self.limits.max_depth:
                raise DocumentError("", f"{_at(self.peek_event().start_mark)}: nests deeper than "
                                        f"{self.limits.max_depth} levels")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge" or not isinstance(key_node, yaml.ScalarNode):
                    continue
                key = (key_node.tag, key_node.value)
                if key in seen:
                    raise DocumentError(str(key_node.value)[:QUOTE_CHARS],
                                        f"{_at(key_node.start_mark)}: the key {quote(key_node.value)} appears twice "
                                        f"in one mapping (first at {_at(seen[key])})")
                seen[key] = key_node.start_mark
        return super().construct_mapping(node, deep=deep)

    def construct_yaml_int(self, node):
        digits = sum(c.isdigit() for c in str(node.value))
        if digits > self.limits.max_int_digits:
            raise DocumentError("", f"{_at(node.start_mark)}: an integer of {digits} digits "
                                    f"(at most {self.limits.max_int_digits})")
        return super().construct_yaml_int(node)


_BoundedLoader.add_constructor("tag:yaml.org,2002:int", _BoundedLoader.construct_yaml_int)


def _expanded_size(root, limit: int) -> int:
    """The number of nodes ``root`` stands for with every alias expanded, computed on the
    shared graph (each distinct node once) and capped just above ``limit``."""
    sizes: dict[int, int] = {}
    stack = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        if id(node) in sizes:
            continue
        kids = []
        if isinstance(node, yaml.SequenceNode):
            kids = node.value
        elif isinstance(node, yaml.MappingNode):
            kids = [n for pair in node.value for n in pair]
        if not children_done:
            stack.append((node, True))
            stack.extend((k, False) for k in kids if id(k) not in sizes)
            continue
        sizes[id(node)] = min(limit + 1, 1 + sum(sizes.get(id(k), 1) for k in kids))
    return sizes.get(id(root), 1)


def parse_yaml(text: str, limits: Limits = DEFAULT_LIMITS, what: str = "document") -> Any:
    loader_class = type("Loader", (_BoundedLoader,), {"limits": limits})
    loader = None
    try:
        loader = loader_class(text)  # its reader refuses control characters at once
        root = loader.get_single_node()
        if root is None:
            return None
        if _expanded_size(root, limits.max_nodes) > limits.max_nodes:
            raise DocumentError("", f"the {what} expands to more than {limits.max_nodes} values (aliases count as "
                                    "what they stand for)")
        return loader.construct_document(root)
    except DocumentError:
        raise
    except RecursionError:
        raise DocumentError("", f"the {what} nests deeper than {limits.max_depth} levels") from None
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        problem = e.problem or e.context or "not valid YAML"
        raise DocumentError("", f"the {what} is not valid YAML: {_at(mark)}: {clip(problem, 160)}") from None
    except yaml.YAMLError as e:
        raise DocumentError("", f"the {what} is not valid YAML: {clip(str(e), 160)}") from None
    finally:
        if loader is not None:
            loader.dispose()
