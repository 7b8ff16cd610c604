"""The benchmark scripts loaded as modules for their tests (benchmarks/ is no package).
Imports no JAX, so the tests of the JSON-only scripts stay cheap."""

from __future__ import annotations

import importlib.util
import pathlib
import sys
import types

BENCHMARKS = pathlib.Path(__file__).parents[1] / "benchmarks"


def benchmark_script(name: str) -> types.ModuleType:
    """benchmarks/NAME.py as a module: its functions to test. benchmarks/ goes on sys.path,
    as it is for the script run on its own, for the scripts that import a sibling."""
    if str(BENCHMARKS) not in sys.path:
        sys.path.append(str(BENCHMARKS))
    spec = importlib.util.spec_from_file_location(name, BENCHMARKS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # as an import would: dataclasses look their module up there
    spec.loader.exec_module(module)
    return module
