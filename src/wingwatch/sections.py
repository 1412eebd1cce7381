"""The base of the TOML tables that wingwatch validates (scenario sections, the ``[flight]`` table).

Unknown keys are refused, numbers must be finite, and ``true``/``false``
are refused where a number or a name is wanted: pydantic's lax mode would
read ``true`` as 1, so that ``confirm = true`` meant one evaluation.
Conversely a switch (a field that holds only true or false) takes only
``true``/``false``: lax mode would read ``shared = "yes"`` or
``enabled = 1`` as true.
"""

from __future__ import annotations

import types
from typing import Any, Union, get_args, get_origin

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
        return data
