"""The base of the TOML tables that wingwatch validates (scenario sections, the ``[flight]`` table, campaign tables).

Unknown keys are refused, numbers must be finite, and ``true``/``false``
are refused where a number or a name is wanted: pydantic's lax mode would
read ``true`` as 1, so that ``confirm = true`` meant one evaluation.
Conversely a switch (a field that holds only true or false) takes only
``true``/``false``: lax mode would read ``shared = "yes"`` or
``enabled = 1`` as true. And a number in quotes (``duration = "30"``),
which lax mode reads as the number, is refused where only a number is
wanted: a campaign file refuses it too. Each such error is located at the
setting (:func:`setting_error`): ``simulation.duration: ...``.
"""

from __future__ import annotations

import types
from pathlib import PurePath
from typing import Annotated, Any, Literal, Union, get_args, get_origin

import numpy as np
from pydantic import BaseModel, ConfigDict, model_validator
from pydantic_core import PydanticCustomError

__all__ = ["Section", "setting_error", "SETTING_ERROR"]

#: The pydantic error type of :func:`setting_error`.
SETTING_ERROR = "wingwatch_setting"


def setting_error(setting: str, message: str) -> PydanticCustomError:
    """A validation error of the setting ``setting`` of the table being validated, to raise in a validator.

    A validator of a table (or one of a field that checks another field)
    is located by pydantic at the table: the error carries the setting,
    and the scenario's messages locate it there (``health.period: ...``,
    :func:`wingwatch.scenario._format_validation`). A ValueError, as
    pydantic's own errors.

    Parameters
    ----------
    setting : str
        The key inside the table, as the user writes it (``period``).
    message : str
        What is wrong with it, without the key.
    """
    return PydanticCustomError(SETTING_ERROR, "{message}", {"setting": setting, "message": message})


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
