"""How the errors of a scenario's fields are told: one ``field: what is wrong`` line each, under ``invalid
scenario:``.

The errors of validating a file (pydantic's, reworded in the file's terms:
:func:`format_validation_error`) and those found when the scenario is built
(:func:`field_error`, :func:`build_field`) share this one format. Apart from the
tables, whose kinds of entries it names (:mod:`~wingwatch.scenario.tables`),
and from the :class:`~wingwatch.scenario.build.Scenario`, which raises
these errors: a campaign file's errors are told the same way
(:mod:`wingwatch.campaign.config`).
"""

from __future__ import annotations

from typing import get_args, get_origin

from pydantic import BaseModel, ValidationError

from wingwatch.errors import ScenarioError, WingwatchError
from wingwatch.scenario.tables import FAULT_KINDS, ActuatorFailureEntry, CommunicationFailureEntry
from wingwatch.sections import SETTING_ERROR, error_message, field_type, schema_members, table_model

__all__ = ["INVALID_SCENARIO", "invalid_scenario", "field_error", "TOP_LEVEL_HINT", "KIND_REQUIRED",
           "format_validation_error", "build_field"]


#: The first line of every error of a scenario's fields, above one ``field: what is wrong`` a line.
INVALID_SCENARIO = "invalid scenario:"


def invalid_scenario(lines) -> str:
    """The message of errors of a scenario's fields, each line of ``lines`` naming its field (``faults[1].agent:
    unknown agent '2' ...``): :data:`INVALID_SCENARIO` above them, indented.

    The one format of such errors, whether found when the file is
    validated (:func:`format_validation_error`) or when the scenario is built
    (:func:`field_error`), as docs/scenarios.md shows.

    Examples
    --------
    >>> print(invalid_scenario(["simulation.dt: Input should be greater than 0", "faults[1].onset: ..."]))
    invalid scenario:
      simulation.dt: Input should be greater than 0
      faults[1].onset: ...
    """
    return INVALID_SCENARIO + "\n  " + "\n  ".join(lines)


def field_error(line: str) -> ScenarioError:
    """The ScenarioError of one field found wrong when the scenario is built: ``line`` names it
    (``faults[1].channel: ...``) and says what is wrong, told as :func:`invalid_scenario` tells them all."""
    return ScenarioError(invalid_scenario([line]))


def build_field(where: str, build):
    """Call ``build()``; re-raise wingwatch errors as a :func:`field_error` of the scenario field ``where``
    (``faults[0]``), unless they name it (or one inside it) already."""
    try:
        return build()
    except ScenarioError as exc:
        if str(exc).startswith(INVALID_SCENARIO):
            raise
        raise field_error(str(exc) if str(exc).startswith(where) else f"{where}: {exc}") from None
    except WingwatchError as exc:
        raise field_error(f"{where}: {exc}") from None


#: Names pydantic gives the members of a union in an error's location; they are not fields.
_UNION_MEMBERS = {"int", "str", "float", "bool", "list", "dict", "none"}

#: What an extra key inside a table that is a top-level key is told: TOML puts every key after a [table]
#: header into that table.
TOP_LEVEL_HINT = "top-level keys must come before the first [table]"


def _error_location(error: dict, prefix: str) -> list[str]:
    """The dotted path of a pydantic error's location, as parts (``faults[1]``, ``amplitude``).

    The setting of a :func:`~wingwatch.sections.setting_error` ends it.
    """
    parts = [prefix] if prefix else []
    for loc in error["loc"]:
        tag = str(loc)
        if isinstance(loc, int):
            parts[-1:] = [f"{parts[-1]}[{loc}]"] if parts else [f"[{loc}]"]
        elif (tag in FAULT_KINDS or tag.startswith("function-") or "[" in tag
              or tag in _UNION_MEMBERS):
            continue
        else:
            parts.append(tag)
    if error["type"] == SETTING_ERROR:
        parts.append(error["ctx"]["setting"])
    return parts


def _entry_kinds() -> dict[str, tuple[str, ...]]:
    """The kinds each list of entries takes, by its key: ``faults`` (the members of the discriminated union
    :data:`~wingwatch.scenario.tables.FaultEntry`), ``actuator_failures`` and ``communication_failures`` (their
    ``kind`` Literal)."""
    return {"faults": FAULT_KINDS,
            "actuator_failures": get_args(ActuatorFailureEntry.model_fields["kind"].annotation),
            "communication_failures": get_args(CommunicationFailureEntry.model_fields["kind"].annotation)}


#: What a missing kind is told, after its field (``faults[0].kind``): a sentence, not ``field: message``.
KIND_REQUIRED = "is required: one of "


def _kind_problem(error: dict) -> str | None:
    """What is wrong with an entry's kind, in the file's terms, or None when the error is not of one.

    Pydantic says "Unable to extract tag using discriminator 'kind'" of a
    fault without ``kind`` (and "Field required" of a failure without
    one): the message names the key and the kinds it takes instead.
    """
    loc, kinds = error["loc"], _entry_kinds()
    if not (len(loc) >= 2 and loc[0] in kinds and isinstance(loc[1], int)):
        return None
    choices = ", ".join(kinds[loc[0]])
    if error["type"] == "union_tag_not_found" and len(loc) == 2 or error["type"] == "missing" and loc[2:] == ("kind",):
        return KIND_REQUIRED + choices
    if error["type"] == "union_tag_invalid" and len(loc) == 2:
        return f"{error['ctx']['tag']!r} is not one of {choices}"
    return None


def _tables_of(model: type[BaseModel]) -> dict[str, list[type[BaseModel]]]:
    """The fields of ``model`` that are tables (``simulation``) or arrays of tables (``faults``), by name: the
    models of their tables (one per kind of a union of kinds)."""
    tables = {}
    for name, field in model.model_fields.items():
        kinds = [field.annotation, *schema_members(field_type(field.annotation, 0))]
        found = [table for table in map(table_model, kinds) if table is not None]
        if found and not field.exclude:
            tables[name] = found
    return tables


def _is_array(model: type[BaseModel], name: str) -> bool:
    """Whether the field ``name`` of ``model`` is an array (of tables, for a table's field)."""
    field = model.model_fields.get(name)
    return field is not None and any(get_origin(member) in (list, tuple) for member in schema_members(field.annotation))


def _misplaced_key(error: dict, model: type[BaseModel]) -> str | None:
    """For an unknown top-level key that a table of ``model`` has (``runs``: ``[simulation] runs``), where it
    belongs; None otherwise."""
    if error["type"] != "extra_forbidden" or len(error["loc"]) != 1:
        return None
    key = error["loc"][0]
    homes = [f"[[{name}]]" if _is_array(model, name) else f"[{name}]" for name, tables in _tables_of(model).items()
             if any(key in table.model_fields for table in tables)]
    return f"a key of {' or '.join(homes)}: write it under that table" if homes else None


def _array_of_tables_hint(error: dict, model: type[BaseModel]) -> str | None:
    """For an array of tables written as one table (``[faults]`` for ``[[faults]]``), how to write it; None
    otherwise."""
    loc = error["loc"]
    if error["type"] != "list_type" or len(loc) != 1 or not isinstance(error.get("input"), dict):
        return None
    if not _is_array(model, loc[0]):
        return None
    return f"an array of tables: write each entry under its own [[{loc[0]}]] (two brackets), not [{loc[0]}]"


def format_validation_error(exc: ValidationError, model: type[BaseModel], prefix: str = "",
                       top_level_keys=frozenset()) -> str:
    """One line per field of the error of validating the table ``model``: its dotted path
    (``faults[1].amplitude``) and what is wrong (only that for the file; :func:`~wingwatch.sections.error_message`:
    an unknown key with the keys of its table and the closest of them).

    The alternatives of a union (``agent``: an index or a label) are told
    on one line, joined by "or". An unknown key inside a table that is one
    of ``top_level_keys`` is told :data:`TOP_LEVEL_HINT`. A missing or unknown
    kind of an entry is told with the kinds it takes (:func:`_kind_problem`).
    """
    messages: dict[str, list[str]] = {}
    for error in exc.errors():
        parts = _error_location(error, prefix)
        top_level = error["type"] == "extra_forbidden" and len(parts) > 1 and parts[-1] in top_level_keys
        note = f"{parts[-1]} is a top-level key: {TOP_LEVEL_HINT}" if top_level else _misplaced_key(error, model)
        text = _array_of_tables_hint(error, model) or error_message(error, model, note)
        if not prefix and (kind := _kind_problem(error)):
            text, parts = kind, parts if parts[-1] == "kind" else [*parts, "kind"]
        messages.setdefault(".".join(parts), []).append(text)
    lines = []
    for field, texts in messages.items():
        told = " or ".join(dict.fromkeys(texts))
        between = " " if told.startswith(KIND_REQUIRED) else ": "
        lines.append(f"{field}{between}{told}" if field else told)  # an error of the whole file has no key to name
    return invalid_scenario(lines)
