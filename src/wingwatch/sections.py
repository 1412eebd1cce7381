"""The base of the TOML tables that wingwatch validates (scenario sections, the ``[flight]`` table, campaign tables).

Unknown keys are refused, numbers must be finite, and ``true``/``false``
are refused where a number or a name is wanted: pydantic's lax mode would
read ``true`` as 1, so that ``confirm = true`` meant one evaluation.
Conversely a switch (a field that holds only true or false) takes only
``true``/``false``: lax mode would read ``shared = "yes"`` or
``enabled = 1`` as true. And a number in quotes (``duration = "30"``),
which lax mode reads as the number, is refused where only a number is
wanted: a campaign file refuses it too. Each such error is located at the
setting (:func:`setting_error`): ``simulation.duration: ...``. A key the
table does not have is told with the keys it has and the closest of them
(:func:`unknown_key_message`), wherever the error is formatted
(:func:`error_message`) or a path into the tables is read
(:func:`wingwatch.campaign.plan.set_field`).
"""

from __future__ import annotations

import difflib
import types
from collections.abc import Sequence
from pathlib import PurePath
from typing import Annotated, Any, Literal, Union, get_args, get_origin

import numpy as np
from pydantic import BaseModel, ConfigDict, model_validator
from pydantic_core import PydanticCustomError

__all__ = ["Section", "setting_error", "SETTING_ERROR", "unknown_key_message", "error_message", "table_model",
           "table_fields", "field_type", "schema_members"]

#: The pydantic error type of :func:`setting_error`.
SETTING_ERROR = "wingwatch_setting"


def setting_error(setting: str, message: str) -> PydanticCustomError:
    """A validation error of the setting ``setting`` of the table being validated, to raise in a validator.

    A validator of a table (or one of a field that checks another field)
    is located by pydantic at the table: the error carries the setting,
    and the scenario's messages locate it there (``health.period: ...``,
    :func:`wingwatch.scenario.field_errors.format_validation_error`). A
    ValueError, as pydantic's own errors.

    Parameters
    ----------
    setting : str
        The key inside the table, as the user writes it (``period``).
    message : str
        What is wrong with it, without the key.
    """
    return PydanticCustomError(SETTING_ERROR, "{message}", {"setting": setting, "message": message})


def unknown_key_message(key: str, keys: Sequence[str], note: str | None = None) -> str:
    """What a key that its table does not have is told: the keys the table has, and the closest (``difflib``).

    Pydantic's "Extra inputs are not permitted" told the writer of a file
    neither that the key is unknown nor what was meant.

    Parameters
    ----------
    key : str
        The key as written.
    keys : sequence of str
        The keys of the table, in the order of its schema.
    note : str, optional
        Said in parentheses instead of the closest key (where the key belongs elsewhere).

    >>> unknown_key_message("duraton", ["duration", "dt", "record_dt"])
    "unknown key 'duraton'; keys are duration, dt, record_dt (did you mean 'duration'?)"
    """
    if note is None:
        close = difflib.get_close_matches(key, keys, n=1)
        note = f"did you mean {close[0]!r}?" if close else None
    told = f"unknown key {key!r}; keys are {', '.join(keys) or 'none'}"
    return f"{told} ({note})" if note else told


def error_message(error: dict, root: type[BaseModel], note: str | None = None) -> str:
    """What is wrong, of one error of pydantic's (an item of ``ValidationError.errors()``) in validating the table
    ``root``, without its location: pydantic's message without "Value error, ", and an unknown key's
    :func:`unknown_key_message` (with ``note``, if given), the keys being those of the table that holds it."""
    if error["type"] == "extra_forbidden":
        table = _table_at(root, error["loc"])
        return unknown_key_message(str(error["loc"][-1]), table_fields(table) if table is not None else [], note)
    return error["msg"].removeprefix("Value error, ")


def _table_at(root: type[BaseModel], loc: tuple) -> type[BaseModel] | None:
    """The model of the table that holds the last entry of the error location ``loc`` in ``root``; None where
    the schema does not say.

    ``loc`` holds field names, list indices, and the tags pydantic gives
    the member of a union it tried (``faults[0]``'s kind, ``ramp``) or a
    validator (``function-after[...]``): a tag selects the member it
    names, or is passed over.
    """
    annotation: Any = root
    for step in loc[:-1]:
        if isinstance(step, str) and field_type(annotation, step) is None:
            annotation = table_model(annotation, tag=step) or annotation
        else:
            annotation = field_type(annotation, step)
    return table_model(annotation)


def field_type(annotation, key: str | int):
    """The type of the field ``key`` (a name, or an entry's index) of a value typed ``annotation``; None where
    the schema does not say (no such field, a union of tables, an entry of what is no array)."""
    if isinstance(key, int):
        arrays = [member for member in schema_members(annotation) if get_origin(member) in (list, tuple)]
        return get_args(arrays[0])[0] if arrays and get_args(arrays[0]) else None
    model = table_model(annotation)
    return model.model_fields[key].annotation if model is not None and key in model.model_fields else None


def schema_members(annotation) -> list:
    """The types a field typed ``annotation`` may hold, None left out: ``WindSection | None`` -> [WindSection]."""
    if get_origin(annotation) is Annotated:
        return schema_members(get_args(annotation)[0])
    if get_origin(annotation) in (Union, types.UnionType):
        return [member for arg in get_args(annotation) for member in schema_members(arg)]
    return [] if annotation is type(None) else [annotation]


def table_model(annotation, tag: str | None = None) -> type[BaseModel] | None:
    """The pydantic model of a table typed ``annotation``; None for a value, or a union of tables.

    With ``tag``, the member of a union of tables that it names: by its
    class name (pydantic's tag), or by the ``kind`` it takes (a fault's
    ``ramp``); None when none does.
    """
    members = schema_members(annotation)
    if tag is None:
        single = members[0] if len(members) == 1 else None
        return single if isinstance(single, type) and issubclass(single, BaseModel) else None
    for member in members:
        if isinstance(member, type) and issubclass(member, BaseModel):
            kind = member.model_fields.get("kind")
            if member.__name__ == tag or kind is not None and tag in get_args(_bare(kind.annotation)):
                return member
    return None


def table_fields(model: type[BaseModel]) -> list[str]:
    """The keys of the table ``model`` that a file may give (its fields, those kept from files left out)."""
    return [name for name, field in model.model_fields.items() if not field.exclude]


def _bare(annotation):
    """``annotation`` without ``Annotated[...]`` (a constrained type, ``Annotated[int, Field(strict=True)]``)."""
    return get_args(annotation)[0] if get_origin(annotation) is Annotated else annotation


def _admits_bool(annotation) -> bool:
    """Whether a field of this type may hold true/false (bool itself, a union or optional with bool, or Any)."""
    annotation = _bare(annotation)
    if annotation is bool or annotation is Any:
        return True
    return any(_admits_bool(member) for member in get_args(annotation))


def _only_bool(annotation) -> bool:
    """Whether a field of this type holds true/false and nothing else (bool, or optional bool)."""
    annotation = _bare(annotation)
    if annotation is bool:
        return True
    if get_origin(annotation) in (Union, types.UnionType):
        members = {_bare(member) for member in get_args(annotation)} - {type(None)}
        return members == {bool}
    return False


def _admits_str(annotation) -> bool:
    """Whether a field of this type may hold a string (str, a name of a Literal, a path, Any, or a union with one)."""
    annotation = _bare(annotation)
    if annotation is type(None):
        return False
    if annotation is Any or (isinstance(annotation, type) and issubclass(annotation, (str, PurePath))):
        return True
    if get_origin(annotation) is Literal:
        return any(isinstance(member, str) for member in get_args(annotation))
    if get_origin(annotation) in (Union, types.UnionType):
        return any(_admits_str(member) for member in get_args(annotation))
    return not _is_number_type(annotation)  # containers and tables: their own validation says what they take


def _is_number_type(annotation) -> bool:
    return isinstance(annotation, type) and issubclass(annotation, (int, float)) and annotation is not bool


def _reads_as_number(text: str) -> bool:
    """Whether lax mode would read ``text`` as a number (other text gets pydantic's own message)."""
    try:
        float(text)
    except ValueError:
        return False
    return True


def _is_bool(value) -> bool:
    """True for true/false: a Python bool or a numpy bool scalar."""
    return isinstance(value, (bool, np.bool_))


class Section(BaseModel):
    """A validated table: extra keys forbidden, finite numbers, frozen, true/false for switches and only for them."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @model_validator(mode="before")
    @classmethod
    def _no_bool_for_a_number_nor_a_number_for_a_bool(cls, data):
        if isinstance(data, dict):
            for name, value in data.items():
                field = cls.model_fields.get(name)
                if field is None:
                    continue
                if isinstance(value, bool) and not _admits_bool(field.annotation):
                    raise setting_error(name, f"{str(value).lower()} is a boolean where a number or a name is wanted")
                if _only_bool(field.annotation) and not (_is_bool(value) or value is None):
                    raise setting_error(name, f"got {value!r}; a switch takes true or false (without quotes)")
                if isinstance(value, str) and _reads_as_number(value) and not _admits_str(field.annotation):
                    raise setting_error(name, f"{value!r} is a number in quotes; write it without them")
        return data
