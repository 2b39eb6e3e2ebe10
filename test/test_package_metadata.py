"""package.xml and setup.py declare every third-party module the package imports."""

from __future__ import annotations

import ast
import importlib.metadata
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "attitude_predictor"
# rosdep system keys whose Debian name differs from the PyPI name
DEBIAN_NAMES = {"pyyaml": "yaml", "ruamel-yaml": "ruamel.yaml"}
# declared although no module imports them: runtime-only companions of an import
# (none today; a name here needs a reason)
RUNTIME_ONLY: dict[str, str] = {}


def _normal(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def imported_top_level() -> set[str]:
    """Every top-level module named by an import anywhere in the package (ast, not run)."""
    names: set[str] = set()
    for path in PACKAGE.rglob("*.py"):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return {n for n in names if n not in sys.stdlib_module_names and n != "attitude_predictor"
            and n != "__future__"}


def third_party() -> dict[str, str]:
    """Imported module -> its distribution name (normalised, without a ``ros-`` prefix)."""
    dists = importlib.metadata.packages_distributions()
    out = {}
    for module in sorted(imported_top_level()):
        assert module in dists, f"{module} is imported but no installed distribution has it"
        names = sorted({_normal(d).removeprefix("ros-") for d in dists[module]})
        out[module] = names[0]
    return out


def install_requires() -> set[str]:
    tree = ast.parse((ROOT / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == "install_requires":
            value = ast.literal_eval(node.value)
            return {_normal(re.split(r"[<>=!~;\[ ]", v, maxsplit=1)[0]) for v in value}
    raise AssertionError("setup.py has no install_requires")


def exec_depends() -> set[str]:
    root = ET.parse(ROOT / "package.xml").getroot()
    return {e.text.strip() for e in root.iter("exec_depend") if e.text}


def _rosdep_keys(module: str, dist: str) -> set[str]:
    """The keys that declare ``module``: a ROS package's own name; python3-<Debian name>;
    the pip key convention python3-<PyPI name>-pip."""
    debian = DEBIAN_NAMES.get(dist, dist)
    return {module, f"python3-{debian}", f"python3-{dist}-pip"}


def test_every_import_is_in_install_requires() -> None:
    declared = install_requires()
    missing = {m: d for m, d in third_party().items() if d not in declared}
    assert not missing, f"imported but not in setup.py install_requires: {missing}"


def test_every_import_is_an_exec_depend_of_package_xml() -> None:
    declared = exec_depends()
    missing = {m: d for m, d in third_party().items() if not _rosdep_keys(m, d) & declared}
    assert not missing, f"imported but not an exec_depend of package.xml: {missing}"


def test_nothing_is_declared_that_is_neither_imported_nor_a_runtime_companion() -> None:
    wanted = set(third_party().values()) | {_normal(n) for n in RUNTIME_ONLY}
    extra = install_requires() - wanted
    assert not extra, f"declared in install_requires but never imported: {sorted(extra)}"
    keys = set().union(*(_rosdep_keys(m, d) for m, d in third_party().items()),
                       *(_rosdep_keys(n, _normal(n)) for n in RUNTIME_ONLY))
    assert not exec_depends() - keys, sorted(exec_depends() - keys)
