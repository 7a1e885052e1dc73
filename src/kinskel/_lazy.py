"""A package's names imported when first used (PEP 562): the package pays for a module (its import, and
where no bytecode is cached its compiling) only when one of its names is asked for."""

from __future__ import annotations

import importlib
import sys


def lazy_names(package: str, home: dict, names: list):
    """``(__getattr__, __dir__)`` for the package ``package`` (its ``__name__``) whose names ``home`` (name
    -> the submodule that defines it) are imported when first used; ``names``: its ``__all__``."""
    def __getattr__(name: str):
        if name in home:
            value = getattr(importlib.import_module(f".{home[name]}", package), name)
            setattr(sys.modules[package], name, value)  # once: later look-ups do not come here
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__():
        return sorted(set(vars(sys.modules[package])) | set(names))
    return __getattr__, __dir__
