"""Guidance algorithms: pure, deterministic, sans-I/O.

Arrays and dataclasses in, dataclasses out; time is always a parameter.
Frames are NED (world) and FRD (body), units SI.
"""

import importlib
import sys
import types


def lazy_attributes(package: str, table: dict[str, str]):
    """``__getattr__`` and ``__dir__`` for a package whose names (``table``: name -> defining
    module) are imported on first use (PEP 562), so that importing one name loads only what it
    needs (why: a one-shot command should not pay for kernels and scipy modules it never calls;
    benchmarks/bench_startup.py)."""
    namespace = vars(importlib.import_module(package))

    def __getattr__(name: str):
        if name not in table:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(table[name]), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(table))

    return __getattr__, __dir__


def keep_functions(package: str, names: tuple[str, ...]) -> None:
    """Keep ``names`` the package's functions although submodules of the same names exist:
    importing such a submodule would otherwise bind the module over the lazily resolved
    function (the submodules stay reachable through sys.modules)."""

    class _Package(types.ModuleType):
        def __setattr__(self, name: str, value) -> None:
            if name in names and isinstance(value, types.ModuleType):
                return
            super().__setattr__(name, value)

    sys.modules[package].__class__ = _Package
