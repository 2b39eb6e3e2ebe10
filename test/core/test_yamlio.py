"""The bounded YAML loader and the rcl typing of ROS parameters files."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import pytest

from attitude_predictor.core.yamlio import (
    MAX_DEPTH,
    YamlError,
    load_ros_params_yaml,
    load_yaml,
    load_yaml_file,
    rcl_scalar,
)

PACKAGE = Path(__file__).resolve().parents[2] / "attitude_predictor"


def alias_bomb(levels: int = 9, width: int = 9) -> str:
    """``levels`` anchors, each a list of ``width`` aliases of the one before: the last
    stands for width**levels nodes (9**9 = 3.9e8: minutes and gigabytes to expand)."""
    lines = [f"l0: &l0 [{', '.join(['x'] * width)}]"]
    for level in range(1, levels):
        lines.append(f"l{level}: &l{level} [{', '.join([f'*l{level - 1}'] * width)}]")
    return "\n".join(lines) + "\n"


def test_alias_bomb_is_refused() -> None:
    with pytest.raises(YamlError, match="expands to more than"):
        load_yaml(alias_bomb())


def test_aliases_within_the_bound_load() -> None:
    data = load_yaml(alias_bomb(levels=3, width=3), max_nodes=1000)  # 3**3 leaves
    assert data["l2"] == [[["x"] * 3] * 3] * 3


@pytest.mark.parametrize("text", [
    "[" * 20_000 + "]" * 20_000,                   # flow lists
    "a: " + "{b: " * 20_000 + "1" + "}" * 20_000,  # flow mappings
    "- " * 20_000 + "x\n",                          # compact block lists
])
def test_deep_nesting_is_an_error_not_a_recursion_error(text: str) -> None:
    with pytest.raises(YamlError, match=f"deeper than {MAX_DEPTH}"):
        load_yaml(text)


def test_depth_through_an_alias_counts() -> None:
    text = "a: &a " + "[" * 40 + "]" * 40 + "\nb: " + "[" * 30 + "*a" + "]" * 30 + "\n"
    with pytest.raises(YamlError, match="through an alias"):
        load_yaml(text)


def test_brackets_in_quotes_and_comments_do_not_count() -> None:
    deep = "[" * (MAX_DEPTH + 5)
    data = load_yaml(f"a: '{deep}'\nb: \"{deep}\\\"\"\n# {deep}\nc: [1, [2]]\n")
    assert data == {"a": deep, "b": deep + '"', "c": [1, [2]]}


def test_size_bound(tmp_path: Path) -> None:
    with pytest.raises(YamlError, match="more than the 100 a YAML file"):
        load_yaml("a: " + "x" * 200, max_bytes=100)
    big = tmp_path / "big.yaml"
    big.write_text("a: " + "x" * 200)
    with pytest.raises(YamlError, match="larger than 100 bytes"):
        load_yaml_file(big, max_bytes=100)


def test_errors_name_the_source_and_line() -> None:
    with pytest.raises(YamlError, match=r"^f.yaml is not valid YAML \(line 3\): expected"):
        load_yaml("a: 1\nb: [2, c: 3\n", source="f.yaml")


# rcl_yaml_param_parser (parse.c, get_value): bool words, then strtol(base 0), then
# .inf/.nan or strtod without a range error, else a string; quoted: a string.
@pytest.mark.parametrize(("text", "value"), [
    ("1.0e7", 1.0e7), ("1e7", 1.0e7), ("10", 10), ("-3", -3), ("+5", 5), ("0x1f", 31),
    ("017", 15), ("08", 8.0), ("5.", 5.0), (".5", 0.5), ("0.0", 0.0), (".inf", math.inf),
    ("-.Inf", -math.inf), ("+.INF", math.inf), ("inf", math.inf), ("1e400", "1e400"),
    ("1e-400", "1e-400"), ("99999999999999999999", 1e20), ("yes", True), ("On", True),
    ("TRUE", True), ("n", False), ("Off", False), ("abc", "abc"), ("1_000", "1_000"),
    ("0x1p3", 8.0), ("9223372036854775807", 2**63 - 1),
])
def test_rcl_scalar_types(text: str, value: object) -> None:
    got = rcl_scalar(text)
    assert type(got) is type(value) and got == value


def test_rcl_nan_and_quoted() -> None:
    assert math.isnan(rcl_scalar(".nan")) and math.isnan(rcl_scalar("nan"))  # type: ignore[arg-type]
    assert rcl_scalar("1.0", quoted=True) == "1.0"


def test_params_file_typed_as_rcl() -> None:
    data = load_ros_params_yaml(
        "attitude_predictor:\n  ros__parameters:\n    forecast_horizon: 1.0e7\n"
        "    inertia: [100.0, 150.0, 185.42]\n    spin_axis: 'on'\n    on: 3\n"
        "    rectify_interval: .inf\n")
    params = data["attitude_predictor"]["ros__parameters"]
    assert params == {"forecast_horizon": 1.0e7, "inertia": [100.0, 150.0, 185.42],
                      "spin_axis": "on", "on": 3, "rectify_interval": math.inf}


@pytest.mark.parametrize(("text", "match"), [
    ("n:\n  ros__parameters:\n    inertia: [100, 150.0]\n", "one type.*line 3"),
    ("n:\n  ros__parameters:\n    a: &x 1.0\n    b: *x\n", "aliases"),
    ("n:\n  ros__parameters:\n    a:\n", "n.ros__parameters.a: no value"),
    ("n:\n  ros__parameters:\n    a: [[1.0]]\n", "scalars only"),
])
def test_params_file_rules_of_rcl(text: str, match: str) -> None:
    with pytest.raises(YamlError, match=match):
        load_ros_params_yaml(text)


def test_params_file_alias_bomb_is_refused_at_the_first_alias() -> None:
    with pytest.raises(YamlError, match="aliases"):
        load_ros_params_yaml(alias_bomb())


def test_replay_params_read_as_rcl(tmp_path: Path) -> None:
    """``replay --params``: a double written with an exponent is a double (PyYAML's YAML
    1.1 resolver reads 1.0e7 as a string)."""
    from attitude_predictor.bag.replay import load_params

    path = tmp_path / "p.yaml"
    path.write_text("attitude_predictor:\n  ros__parameters:\n    forecast_horizon: 1.0e7\n")
    assert load_params(path) == {"forecast_horizon": 1.0e7}
    path.write_text(alias_bomb())
    with pytest.raises(ValueError, match="aliases"):
        load_params(path)


def test_one_loader_for_the_package() -> None:
    """No module of the package but core/yamlio.py parses YAML with PyYAML directly."""
    offenders = []
    for module in PACKAGE.rglob("*.py"):
        if module.name == "yamlio.py":
            continue
        for node in ast.walk(ast.parse(module.read_text(encoding="utf-8"))):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id == "yaml" and node.attr in (
                        "load", "safe_load", "full_load", "unsafe_load", "load_all",
                        "safe_load_all", "compose", "parse")):
                offenders.append(f"{module.relative_to(PACKAGE)}:{node.lineno}")
    assert offenders == []
