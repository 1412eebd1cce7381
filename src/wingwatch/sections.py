"""The base of the TOML tables that wingwatch validates (scenario sections, the ``[flight]`` table).

Unknown keys are refused, numbers must be finite, and ``true``/``false``
are refused where a number or a name is wanted: pydantic's lax mode would
read ``true`` as 1, so that ``confirm = true`` meant one evaluation.
"""

from __future__ import annotations

from typing import Any, get_args

from pydantic import BaseModel, ConfigDict, model_validator

__all__ = ["Section"]


def _admits_bool(annotation) -> bool:
    """Whether a field of this type may hold true/false (bool itself, a union or optional with bool, or Any)."""
    if annotation is bool or annotation is Any:
        return True
    return any(_admits_bool(member) for member in get_args(annotation))


class Section(BaseModel):
    """A validated table: extra keys forbidden, finite numbers, frozen, no bool where a number is wanted."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @model_validator(mode="before")
    @classmethod
    def _no_bool_for_a_number(cls, data):
        if isinstance(data, dict):
            for name, value in data.items():
                field = cls.model_fields.get(name)
                if field is not None and isinstance(value, bool) and not _admits_bool(field.annotation):
                    raise ValueError(f"{name} = {str(value).lower()}: a boolean where a number or a name is wanted")
        return data
