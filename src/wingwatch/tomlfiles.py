"""Reading the project's TOML input files (scenarios, campaigns) with clear errors."""

from __future__ import annotations

import tomllib
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterable

from wingwatch.errors import InputFileMissingError, ScenarioError, WingwatchError

__all__ = ["read_toml", "packaged_names", "packaged_file", "file_label", "naming_file"]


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

    ``kind`` ("scenario", "campaign") names the file in error messages;
    one that does not exist is an :class:`~wingwatch.errors.InputFileMissingError`.
    """
    path = Path(path)
    if builtin_path is not None and _builtin_name(path, builtin_names):
        path = builtin_path(str(path))
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputFileMissingError(_missing(path, kind, builtin_names)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"cannot read {kind} file {path}: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path} is not valid TOML: {exc}") from None
    return data, text, path.resolve()


def _missing(path: Path, kind: str, builtin_names: Iterable[str]) -> str:
    """What to say of a ``kind`` file ``path`` that does not exist: neither a file nor, where any, a built-in name.

    Examples
    --------
    >>> _missing(Path("nosuch"), "campaign", ["formation_size", "paper_seeds"])
    'campaign file nosuch does not exist, nor is it a built-in campaign name (those are formation_size, paper_seeds)'
    """
    names = ", ".join(builtin_names)
    return f"{kind} file {path} does not exist" + (f", nor is it a built-in {kind} name (those are {names})"
                                                   if names else "")


def _builtin_name(path: str | Path, builtin_names: Iterable[str]) -> bool:
    """Whether ``path`` names a built-in file: no such file (a folder of that name, an output directory of the
    same name, does not hide it), no suffix, and one of ``builtin_names``."""
    path = Path(path)
    return not path.is_file() and path.suffix == "" and str(path) in set(builtin_names)


def file_label(path: str | Path, kind: str, builtin_names: Iterable[str] = ()) -> str:
    """How messages name an input file: its path as given, or ``built-in <kind> <name>`` for a shipped one.

    Examples
    --------
    >>> file_label("studies/typo.toml", "scenario"), file_label("paper_wind", "scenario", ["paper_wind"])
    ('studies/typo.toml', 'built-in scenario paper_wind')
    """
    return f"built-in {kind} {path}" if _builtin_name(path, builtin_names) else str(path)


@contextmanager
def naming_file(label: str):
    """Start the message of a wingwatch error raised inside with ``label: `` (:func:`file_label`).

    The error keeps its type (a DesignError stays one) and is not prefixed
    twice; an empty label (a scenario not read from a file) changes nothing.
    """
    try:
        yield
    except WingwatchError as exc:
        if label and not str(exc).startswith(f"{label}: "):
            exc.args = (f"{label}: {exc}",)
        raise
