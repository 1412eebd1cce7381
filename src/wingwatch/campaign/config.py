"""Campaign files: a TOML description of a Monte Carlo study, validated with pydantic.

A campaign names a base scenario (a file or a built-in name), how many runs
to make at every sweep point, the sweep (scenario fields changed by dotted
path, on a grid or by random sampling), the metrics to keep per run and
whether to keep decimated trajectories. Errors are
:class:`~wingwatch.errors.ScenarioError` naming the field
(``sweep[0].values: ...``). Numbers and booleans are strict: a string or a
boolean where a number is wanted (``runs = "2"``) is refused, not converted
(an integer is a valid float); numbers of seconds and sampling ranges must be finite.

Example
-------
>>> campaign = parse_campaign({"scenario": "paper_wind", "runs": 10,
...     "sweep": [{"path": "estimator.mu", "values": [0.6, 1.2]}]})
>>> campaign.config.runs, campaign.config.sweep[0].name
(10, 'estimator_mu')
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from pathlib import Path
from typing import Annotated, Any

from pydantic import Field, ValidationError, field_validator, model_validator

from wingwatch.campaign.metric_labels import METRIC_LABELS, STATISTICS
from wingwatch.detection import RATE_METRICS
from wingwatch.errors import ScenarioError
from wingwatch.sections import Section
from wingwatch.tomlfiles import file_label, naming_file, packaged_file, packaged_names, read_toml
from wingwatch.scenario import BUILTIN_SCENARIOS, CAMPAIGN_BASE_KEY, INVALID_SCENARIO, Scenario, load_scenario
from wingwatch.scenario.field_errors import format_validation_error
from wingwatch.simulate import RESULT_CHANNELS, RESULT_VARIABLES

__all__ = ["CampaignFile", "Campaign", "SweepParameter", "load_campaign", "parse_campaign",
           "FAULT_METRICS", "TRAJECTORY_VARIABLES", "BUILTIN_CAMPAIGNS", "recorded_variables"]

#: Per-run, per-agent, per-fault metrics of :func:`wingwatch.metrics.fault_estimation_metrics` a campaign can keep.
FAULT_METRICS = ("rmse", "max_abs_error", "mean_abs_error", "mean_error", "fault_scale", "fault_mean_abs",
                 "relative_mean_abs_error_pct", "relative_mean_error_pct", "convergence_time")

#: Results variables of :meth:`wingwatch.simulate.Simulation.run` that can be kept as trajectories.
TRAJECTORY_VARIABLES = RESULT_VARIABLES

#: Campaign files shipped with the package.
BUILTIN_CAMPAIGNS = packaged_names("campaigns")

_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")

#: The dimensions, coordinates and bookkeeping variables of a campaign's batch files, loaded results
#: (:func:`~wingwatch.campaign.store.load_campaign_results`), summary.nc and summary.csv's columns.
_CAMPAIGN_FILE_NAMES = ("point", "point_label", "has_wind", "estimates_converge", "gamma_d", "certified_gamma",
                        "run", "agent", "status", "error_type", "error_message", "warning", "warning_category",
                        "warning_message", "warning_count", "statistic", "metric", "runs_ok", "runs_failed",
                        "runs_missing")  # tests/test_campaign.py checks the files hold no other name
_CHANNEL_DIMS = tuple(sorted({dim for dim in RESULT_CHANNELS.values() if dim}))

#: Names a sweep parameter cannot take, because a campaign's files already use them: a sweep parameter is a
#: coordinate of the results and summary.nc and a column of summary.csv, beside these (traj_* too).
RESERVED_NAMES = frozenset(_CAMPAIGN_FILE_NAMES + _CHANNEL_DIMS + tuple(f"{dim}_units" for dim in _CHANNEL_DIMS)
                           + STATISTICS + tuple(METRIC_LABELS))


def reserved_name_problem(name: str) -> str | None:
    """Why ``name`` cannot name a sweep parameter (:data:`RESERVED_NAMES`, ``traj_*``), or None."""
    if name in RESERVED_NAMES or name.startswith("traj_"):
        return (f"name {name!r} is already a coordinate, variable or summary.csv column of the campaign's files "
                "(set name = ... to another)")
    return None
_NAME = r"[A-Za-z_][A-Za-z0-9_]*"
#: A scenario field's path: tables by dots, list entries by [k] (``faults[1].amplitude``).
FIELD_PATH = re.compile(rf"{_NAME}(\[\d+\])*(\.{_NAME}(\[\d+\])*)*")
#: One step of a field path: a name or an [index].
PATH_STEP = re.compile(rf"({_NAME})|\[(\d+)\]")


def path_problem(path: str) -> str | None:
    """Why ``path`` is not a field path (for an error message), or None."""
    return None if FIELD_PATH.fullmatch(path) else \
        f"{path!r} is not a field path like 'estimator.mu' or 'faults[1].amplitude'"

#: The largest run index: run indices are int64.
MAX_RUN_INDEX = 2**63 - 1

_Int = Annotated[int, Field(strict=True)]
_Float = Annotated[float, Field(strict=True, allow_inf_nan=False)]  # strict still takes a TOML integer
_Bool = Annotated[bool, Field(strict=True)]
_Int64 = Annotated[int, Field(strict=True, ge=-MAX_RUN_INDEX - 1, le=MAX_RUN_INDEX)]


class _Section(Section):
    """A campaign table: a scenario table's checks (:class:`wingwatch.sections.Section`), strict types."""


def _first_repeat(values: list) -> tuple[int, int] | None:
    """The indices (earlier, later) of the first value given twice (``==``: 1 and 1.0 set a float field alike)."""
    for k, value in enumerate(values):
        if value in values[:k]:
            return values.index(value), k
    return None


class SweepParameter(_Section):
    """One swept scenario field: a grid axis (``values``) or a random one (``uniform``, ...)."""

    path: str = Field(description="dotted path of a scenario field, e.g. 'faults[1].amplitude'")
    name: str | None = Field(None, description="short name for tables, figures and results coordinates")
    values: list[Any] | None = Field(None, description="grid values")
    uniform: tuple[_Float, _Float] | None = Field(None, description="random, uniform on [low, high]")
    log_uniform: tuple[_Float, _Float] | None = Field(None, description="random, log-uniform on [low, high] (> 0)")
    integers: tuple[_Int64, _Int64] | None = Field(None, description="random integers on [low, high] inclusive")

    @field_validator("path")
    @classmethod
    def _a_field_path(cls, path: str) -> str:
        problem = path_problem(path)
        if problem:
            raise ValueError(problem)
        return path

    @model_validator(mode="after")
    def _one_kind(self):
        kinds = [k for k in ("values", "uniform", "log_uniform", "integers") if getattr(self, k) is not None]
        if len(kinds) != 1:
            raise ValueError("give exactly one of values, uniform, log_uniform, integers"
                             + (f" (found {', '.join(kinds)})" if kinds else ""))
        if self.values is not None and not self.values:
            raise ValueError("values must not be empty")
        for kind in ("uniform", "log_uniform", "integers"):
            bounds = getattr(self, kind)
            if bounds is not None and not bounds[0] <= bounds[1]:
                raise ValueError(f"{kind} needs low <= high, got {list(bounds)}")
        if self.uniform is not None and not math.isfinite(self.uniform[1] - self.uniform[0]):
            raise ValueError(f"uniform range {list(self.uniform)} is too wide: high - low is not a finite number")
        if self.log_uniform is not None and self.log_uniform[0] <= 0:
            raise ValueError(f"log_uniform needs low > 0, got {self.log_uniform[0]}")
        if self.name is None:
            object.__setattr__(self, "name", re.sub(r"\W+", "_", self.path).strip("_") or "parameter")
        elif not _IDENTIFIER.match(self.name):
            raise ValueError(f"name {self.name!r} must be an identifier (letters, digits, _)")
        reserved = reserved_name_problem(self.name)
        if reserved:
            raise ValueError(reserved)
        return self

    @model_validator(mode="after")
    def _distinct_values(self):
        """Each grid value once: a repeated one would make identical sweep points with the same label."""
        repeat = None if self.values is None else _first_repeat(self.values)
        if repeat is not None:
            earlier, later = repeat
            raise ValueError(f"sweep {self.name} ({self.path}) gives the value "
                             f"{json.dumps(self.values[later], default=str)} twice (values[{earlier}] and "
                             f"values[{later}]): a repeated value makes an identical sweep point with the same "
                             "label; give each value once")
        return self

    @property
    def is_random(self) -> bool:
        """True for a randomly sampled parameter."""
        return self.values is None


class SamplingSection(_Section):
    """Random sampling of the random sweep parameters (crossed with the grid)."""

    points: _Int = Field(1, ge=1, description="number of random parameter draws")
    seed: _Int = Field(0, ge=0, description="seed of the parameter sampler")


class MetricsSection(_Section):
    """What is kept per run."""

    fault: list[str] = Field(default_factory=lambda: list(FAULT_METRICS), description="fault-estimation metrics")
    agents: list[str] | None = Field(None, description="agent labels to keep (default: all)")
    settle: _Float = Field(5.0, ge=0, description="s after a fault onset excluded from the error window")
    tolerance_fraction: _Float = Field(0.05, gt=0, lt=1, description="convergence band / fault scale")
    hold: _Float = Field(5.0, ge=0,
                         description="s the error must stay in the band before the record ends for a convergence time")
    disturbance_ratio: _Bool = Field(True, description="|d| with wind over |d| of the same run without wind")
    detection: list[str] = Field(default_factory=list, description="detection metrics per run and UAV (of the "
                                                                   "health monitor: [health] enabled = true)")

    @field_validator("fault")
    @classmethod
    def _known(cls, names: list[str]) -> list[str]:
        return _known_metrics(names, FAULT_METRICS)

    def kept_positions(self, labels: list[str]) -> list[int] | slice:
        """The positions in a point's agent ``labels`` of the agents whose metrics are kept (``agents``, in its
        order; all by default: a slice, which indexes without a copy)."""
        return [labels.index(agent) for agent in self.agents] if self.agents else slice(None)

    @field_validator("detection")
    @classmethod
    def _known_detection(cls, names: list[str]) -> list[str]:
        return _known_metrics(names, RATE_METRICS)


def _known_metrics(names: list[str], known: tuple[str, ...]) -> list[str]:
    """``names``, checked: each in ``known``, none repeated (ValueError otherwise)."""
    unknown = [name for name in names if name not in known]
    if unknown:
        raise ValueError(f"unknown metric(s) {', '.join(unknown)}; known: {', '.join(known)}")
    if len(set(names)) != len(names):
        raise ValueError("metric names repeat")
    return names


class TrajectorySection(_Section):
    """Decimated trajectories to keep with the metrics."""

    keep: _Bool = False
    every: _Float = Field(1.0, gt=0, description="sample period of the kept trajectories, s (a multiple of record_dt)")
    variables: list[str] = Field(default_factory=lambda: ["f", "f_hat", "d"])

    @field_validator("variables")
    @classmethod
    def _known(cls, names: list[str]) -> list[str]:
        unknown = [name for name in names if name not in TRAJECTORY_VARIABLES]
        if unknown:
            raise ValueError(f"unknown variable(s) {', '.join(unknown)}; known: {', '.join(TRAJECTORY_VARIABLES)}")
        return names


def recorded_variables(metrics: MetricsSection, trajectories: TrajectorySection) -> set[str]:
    """The trajectory variables a batch records: those its metrics read and those it keeps.

    ``f_equivalent`` is recorded only by a scenario with actuator failures (the metrics' reference then).
    """
    kept = set(trajectories.variables) if trajectories.keep else set()
    return {"f", "f_hat", "f_equivalent"} | ({"d"} if metrics.disturbance_ratio else set()) | kept


class CampaignFile(_Section):
    """A validated campaign file (the TOML's content)."""

    name: str = "campaign"
    description: str = ""
    scenario: str = Field(description="base scenario: a path (relative to the campaign file) or a built-in name")
    runs: _Int = Field(ge=1, description="runs per sweep point; run r draws from the random streams (seed, r)")
    first_run: _Int = Field(0, ge=0, description="index of the first run")
    seed: _Int | None = Field(None, ge=0, description="base seed (default: the scenario's)")
    common_random_numbers: _Bool = Field(True, description="every sweep point uses the same random streams")
    batch_size: _Int | None = Field(None, ge=1, description="runs per batch (default: sized to the campaign)")
    sweep: list[SweepParameter] = Field(default_factory=list)
    sampling: SamplingSection = SamplingSection()
    metrics: MetricsSection = MetricsSection()
    trajectories: TrajectorySection = TrajectorySection()

    @model_validator(mode="after")
    def _consistent(self):
        if self.first_run > MAX_RUN_INDEX - (self.runs - 1):
            raise ValueError(f"the last run index first_run + runs - 1 = {self.first_run + self.runs - 1} exceeds "
                             f"{MAX_RUN_INDEX}, the largest run index (int64)")
        names = [p.name for p in self.sweep]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise ValueError(f"sweep parameter names repeat: {', '.join(repeated)} (set name = ... to tell them apart)")
        paths = [p.path for p in self.sweep]
        repeat = _first_repeat(paths)
        if repeat is not None:
            earlier, later = repeat
            raise ValueError(f"sweep[{earlier}] ({self.sweep[earlier].name}) and sweep[{later}] "
                             f"({self.sweep[later].name}) both sweep {paths[later]}: sweep a field once (a grid axis "
                             "of all its values, or one random range)")
        return self


class Campaign:
    """A campaign file with its base scenario loaded.

    Attributes
    ----------
    config : CampaignFile
    scenario : Scenario
        The base scenario (with the campaign's seed, if it sets one).
    source_text : str
        The campaign file's text (stored with the results).
    source : str
        How messages name the campaign file (:func:`~wingwatch.tomlfiles.file_label`: its path as given, or
        ``built-in campaign NAME``); empty for a campaign not read from a file. The errors of planning it
        (:func:`~wingwatch.campaign.plan.plan_campaign`, :func:`~wingwatch.campaign.plan.check_points`) start
        with it, as those of reading it do: with several campaign files, the message says which is wrong.
    runs_given_by : str or None
        The command-line option that set ``config.runs`` (``"--runs"``: :meth:`with_runs`), or None when the
        file's ``runs`` is run; the messages of a refused resume name it.
    """

    def __init__(self, config: CampaignFile, scenario: Scenario, source_text: str = "", source: str = "",
                 runs_given_by: str | None = None) -> None:
        self.config, self.scenario, self.source_text, self.source = config, scenario, source_text, source
        self.runs_given_by = runs_given_by

    def with_runs(self, runs: int, option: str = "--runs") -> "Campaign":
        """This campaign with ``runs`` runs per sweep point instead of its file's, as the command-line ``option``
        asks: runs first_run .. first_run + runs - 1, each the run of that index in the file's campaign (its seeds
        come from the run index, so a shorter campaign is the start of the longer one).

        The stored text (``source_text``, which the manifest and the results keep) says ``runs = <runs>``, with a
        comment naming ``option`` and the file's runs, so that it describes what was run.

        Raises
        ------
        ScenarioError
            ``runs`` is not a run count the file could give (an integer >= 1 whose last run index fits in
            int64), naming ``option``.
        """
        try:
            config = CampaignFile.model_validate({**self.config.model_dump(exclude_unset=True), "runs": runs})
        except ValidationError as exc:
            problem = exc.errors()[0]["msg"].removeprefix("Value error, ")
            raise ScenarioError(f"{option} {runs!r}: {problem}") from None
        text = _text_with_runs(self.source_text, self.config.runs, runs, option)
        return Campaign(config, self.scenario, text, self.source, runs_given_by=option)


#: The top-level ``runs = ...`` line of a campaign file (a table's keys come after its header, and no campaign
#: table has a key ``runs``).
_RUNS_LINE = re.compile(r"(?m)^runs[ \t]*=[ \t]*[^\s#]+")


def _text_with_runs(text: str, before: int, runs: int, option: str) -> str:
    """Campaign file ``text`` whose ``runs = before`` line says ``runs = runs``, commented as set by ``option``; a
    text where no such line reads as ``before`` (a file written otherwise) keeps it, and a first comment line says
    what was run."""
    note = f"{option} {runs}; the file: runs = {before}"
    changed = _RUNS_LINE.sub(f"runs = {runs}  # {note}", text, count=1)
    try:
        if tomllib.loads(changed).get("runs") == runs:
            return changed
    except tomllib.TOMLDecodeError:
        pass
    return f"# run with runs = {runs} ({note})\n{text}"


def _base_scenario(reference: str, source_dir: Path) -> Scenario:
    path = Path(reference)
    if not path.is_absolute():
        candidate = source_dir / path
        if candidate.exists() or reference not in BUILTIN_SCENARIOS:
            path = candidate
    try:
        return load_scenario(path if path.exists() else reference)
    except ScenarioError as exc:
        raise ScenarioError(f"scenario: {exc}") from None


def parse_campaign(data: dict, source_text: str = "", source_dir: str | Path = ".", source: str = "") -> Campaign:
    """Validate a campaign given as a dict (as read from TOML) and load its base scenario.

    ``source`` names the file it was read from (:attr:`Campaign.source`): its errors, and those of planning
    it, start with ``source: ``; none for a campaign built in Python.
    """
    with naming_file(source):
        _refuse_a_scenario_file(data)
        try:
            config = CampaignFile.model_validate(data)
        except ValidationError as exc:
            message = format_validation_error(exc, CampaignFile, top_level_keys=set(CampaignFile.model_fields))
            raise ScenarioError(message.replace(INVALID_SCENARIO, "invalid campaign:", 1)) from None
        scenario = _base_scenario(config.scenario, Path(source_dir))
        if config.seed is not None:
            scenario = scenario.with_overrides(seed=config.seed)
    return Campaign(config, scenario, source_text, source)


def _refuse_a_scenario_file(data: dict) -> None:
    """A scenario file given as a campaign (no base ``scenario``, a scenario's sections) is told so in one line,
    instead of an unknown key for each of its sections and a missing ``scenario`` and ``runs``."""
    if not isinstance(data, dict) or CAMPAIGN_BASE_KEY in data:
        return
    sections = sorted(set(data) & (set(Scenario.model_fields) - set(CampaignFile.model_fields)))
    if sections:
        shown = ", ".join(f"[{name}]" for name in sections[:3]) + (", ..." if len(sections) > 3 else "")
        raise ScenarioError(f"this is a scenario file ({shown}; no {CAMPAIGN_BASE_KEY!r} key naming a base "
                            "scenario), not a campaign: check it with 'wingwatch check', run it with 'wingwatch "
                            "run'; a campaign file names it as scenario = \"FILE\"")


def builtin_campaign_path(name: str) -> Path:
    """Path of a campaign file shipped with wingwatch."""
    return packaged_file("campaigns", name, "campaign")


def load_campaign(path: str | Path) -> Campaign:
    """Read and validate a campaign TOML file (or a built-in name)."""
    data, text, resolved = read_toml(path, "campaign", BUILTIN_CAMPAIGNS, builtin_campaign_path)
    return parse_campaign(data, source_text=text, source_dir=resolved.parent,
                          source=file_label(path, "campaign", BUILTIN_CAMPAIGNS))
