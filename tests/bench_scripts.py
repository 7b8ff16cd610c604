"""The benchmark scripts loaded as modules for their tests (benchmarks/ is no package).
Imports no JAX, so the tests of the JSON-only scripts stay cheap."""

from __future__ import annotations

import importlib.util
import pathlib
import types

BENCHMARKS = pathlib.Path(__file__).parents[1] / "benchmarks"


def benchmark_script(name: str) -> types.ModuleType:
    """benchmarks/NAME.py as a module: its functions to test."""
    spec = importlib.util.spec_from_file_location(name, BENCHMARKS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
