"""Names a package exports but loads on first use (PEP 562), so importing it stays light."""

from __future__ import annotations

import importlib


def lazy_exports(module_globals: dict, exports: dict[str, str], subpackages: tuple[str, ...] = ()):
    """``(__getattr__, __dir__)`` for a package whose ``exports`` map each name to the module that defines it, and
    whose ``subpackages`` are imported when first used as attributes."""
    package = module_globals["__name__"]

    def __getattr__(name: str):
        if name in exports:
            value = getattr(importlib.import_module(exports[name]), name)
            module_globals[name] = value
            return value
        if name in subpackages:
            return importlib.import_module(f"{package}.{name}")
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__():
        return sorted(set(module_globals) | set(exports))

    return __getattr__, __dir__
