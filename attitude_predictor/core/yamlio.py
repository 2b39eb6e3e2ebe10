"""Bounded YAML loading: the one loader behind every YAML file the package reads.

:func:`load_yaml` reads a document with PyYAML's safe schema, within three bounds
checked while the document is composed, before any Python object is built:

* ``max_bytes``: the text's size (UTF-8 bytes);
* ``max_depth``: the nesting of sequences and mappings, counted through aliases
  (a deep document is refused with a message, not a ``RecursionError``);
* ``max_nodes``: the number of nodes the document stands for once every alias is
  expanded (an alias bomb, anchors of anchors, is refused after a few thousand nodes
  of work, not after gigabytes).

:func:`load_ros_params_yaml` reads a ROS 2 parameters file the way rcl does
(``rcl_yaml_param_parser``), under the same bounds: quoted scalars are strings; an
unquoted scalar is a bool if it is one of ``y Y yes Yes YES true True TRUE on On ON``
(or the ``n``/``no``/``false``/``off`` forms), else an integer if C ``strtol`` with base 0
reads all of it into 64 bits (``10``, ``-3``, ``0x1f``, ``017`` = 15), else a double if
it is ``.inf``/``.nan`` (with sign, three spellings) or C ``strtod`` reads all of it without
a range error (``1.0e7``, ``1e7``, ``5.``, ``inf``, ``nan``), else a string. A list holds
scalars of one type (``[1, 2.0]`` is refused, as rcl refuses it); aliases, empty unquoted
values and complex keys are refused; every key is a string. PyYAML's own YAML 1.1 rules
differ (``1.0e7`` is a string there, ``on:`` a bool key).

Every error is a :class:`YamlError` (a ``ValueError``) naming the source, the rule and
the line.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

__all__ = [
    "MAX_BYTES",
    "MAX_DEPTH",
    "MAX_NODES",
    "YamlError",
    "load_ros_params_yaml",
    "load_yaml",
    "load_yaml_file",
    "rcl_scalar",
    "read_text",
]

MAX_BYTES = 4 * 1024 * 1024  # a scenario or params file is a few kB
MAX_DEPTH = 64  # nested sequences/mappings; a scenario needs 4
MAX_NODES = 1_000_000  # nodes after alias expansion; ~100 MB of Python objects at most


class YamlError(ValueError):
    """A YAML text that cannot be read, is not YAML, or exceeds a bound."""


def _line(node: Node) -> str:
    return f" (line {node.start_mark.line + 1})"


class _BoundedLoader(yaml.SafeLoader):
    """SafeLoader that measures every composed node: depth, and expanded size."""

    def __init__(self, text: str, *, source: str, max_depth: int, max_nodes: int,
                 allow_aliases: bool) -> None:
        super().__init__(text)
        self.source = source
        self.max_depth = max_depth
        self.max_nodes = max_nodes
        self.allow_aliases = allow_aliases
        self._depth = 0
        # id(node) -> (expanded nodes, height); nodes stay alive in the tree being built
        self._measure: dict[int, tuple[int, int]] = {}

    def compose_node(self, parent: Node | None, index: Any) -> Node | None:
        if self.check_event(yaml.AliasEvent) and not self.allow_aliases:
            event = self.peek_event()  # type: ignore[no-untyped-call]
            raise YamlError(f"{self.source}: aliases (*{event.anchor}) are not supported "
                            f"in a ROS parameters file, as in rcl (line "
                            f"{event.start_mark.line + 1})")
        self._depth += 1
        if self._depth > self.max_depth:
            event = self.peek_event()  # type: ignore[no-untyped-call]
            raise YamlError(f"{self.source}: nesting deeper than {self.max_depth} levels "
                            f"(line {event.start_mark.line + 1})")
        try:
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        if node is None:
            return None
        measured = self._measure.get(id(node))
        if measured is None:
            measured = self._size(node)
            self._measure[id(node)] = measured
        _, height = measured
        if self._depth + height > self.max_depth:  # an alias to a deep node, placed deep
            raise YamlError(f"{self.source}: nesting deeper than {self.max_depth} levels "
                            f"through an alias{_line(node)}")
        return node

    def _size(self, node: Node) -> tuple[int, int]:
        if isinstance(node, ScalarNode):
            return 1, 0
        children: list[Node]
        if isinstance(node, SequenceNode):
            children = list(node.value)
        elif isinstance(node, MappingNode):
            children = [item for pair in node.value for item in pair]
        else:  # pragma: no cover - PyYAML has only these three node kinds
            return 1, 0
        size, height = 1, 0
        for child in children:
            child_size, child_height = self._measure.get(id(child), (1, 0))
            size += child_size
            height = max(height, child_height + 1)
        if size > self.max_nodes:
            raise YamlError(f"{self.source}: the document expands to more than "
                            f"{self.max_nodes} nodes (aliases of aliases?){_line(node)}")
        return size, height


_FLOW_TOKENS = re.compile(r"[\[\]{}'\"#\n]")


def _flow_depth_ok(text: str, max_depth: int) -> int | None:
    """The line where flow brackets (``[`` ``{``) nest deeper than ``max_depth``, else None.

    PyYAML's scanner looks ahead over a run of open brackets (quadratic in its length)
    before the composer sees the first: this linear pre-scan refuses such a run first.
    Quoted strings and comments are skipped; a stray bracket in a plain scalar counts,
    which can only make a pathological file fail sooner."""
    depth, line, position = 0, 1, 0
    while True:
        match = _FLOW_TOKENS.search(text, position)
        if match is None:
            return None
        char, position = match.group(), match.end()
        if char == "\n":
            line += 1
        elif char in "[{":
            depth += 1
            if depth > max_depth:
                return line
        elif char in "]}":
            depth = max(depth - 1, 0)
        elif char == "#":
            if match.start() == 0 or text[match.start() - 1] in " \t\n":
                end = text.find("\n", position)
                position = len(text) if end < 0 else end
        elif match.start() == 0 or text[match.start() - 1] in " \t\n[{,:-?":
            # a quoted scalar: skip to its closing quote ('' and \" are escapes)
            quote = char
            while True:
                end = text.find(quote, position)
                if end < 0:
                    return None  # unterminated: the parser will say so
                line += text.count("\n", position, end)
                if quote == '"' and _escaped(text, end):
                    position = end + 1
                    continue
                if quote == "'" and text.startswith("''", end):
                    position = end + 2
                    continue
                position = end + 1
                break


def _escaped(text: str, index: int) -> bool:
    backslashes = 0
    while index - backslashes - 1 >= 0 and text[index - backslashes - 1] == "\\":
        backslashes += 1
    return backslashes % 2 == 1


def _check_bounds(max_bytes: int, max_depth: int, max_nodes: int) -> None:
    for name, value in (("max_bytes", max_bytes), ("max_depth", max_depth),
                        ("max_nodes", max_nodes)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")


def _compose(text: str, *, source: str, max_bytes: int, max_depth: int, max_nodes: int,
             allow_aliases: bool) -> tuple[_BoundedLoader, Node | None]:
    _check_bounds(max_bytes, max_depth, max_nodes)
    if not isinstance(text, str):
        raise YamlError(f"{source}: YAML text must be a str, got {type(text).__name__}")
    size = len(text.encode("utf-8", errors="surrogatepass"))
    if size > max_bytes:
        raise YamlError(f"{source}: {size} bytes, more than the {max_bytes} a YAML file "
                        "may have here")
    deep = _flow_depth_ok(text, max_depth)
    if deep is not None:
        raise YamlError(f"{source}: nesting deeper than {max_depth} levels (line {deep})")
    loader = _BoundedLoader(text, source=source, max_depth=max_depth, max_nodes=max_nodes,
                            allow_aliases=allow_aliases)
    try:
        node = loader.get_single_node()
    except YamlError:
        loader.dispose()
        raise
    except yaml.YAMLError as exc:
        loader.dispose()
        mark = getattr(exc, "problem_mark", None)
        at = f" (line {mark.line + 1})" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise YamlError(f"{source} is not valid YAML{at}: {problem}") from None
    return loader, node


def load_yaml(text: str, *, source: str = "YAML", max_bytes: int = MAX_BYTES,
              max_depth: int = MAX_DEPTH, max_nodes: int = MAX_NODES) -> Any:
    """The document in ``text`` (safe schema, one document; empty text gives None)."""
    loader, node = _compose(text, source=source, max_bytes=max_bytes, max_depth=max_depth,
                            max_nodes=max_nodes, allow_aliases=True)
    try:
        return None if node is None else loader.construct_document(node)
    except yaml.YAMLError as exc:
        raise YamlError(f"{source} is not valid YAML: {exc}") from None
    finally:
        loader.dispose()


def read_text(path: str | Path, *, what: str = "YAML file", max_bytes: int = MAX_BYTES
              ) -> str:
    """A text file of at most ``max_bytes`` bytes (read no further than that)."""
    p = Path(path)
    try:
        with p.open("rb") as stream:
            raw = stream.read(max_bytes + 1)
    except OSError as exc:
        raise YamlError(f"cannot read {what} {p}: {exc.strerror or exc}") from None
    if len(raw) > max_bytes:
        raise YamlError(f"{what} {p} is larger than {max_bytes} bytes")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise YamlError(f"{what} {p} is not UTF-8 text") from None


def load_yaml_file(path: str | Path, *, what: str = "YAML file", max_bytes: int = MAX_BYTES,
                   max_depth: int = MAX_DEPTH, max_nodes: int = MAX_NODES) -> Any:
    """:func:`load_yaml` of a file (source = its path)."""
    text = read_text(path, what=what, max_bytes=max_bytes)
    return load_yaml(text, source=str(path), max_bytes=max_bytes, max_depth=max_depth,
                     max_nodes=max_nodes)


# --- ROS 2 parameters files, typed as rcl_yaml_param_parser types them -------------------

_TRUE = frozenset(("Y", "y", "yes", "Yes", "YES", "true", "True", "TRUE", "on", "On", "ON"))
_FALSE = frozenset(("N", "n", "no", "No", "NO", "false", "False", "FALSE", "off", "Off", "OFF"))
_SPECIAL = {f"{sign}.{word}": value
            for sign, factor in (("", 1.0), ("+", 1.0), ("-", -1.0))
            for word, value in (("inf", factor * math.inf), ("Inf", factor * math.inf),
                                ("INF", factor * math.inf))}
_SPECIAL.update({".nan": math.nan, ".NaN": math.nan, ".NAN": math.nan})
# what C strtol(base 0) reads: sign, then hex (0x), octal (leading 0) or decimal digits
_STRTOL = re.compile(r"\s*([+-]?)(0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)")
# what C strtod reads: decimal (digits, point, exponent), hex float, inf/infinity, nan(...)
_STRTOD = re.compile(r"\s*[+-]?(?:(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"
                     r"|0[xX](?:[0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)(?:[pP][+-]?[0-9]+)?"
                     r"|(?i:inf(?:inity)?)|(?i:nan)(?:\([0-9A-Za-z_]*\))?)")
_INT64 = (-(2**63), 2**63 - 1)
_DBL_MIN = 2.2250738585072014e-308  # below it (not zero) glibc strtod reports ERANGE


def _strtol(value: str) -> int | None:
    match = _STRTOL.fullmatch(value)
    if match is None:
        return None
    sign, digits = match.groups()
    if digits[:2] in ("0x", "0X"):
        number = int(digits[2:], 16)
    elif digits.startswith("0") and len(digits) > 1:
        number = int(digits[1:], 8)
    else:
        number = int(digits)
    number = -number if sign == "-" else number
    return number if _INT64[0] <= number <= _INT64[1] else None  # ERANGE: not an int


def _strtod(value: str) -> float | None:
    if _STRTOD.fullmatch(value) is None:
        return None
    text = value.strip()
    low = text.lstrip("+-").lower()
    negative = text.startswith("-")
    if low.startswith("nan"):
        return math.nan
    if low.startswith("inf"):
        return -math.inf if negative else math.inf
    hexadecimal = low.startswith("0x")
    try:
        number = float.fromhex(text) if hexadecimal else float(text)
    except OverflowError:
        return None
    if math.isinf(number):
        return None  # overflow: a range error, rcl keeps the text as a string
    mantissa = low[2:].split("p")[0] if hexadecimal else low.split("e")[0]
    if any(ch not in "0." for ch in mantissa) and abs(number) < _DBL_MIN:
        return None  # underflow (to zero or a subnormal): a range error
    return number


def rcl_scalar(value: str, *, quoted: bool = False) -> bool | int | float | str:
    """One scalar typed as rcl types it (see the module doc)."""
    if quoted:
        return value
    if value in _TRUE:
        return True
    if value in _FALSE:
        return False
    number = _strtol(value)
    if number is not None:
        return number
    if value in _SPECIAL:
        return _SPECIAL[value]
    real = _strtod(value)
    if real is not None:
        return real
    return value


_KIND = {bool: "bool", int: "integer", float: "double", str: "string"}


def _rcl_value(node: Node, source: str, name: str) -> Any:
    if isinstance(node, ScalarNode):
        quoted = node.style in ("'", '"')
        if not quoted and node.value == "":
            raise YamlError(f"{source}: {name}: no value{_line(node)}")
        return rcl_scalar(node.value, quoted=quoted)
    if isinstance(node, SequenceNode):
        items = []
        kind: type | None = None
        for child in node.value:
            if not isinstance(child, ScalarNode):
                raise YamlError(f"{source}: {name}: a parameter list holds scalars only "
                                f"(as in rcl){_line(child)}")
            item = _rcl_value(child, source, name)
            if kind is not None and type(item) is not kind:
                raise YamlError(
                    f"{source}: {name}: a list must hold one type, as rcl requires: "
                    f"{_KIND[type(item)]} {child.value!r} after {_KIND[kind]} values"
                    f"{_line(child)} (write doubles with a decimal point, e.g. 100.0)")
            kind = type(item)
            items.append(item)
        return items
    if isinstance(node, MappingNode):
        out: dict[str, Any] = {}
        for key, value in node.value:
            if not isinstance(key, ScalarNode):
                raise YamlError(f"{source}: {name}: keys must be plain names{_line(key)}")
            out[str(key.value)] = _rcl_value(value, source, f"{name}.{key.value}"
                                             if name else str(key.value))
        return out
    raise YamlError(f"{source}: unsupported YAML node{_line(node)}")  # pragma: no cover


def load_ros_params_yaml(text: str, *, source: str = "params file",
                         max_bytes: int = MAX_BYTES, max_depth: int = MAX_DEPTH,
                         max_nodes: int = MAX_NODES) -> Any:
    """A ROS 2 parameters file as nested dicts, scalars typed as rcl types them."""
    loader, node = _compose(text, source=source, max_bytes=max_bytes, max_depth=max_depth,
                            max_nodes=max_nodes, allow_aliases=False)
    loader.dispose()
    return None if node is None else _rcl_value(node, source, "")
