"""Reading the project's TOML input files (scenarios, campaigns) with clear errors, and writing TOML text."""

from __future__ import annotations

import math
import os
import re
import tomllib
from collections.abc import Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterable

from wingwatch.errors import InputFileMissingError, ScenarioError, WingwatchError

__all__ = ["read_toml", "toml_text", "packaged_names", "packaged_file", "file_label", "naming_file"]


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
    one that does not exist is an :class:`~wingwatch.errors.InputFileMissingError`, and a ``path`` that is
    no path a ScenarioError naming ``load_<kind>``'s argument.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise ScenarioError(f"load_{kind}: path must be a {kind} file's path (a str or pathlib.Path) or a "
                            f"built-in {kind}'s name, got {type(path).__name__} {path!r:.80}")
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


#: A key TOML takes without quotes.
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def toml_text(data: Mapping, header: str = "") -> str:
    """``data`` as TOML text that :func:`tomllib.loads` reads back equal to it, with ``None`` values left out.

    The values are those a validated input file dumps to JSON
    (``model_dump(mode="json")``): text, integers, floats (written as
    ``repr`` writes them, which reads back to the same bits; ``inf``,
    ``-inf``, ``nan`` as TOML spells them), true/false, lists and tables.
    A table comes out as a ``[table]`` section, a non-empty list of tables
    as ``[[table]]`` sections, tables inside other lists inline. TOML has
    no null: a key whose value is None is left out (where a field's default
    is None, reading it back gives the same), and None inside a list is
    refused. Written here rather than by ``tomli_w`` (1.2), which puts
    arrays of tables inline and every matrix entry on a line of its own:
    the text is a scenario file users read and edit, ``[[faults]]`` sections
    and one row of a matrix per list.

    Parameters
    ----------
    data : mapping
        The top-level table (keys are text).
    header : str
        Lines written first as TOML comments (``# ...``), if any.

    Raises
    ------
    ValueError
        A value TOML cannot hold (None in a list, a type other than those above), naming its key.

    Examples
    --------
    >>> print(toml_text({"name": "x", "seed": 7, "gain": 0.1, "sim": {"dt": 0.01, "record": None},
    ...                  "faults": [{"agent": "F1", "onset": 10.0}]}), end="")
    name = "x"
    seed = 7
    gain = 0.1
    <BLANKLINE>
    [sim]
    dt = 0.01
    <BLANKLINE>
    [[faults]]
    agent = "F1"
    onset = 10.0
    """
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    _toml_table(lines, [], data)
    return "\n".join(lines).lstrip("\n") + "\n"


def _is_table_array(value) -> bool:
    """Whether ``value`` is written as ``[[table]]`` sections: a non-empty list of tables only."""
    return isinstance(value, list) and bool(value) and all(isinstance(item, Mapping) for item in value)


def _toml_table(lines: list[str], path: list[str], table: Mapping) -> None:
    """Append ``table`` (at the keys ``path``) to ``lines``: its values, then its tables, then its arrays of tables."""
    items = [(str(key), value) for key, value in table.items() if value is not None]
    for key, value in items:
        if not isinstance(value, Mapping) and not _is_table_array(value):
            lines.append(f"{_toml_key(key)} = {_toml_value(value, '.'.join([*path, key]))}")
    for key, value in items:
        if isinstance(value, Mapping):
            lines += ["", f"[{'.'.join(map(_toml_key, [*path, key]))}]"]
            _toml_table(lines, [*path, key], value)
    for key, value in items:
        if _is_table_array(value):
            for item in value:
                lines += ["", f"[[{'.'.join(map(_toml_key, [*path, key]))}]]"]
                _toml_table(lines, [*path, key], item)


def _toml_key(key: str) -> str:
    return key if _BARE_KEY.fullmatch(key) else _toml_string(key)


def _toml_string(text: str) -> str:
    """``text`` as a TOML basic string: quotes, backslashes and control characters escaped."""
    escapes = {'"': '\\"', "\\": "\\\\", "\n": "\\n", "\t": "\\t", "\r": "\\r"}
    return '"' + "".join(escapes.get(ch) or (f"\\u{ord(ch):04x}" if ord(ch) < 0x20 or ord(ch) == 0x7F else ch)
                         for ch in text) + '"'


def _toml_value(value, where: str) -> str:
    """A value (not a table of its own section) as TOML; ``where``, its dotted key, names it in errors."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else "nan" if math.isnan(value) else "inf" if value > 0 else "-inf"
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, list):
        if any(item is None for item in value):
            raise ValueError(f"{where}: a list holding None cannot be written as TOML, which has no null")
        return "[" + ", ".join(_toml_value(item, f"{where}[{k}]") for k, item in enumerate(value)) + "]"
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{_toml_key(str(key))} = {_toml_value(item, f'{where}.{key}')}"
                               for key, item in value.items() if item is not None) + "}"
    raise ValueError(f"{where}: a {type(value).__name__} cannot be written as TOML (text, numbers, true/false, "
                     "lists and tables can)")
