"""Reading the project's TOML input files (scenarios, campaigns) with clear errors."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Callable, Iterable

from wingwatch.errors import ScenarioError

__all__ = ["read_toml", "packaged_names", "packaged_file"]


def packaged_names(folder: str) -> tuple[str, ...]:
    """Names (without ``.toml``) of the TOML files shipped in ``wingwatch/<folder>``."""
    from importlib import resources

    return tuple(sorted(entry.name.removesuffix(".toml") for entry in resources.files("wingwatch").joinpath(folder)
                        .iterdir() if entry.name.endswith(".toml")))


def packaged_file(folder: str, name: str, kind: str) -> Path:
    """Path of the shipped ``wingwatch/<folder>/<name>.toml``, or a ScenarioError listing the names."""
    from importlib import resources

    names = packaged_names(folder)
    if name not in names:
        raise ScenarioError(f"unknown built-in {kind} {name!r}; built-ins are {', '.join(names)}")
    return Path(str(resources.files("wingwatch") / folder / f"{name}.toml"))


def read_toml(path: str | Path, kind: str, builtin_names: Iterable[str] = (),
              builtin_path: Callable[[str], Path] | None = None) -> tuple[dict, str, Path]:
    """Read a TOML file, or a built-in one by name; return (data, text, resolved path).

    ``kind`` ("scenario", "campaign") names the file in error messages.
    """
    path = Path(path)
    if not path.exists() and path.suffix == "" and builtin_path is not None and str(path) in set(builtin_names):
        path = builtin_path(str(path))
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"{kind} file {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"cannot read {kind} file {path}: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path} is not valid TOML: {exc}") from None
    return data, text, path.resolve()
