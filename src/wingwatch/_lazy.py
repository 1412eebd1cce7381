"""Package attributes imported from their modules at first use (PEP 562)."""

from __future__ import annotations

import importlib
import types
from typing import Any, Callable, Sequence


def lazy_attributes(package: str, homes: dict[str, str]) -> Callable[[str], Any]:
    """A module ``__getattr__`` for ``package`` that imports each name of ``homes`` from its module on first use.

    ``homes`` maps an attribute name to the module defining it. Importing the
    package then costs nothing of those modules (their scipy, numba, ...).
    """
    def __getattr__(name: str) -> Any:
        if name in homes:
            return getattr(importlib.import_module(homes[name]), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    return __getattr__


def lazy_dir(namespace: dict[str, Any], public: Sequence[str]) -> Callable[[], list[str]]:
    """A module ``__dir__`` listing the package's public API: the names of ``public`` (its ``__all__``, the lazy
    ones included, so that ``dir(package)`` and tab completion show them before their first use) and its public
    submodules imported so far, not the helpers of its own namespace (``namespace``, its ``globals()``)."""
    package = namespace["__name__"]

    def __dir__() -> list[str]:
        modules = {name for name, value in list(namespace.items()) if isinstance(value, types.ModuleType)
                   and not name.startswith("_") and value.__name__ == f"{package}.{name}"}
        return sorted(set(public) | modules)

    return __dir__
