"""The compile cache built at set-up serves a new process; an empty or stale one costs a
compile, never a failure."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

_REPORT = ("import json; from attitude_predictor import compile_cache as c; c.build(); "
           "print(json.dumps(c.compiled_kernels()))")


def _compiled(env: dict[str, str]) -> tuple[int, str | None]:
    proc = subprocess.run([sys.executable, "-c", _REPORT], env=env, capture_output=True,
                          text=True, timeout=900, check=True)
    count, folder = json.loads(proc.stdout.strip().splitlines()[-1])
    return int(count), folder


def test_a_new_process_loads_every_kernel_from_the_set_up_cache() -> None:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    # the set-up step (make venv runs it; a no-op when the cache is current) ...
    subprocess.run([sys.executable, "-m", "attitude_predictor.compile_cache"], env=env,
                   capture_output=True, timeout=900, check=True)
    assert _compiled(env) == (0, None)  # ... then a new process compiles nothing


@pytest.mark.slow
def test_an_empty_cache_compiles_once_then_serves(tmp_path: Path) -> None:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    count, folder = _compiled(env)
    assert count > 0 and folder is not None and folder.startswith(str(tmp_path))
    assert _compiled(env) == (0, None)
