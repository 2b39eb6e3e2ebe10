"""The kernels' cache stamp: every kernel of the package carries the core's digest.

Without it numba stamps a kernel with its own file only, and after an edit of a file it
inlines from (the series kernels inside a chained forecast) loads the old machine code:
seen as wrong quaternions and a segmentation fault after a change of the plan layout.
"""

from __future__ import annotations

import importlib
import shutil
from pathlib import Path

import pytest
from numba.core.registry import CPUDispatcher

from attitude_predictor.core import machine_code

KERNEL_MODULES = ("attitude_predictor.core.series.kernels",
                  "attitude_predictor.core.series.rectification",
                  "attitude_predictor.core.series.evaluation",
                  "attitude_predictor.core.series.chain",
                  "attitude_predictor.core.series.tape", "attitude_predictor.core.batch",
                  "attitude_predictor.core.dop853", "attitude_predictor.core.quaternion",
                  "attitude_predictor.core.sigma_kernels", "attitude_predictor.core.variational",
                  "attitude_predictor.core.online.filter", "attitude_predictor.bench.speed",
                  "attitude_predictor.dispersion.outcomes")


def _cached_kernels() -> list[CPUDispatcher]:
    found = []
    for name in KERNEL_MODULES:
        module = importlib.import_module(name)
        for value in vars(module).values():
            if (isinstance(value, CPUDispatcher) and value.__module__ == name
                    and value._cache is not None and hasattr(value._cache, "_impl")):
                found.append(value)
    return found


def test_every_cached_kernel_is_stamped_with_the_core_digest() -> None:
    kernels = _cached_kernels()
    assert len(kernels) >= 20  # (the package has several dozen)
    for kernel in kernels:
        locator = kernel._cache._impl._locator
        assert isinstance(locator, machine_code.CoreStampedLocator), kernel
        own, digest = locator.get_source_stamp()
        assert digest == machine_code.core_digest()
        assert own  # numba's own stamp of the file is kept


def test_the_digest_changes_with_any_core_file(tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    core = Path(machine_code.__file__).parent
    copy = tmp_path / "core"
    shutil.copytree(core / "series", copy / "series",
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(core / "budget.py", copy / "budget.py")
    monkeypatch.setattr(machine_code, "_CORE", copy)
    digests = []
    for edit in (None, copy / "budget.py", copy / "series" / "kernels.py"):
        if edit is not None:
            edit.write_text(edit.read_text() + "\n# edited\n")
        machine_code.core_digest.cache_clear()
        digests.append(machine_code.core_digest())
    machine_code.core_digest.cache_clear()
    assert len(set(digests)) == 3


def test_files_outside_the_package_keep_numbas_locators(tmp_path: Path) -> None:
    source = tmp_path / "elsewhere.py"
    source.write_text("def f():\n    return 1\n")
    namespace: dict[str, object] = {}
    exec(compile(source.read_text(), str(source), "exec"), namespace)
    assert machine_code.CoreStampedLocator.from_function(namespace["f"], str(source)) is None
