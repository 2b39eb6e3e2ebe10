# rclpy is partly annotated and the message packages not at all:
# mypy: disable-error-code="import-untyped,no-untyped-call,unused-ignore"
"""One parameter mechanism for every node: a table of :class:`Param`, declared and checked.

Each node's parameters are one table (:data:`SIMULATOR`, :data:`TORQUE_PROFILE`,
:func:`predictor_table`); each entry gives the name, kind, default, unit, range or
choices, description, whether it is read-only, start-up only or physical. From it come

* the declaration, with a descriptor per parameter (``FloatingPointRange`` /
  ``IntegerRange`` where bounded; no dynamic typing: an integer where a double is
  expected, ``inertia: [100, 150, 185]``, is converted before validation);
* validation at start and on every set: one error class, :class:`ParameterError`, one
  message style, ``"<name>: must be <rule>, got <value>"``; a rule that couples two
  parameters names the partner and says to set both in one call;
* all-or-nothing sets: a set-parameters call (the service or :meth:`Node.set_parameters`)
  is validated as a whole on the configuration that would result and applied entirely
  or not at all;
* the shipped ``config/*.yaml`` and the README's parameter tables (a test checks both
  against the tables: :func:`yaml_text`, :func:`markdown_table`).

The predictor's table is the field metadata of its configuration class (kind,
description, bounds, read-only, physics), imported in one place below, plus the
node's own parameters.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Generic, Literal, TypeVar

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_parameters

# The predictor's configuration: its dataclass fields carry the parameter metadata.

__all__ = [
    "Kind",
    "NodeParameters",
    "Param",
    "ParameterError",
    "check_value",
    "descriptor",
    "markdown_table",
    "parameter_overrides",
    "yaml_text",
]

Kind = Literal["float", "int", "bool", "str", "float_array"]
S = TypeVar("S")

MAX_TIME = 2.0**31 - 1.0  # builtin_interfaces/Time.sec is int32


class ParameterError(ValueError):
    """A parameter value a node refuses: ``"<name>: must be <rule>, got <value>"``."""


@dataclass(frozen=True)
class Param:
    """One ROS parameter of a node.

    ``minimum``/``maximum`` bound numbers (each element of an array), inclusive unless
    ``open_minimum``; ``sizes`` the allowed lengths of an array (empty: any);
    ``choices`` the allowed strings. ``startup_only``: read at start, a change is refused
    (restart the node); ``read_only`` also for rclpy. ``physics``: a change invalidates
    the model's state.
    """

    name: str
    kind: Kind
    default: Any
    description: str
    unit: str = ""
    minimum: float | None = None
    maximum: float | None = None
    open_minimum: bool = False
    sizes: tuple[int, ...] = ()
    choices: tuple[str, ...] = ()
    read_only: bool = False
    startup_only: bool = False
    physics: bool = False

    @property
    def ros_default(self) -> Any:
        return list(self.default) if isinstance(self.default, tuple) else self.default

    def rule(self) -> str:
        """The rule in words, as the error messages and the README state it."""
        if self.choices:
            return ", ".join(self.choices[:-1]) + " or " + self.choices[-1]
        if self.kind == "bool":
            return "true or false"
        if self.kind == "str":
            return "a string"
        bounds = _bounds_text(self)
        if self.kind == "int":
            return "an integer" + bounds
        if self.kind == "float":
            return "a finite number" + bounds if not _unbounded_above(self) else \
                "a number" + bounds
        want = " or ".join(map(str, self.sizes)) if self.sizes else "any number of"
        return f"a list of {want} finite numbers" + (f", each{bounds}" if bounds else "")


def _unbounded_above(p: Param) -> bool:
    return p.maximum is not None and math.isinf(p.maximum)


def _bounds_text(p: Param) -> str:
    unit = f" {p.unit}" if p.unit else ""
    parts = []
    if p.minimum is not None:
        parts.append(f"{'>' if p.open_minimum else '>='} {p.minimum:g}{unit}")
    if p.maximum is not None and not math.isinf(p.maximum):
        parts.append(f"<= {p.maximum:g}{unit}")
    return (" " + " and ".join(parts)) if parts else ""


# --- checking one value ----------------------------------------------------------------------


def _fail(p: Param, value: Any) -> ParameterError:
    shown = list(value) if isinstance(value, tuple) else value
    return ParameterError(f"{p.name}: must be {p.rule()}, got {shown!r}")


def _plain(value: Any) -> Any:
    """Parameter arrays (list, tuple, array.array, numpy) as a list; other values as they are."""
    if isinstance(value, (str, bytes)):
        return value
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return list(value)
    return value


def _in_range(p: Param, x: float) -> bool:
    if math.isnan(x):
        return False
    if p.minimum is not None and (x <= p.minimum if p.open_minimum else x < p.minimum):
        return False
    if p.maximum is not None and x > p.maximum:
        return False
    return math.isfinite(x) or (math.isinf(x) and x > 0 and _unbounded_above(p))


def check_value(p: Param, value: Any) -> Any:
    """``value`` checked against ``p``'s kind and range, normalised (ints to floats, arrays
    to tuples); raises :class:`ParameterError` naming the parameter, the rule and the value."""
    value = _plain(value)
    if p.kind == "bool":
        if not isinstance(value, bool):
            raise _fail(p, value)
        return value
    if p.kind == "str":
        if isinstance(value, bool):
            raise ParameterError(f"{_fail(p, value)} (YAML reads a bare y, n, yes, no, on, "
                                 "off as true/false: quote it)")
        if not isinstance(value, str) or (p.choices and value not in p.choices):
            raise _fail(p, value)
        return value
    if p.kind == "int":
        if isinstance(value, bool) or not isinstance(value, int) or not _in_range(p, value):
            raise _fail(p, value)
        return value
    if p.kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _fail(p, value)
        x = float(value)
        if not _in_range(p, x):
            raise _fail(p, x)
        return x
    if value is None:  # rclpy reads [] from a params file as "not set"
        value = []
    if not isinstance(value, list) or any(isinstance(v, bool) or not isinstance(v, (int, float))
                                          for v in value):
        raise _fail(p, value)
    out = tuple(float(v) for v in value)
    if (p.sizes and len(out) not in p.sizes) or not all(
            math.isfinite(v) and _in_range(p, v) for v in out):
        raise _fail(p, out)
    return out


# --- descriptors and ROS types ---------------------------------------------------------------

_ROS_TYPES = {"float": Parameter.Type.DOUBLE, "int": Parameter.Type.INTEGER,
              "bool": Parameter.Type.BOOL, "str": Parameter.Type.STRING,
              "float_array": Parameter.Type.DOUBLE_ARRAY}


def descriptor(p: Param) -> ParameterDescriptor:
    """The rclpy descriptor of ``p``: description with unit and rule, range where bounded."""
    unit = f" [{p.unit}]" if p.unit else ""
    d = ParameterDescriptor(
        name=p.name, type=int(_ROS_TYPES[p.kind].value),
        description=f"{p.description}{unit}", additional_constraints=f"must be {p.rule()}",
        read_only=p.read_only, dynamic_typing=False)
    if p.kind in ("float", "float_array") and p.minimum is not None and p.maximum is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(p.minimum),
                                                     to_value=float(p.maximum), step=0.0)]
    elif p.kind == "int" and p.minimum is not None and p.maximum is not None:
        d.integer_range = [IntegerRange(from_value=int(p.minimum), to_value=int(p.maximum),
                                        step=0)]
    return d


def _as_declared(p: Param, param: Parameter) -> Parameter:
    """``param`` converted to ``p``'s declared type where the meaning is the same (an
    integer for a double, an integer list or an empty/"not set" list for a double list)."""
    value = _plain(param.value)
    if p.kind == "float" and isinstance(value, int) and not isinstance(value, bool):
        return Parameter(p.name, Parameter.Type.DOUBLE, float(value))
    if p.kind == "float_array":
        if value is None or value == []:
            return Parameter(p.name, Parameter.Type.DOUBLE_ARRAY, [])
        if isinstance(value, list) and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            return Parameter(p.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in value])
    return param


# --- overrides (no public API) ---------------------------------------------------------------


def parameter_overrides(node: Node) -> dict[str, Any]:
    """The parameter overrides a node was started with (``--ros-args -p``, params files,
    ``parameter_overrides=``), as ``{name: value}``.

    rclpy has no public accessor for overrides that no parameter declares (needed to
    validate the whole start-up configuration before declaring, and to warn about
    unknown names): this is the one use of its private ``_parameter_overrides``.
    """
    overrides = getattr(node, "_parameter_overrides", {})
    return {name: p.value for name, p in overrides.items()}


# --- a node's parameters, declared, checked and applied --------------------------------------


class NodeParameters(Generic[S]):
    """A node's table, declared on ``node`` and kept valid.

    ``build(values)`` turns ``{name: checked value}`` (every name of the table) into
    the node's settings object or raises :class:`ParameterError` (or ``ValueError``,
    whose message starts with the parameter name); ``apply(settings, changed)`` is called
    after a set with the new settings and the names that changed. Construction checks the
    overrides (raises :class:`ParameterError`), declares every parameter and installs
    the callbacks; :attr:`settings` is the current settings object.
    """

    def __init__(self, node: Node, table: Sequence[Param], *,
                 build: Callable[[Mapping[str, Any]], S],
                 apply: Callable[[S, frozenset[str]], None] | None = None,
                 couplings: Iterable[frozenset[str]] = (),
                 extra_check: Callable[[Mapping[str, Any]], None] | None = None) -> None:
        self._node = node
        self._table = {p.name: p for p in table}
        self._build = build
        self._apply = apply
        self._couplings = tuple(couplings)
        self._extra_check = extra_check
        overrides = parameter_overrides(node)
        given = {name: v for name, v in overrides.items() if name in self._table}
        values = self._resulting({}, given)
        self.settings: S = self._settings(values, frozenset(given), startup=True)
        self.values: dict[str, Any] = values
        for name, p in self._table.items():
            node.declare_parameter(name, _ros_value(values[name]), descriptor(p),
                                   ignore_override=True)
        for name in sorted(overrides):
            if name not in self._table and "." not in name and name != "use_sim_time":
                node.get_logger().warning(f"ignoring unknown parameter {name!r}")
        self._pending: tuple[S, dict[str, Any]] | None = None
        node.add_pre_set_parameters_callback(self._convert)
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._after)
        self._replace_set_parameters_service()

    # --- checking --------------------------------------------------------------------------

    def _resulting(self, base: Mapping[str, Any], changes: Mapping[str, Any]) -> dict[str, Any]:
        values = {}
        for name, p in self._table.items():
            raw = changes[name] if name in changes else base.get(name, p.default)
            values[name] = check_value(p, raw)
        return values

    def _settings(self, values: Mapping[str, Any], changed: frozenset[str], *,
                  startup: bool = False) -> S:
        try:
            if self._extra_check is not None:
                self._extra_check(values)
            return self._build(values)
        except ParameterError as exc:
            raise ParameterError(self._with_partner(str(exc), changed, startup)) from None
        except ValueError as exc:  # a rule of the settings class: "<name>: ..."
            raise ParameterError(self._with_partner(str(exc), changed, startup)) from None

    def _with_partner(self, text: str, changed: frozenset[str], startup: bool) -> str:
        if startup:
            return text
        name = text.split(":", 1)[0].strip()
        for group in self._couplings:
            if name in group and not group <= changed:
                partners = sorted(group - {name})
                return (f"{text} ({name} is checked together with {', '.join(partners)}: "
                        "set them in one call)")
        return text

    def validate(self, changes: Mapping[str, Any]) -> tuple[S, dict[str, Any]]:
        """The settings and values that ``changes`` would give; raises :class:`ParameterError`."""
        for name, value in changes.items():
            p = self._table[name]
            if p.startup_only and _plain(value) != _plain(_ros_value(self.values[name])) and \
                    _checked_or_none(p, value) != self.values[name]:
                kind = "read-only" if p.read_only else "a start-up setting"
                raise ParameterError(f"{name}: is {kind}, restart the node to change it, "
                                     f"got {_plain(value)!r}")
        values = self._resulting(self.values, changes)
        return self._settings(values, frozenset(changes)), values

    # --- rclpy callbacks --------------------------------------------------------------------

    def _convert(self, parameters: list[Parameter]) -> list[Parameter]:
        return [_as_declared(self._table[p.name], p) if p.name in self._table else p
                for p in parameters]

    def _validate(self, parameters: list[Parameter]) -> SetParametersResult:
        changes = {p.name: p.value for p in parameters if p.name in self._table}
        if not changes:
            return SetParametersResult(successful=True)
        try:
            self._pending = self.validate(changes)
        except ParameterError as exc:
            self._pending = None
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _after(self, parameters: list[Parameter]) -> None:
        names = frozenset(p.name for p in parameters if p.name in self._table)
        if not names or self._pending is None:
            return
        settings, values = self._pending
        self._pending = None
        changed = frozenset(n for n in names if values[n] != self.values[n])
        self.settings, self.values = settings, values
        if self._apply is not None and changed:
            self._apply(settings, changed)

    def set_all(self, parameters: Sequence[Parameter]) -> list[SetParametersResult]:
        """Set ``parameters`` all or none: one result per parameter, all the same.

        Checked against the table first, so that a refusal carries the table's message
        (rclpy's own type and range checks come before any callback and name no rule).
        """
        changes = {p.name: p.value for p in parameters if p.name in self._table}
        if changes:
            try:
                self.validate(changes)
            except ParameterError as exc:
                refused = SetParametersResult(successful=False, reason=str(exc))
                return [refused for _ in parameters]
        result = self._node.set_parameters_atomically(list(parameters))
        return [result for _ in parameters]

    def _replace_set_parameters_service(self) -> None:
        """Serve ``~/set_parameters`` all-or-nothing (rclpy's sets one at a time)."""
        node = self._node
        name = f"{node.get_fully_qualified_name()}/set_parameters"
        for service in list(node.services):
            if service.srv_name.lstrip("/") == name.lstrip("/"):
                node.destroy_service(service)
                node.create_service(SetParameters, name, self._on_set_parameters_service,
                                    qos_profile=qos_profile_parameters)
                return

    def _on_set_parameters_service(self, request: Any, response: Any) -> Any:
        try:
            params = [Parameter.from_parameter_msg(p) for p in request.parameters]
        except Exception as exc:  # a malformed parameter message
            result = SetParametersResult(successful=False, reason=str(exc))
            response.results = [result for _ in request.parameters]
            return response
        try:
            response.results = self.set_all(params)
        except Exception as exc:  # e.g. ParameterNotDeclaredException
            result = SetParametersResult(successful=False, reason=str(exc))
            response.results = [result for _ in params]
        return response


def _checked_or_none(p: Param, value: Any) -> Any:
    try:
        return check_value(p, value)
    except ParameterError:
        return None


def _ros_value(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


# --- documents generated from the tables -----------------------------------------------------


def _yaml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_yaml_value(v) for v in value) + "]"
    if isinstance(value, float):
        if math.isinf(value):
            return ".inf" if value > 0 else "-.inf"
        text = repr(value)
        mantissa, e, exponent = text.partition("e")
        if e and "." not in mantissa:  # YAML 1.1 (PyYAML) reads 1e-05 as a string
            text = f"{mantissa}.0e{exponent}"
        return text
    if isinstance(value, str):
        return f'"{value}"'
    return str(value)


def yaml_text(node_name: str, table: Sequence[Param]) -> str:
    """A ROS params file with every parameter at its default, its description, unit,
    rule and change policy as comments (the body of the shipped ``config/*.yaml``)."""
    lines = [f"{node_name}:", "  ros__parameters:"]
    for p in table:
        unit = f" [{p.unit}]" if p.unit else ""
        text = f"{p.description}{unit} Must be {p.rule()}; {_change(p)}."
        lines.extend(textwrap.wrap(text, width=92, initial_indent="    # ",
                                   subsequent_indent="    # "))
        lines.append(f"    {p.name}: {_yaml_value(p.default)}")
    return "\n".join(lines) + "\n"


def _change(p: Param) -> str:
    if p.read_only:
        return "read-only"
    if p.startup_only:
        return "start-up only"
    return "runtime, physical" if p.physics else "runtime"


def markdown_table(table: Sequence[Param]) -> str:
    """The README's table of ``table``: name, default, unit, rule, change, description."""
    rows = ["| parameter | default | unit | rule | change | description |",
            "|---|---|---|---|---|---|"]
    for p in table:
        change = _change(p)
        rule = p.rule().replace("|", "\\|")
        text = p.description.replace("|", "\\|")
        rows.append(f"| `{p.name}` | `{_yaml_value(p.default)}` | {p.unit} | {rule} | "
                    f"{change} | {text} |")
    return "\n".join(rows) + "\n"

