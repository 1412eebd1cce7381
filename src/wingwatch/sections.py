"""The base of the TOML tables that wingwatch validates (scenario sections, the ``[flight]`` table).

Unknown keys are refused, numbers must be finite, and ``true``/``false``
are refused where a number or a name is wanted: pydantic's lax mode would
read ``true`` as 1, so that ``confirm = true`` meant one evaluation.
Conversely a switch (a field that holds only true or false) takes only
``true``/``false``: lax mode would read ``shared = "yes"`` or
``enabled = 1`` as true. And a number in quotes (``duration = "30"``),
which lax mode reads as the number, is refused where only a number is
wanted: a campaign file refuses it too.
"""

from __future__ import annotations

import types
from pathlib import PurePath
from typing import Any, Literal, Union, get_args, get_origin

import numpy as np
from pydantic import BaseModel, ConfigDict, model_validator

__all__ = ["Section"]


def _admits_bool(annotation) -> bool:
    """Whether a field of this type may hold true/false (bool itself, a union or optional with bool, or Any)."""
    if annotation is bool or annotation is Any:
        return True
    return any(_admits_bool(member) for member in get_args(annotation))


def _only_bool(annotation) -> bool:
    """Whether a field of this type holds true/false and nothing else (bool, or optional bool)."""
    if annotation is bool:
        return True
    if get_origin(annotation) in (Union, types.UnionType):
        members = set(get_args(annotation)) - {type(None)}
        return members == {bool}
    return False


def _admits_str(annotation) -> bool:
    """Whether a field of this type may hold a string (str, a name of a Literal, a path, Any, or a union with one)."""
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
                    raise ValueError(f"{name} = {str(value).lower()}: a boolean where a number or a name is wanted")
                if _only_bool(field.annotation) and not (_is_bool(value) or value is None):
                    raise ValueError(f"{name} = {value!r}: a switch takes true or false (without quotes)")
                if isinstance(value, str) and _reads_as_number(value) and not _admits_str(field.annotation):
                    raise ValueError(f"{name} = {value!r}: a number in quotes; write it without them")
        return data
