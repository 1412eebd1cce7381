"""Campaign results on disk: a manifest and one netCDF file per finished batch.

Layout of a campaign directory::

    DIR/manifest.json           the plan: campaign file text, sweep points with their
                                scenarios and fingerprints, run indices (written first);
                                the sessions that ran it (start time, wingwatch version)
    DIR/batches/p0001_r0000050-0000099.nc
                                one finished batch: point 1, runs 50..99, per-run metrics,
                                status and errors, optional trajectories, the warnings
                                raised while it was computed (:func:`campaign_warnings`)
    DIR/points/p0001_setup.nc   the set-up of point 1: its model, estimator gains (as designed,
                                for ``gains = "design"``) and starting graph (:func:`load_point_setup`)
    DIR/summary/                written by ``wingwatch campaign summarize``

A batch file is written to ``*.partial`` and renamed into place
(:func:`wingwatch.results.write_results`), so a file either holds a complete
batch or does not exist: an interrupted campaign loses only the batches in
flight, and resuming re-plans exactly the runs that have no file. A batch
file that cannot be read all the same (truncated by a full disk or a bad
copy) is taken as missing on resume: a warning names it, it is renamed to
``*.nc.unreadable`` and its runs are run again. Two batch files holding
the same run of a point are refused (naming both) by resume and loading, and so
is a batch file holding other runs than its name says by loading; a damaged
manifest (fields missing or mistyped, unknown format) by every reader. The files
are netCDF4/HDF5 rather than zarr because a single file per batch can be
renamed atomically, is cheap to list, and opens in MATLAB (``ncread``) and
every netCDF tool without extra libraries.
"""

from __future__ import annotations

import dataclasses
import json
import re
import tomllib
import warnings
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, NamedTuple

import numpy as np
import xarray as xr

from wingwatch.campaign.batch import OUTCOME_ATTRS, batch_warnings
from wingwatch.campaign.metric_labels import METRIC_DEFINITION_CHANGES, METRIC_DEFINITIONS, sweep_attrs, sweep_axis
from wingwatch.campaign.plan import (CONVERGENCE_ATTRS, CONVERGENCE_FLAGS, DESIGN_FACTS, Batch, CampaignPlan,
                                     SweepPoint, fingerprint, json_value, result_settings, written_settings)
from wingwatch.errors import ResultsWriteError, ScenarioError, SimulationError, caller_stacklevel, failure_reason
from wingwatch.provenance import code_version, file_attrs
from wingwatch.results import write_completed_text, write_results

__all__ = ["CampaignStore", "check_results_directory", "load_campaign_results", "load_point_setup", "campaign_warnings",
           "StoredWarning", "merged_order", "STATUS_OK", "STATUS_FAILED", "STATUS_MISSING"]

STATUS_OK, STATUS_FAILED, STATUS_MISSING = 0, 1, 2
_BATCH_NAME = re.compile(r"^p(\d{4,})_r(\d{7,})-(\d{7,})\.nc$")
#: Appended to the name of a batch file found unreadable on resume (its runs are run again).
UNREADABLE_SUFFIX = ".unreadable"
FORMAT = "wingwatch-campaign/1"


def _stored_config(manifest: dict):
    """The stored campaign file's settings (a CampaignFile), or None when they cannot be read (a manifest written
    by hand)."""
    from wingwatch.campaign.config import CampaignFile

    try:
        return CampaignFile.model_validate(tomllib.loads(manifest.get("campaign_file", "")))
    except (tomllib.TOMLDecodeError, ValueError):
        return None


def _changed_settings(plan: CampaignPlan, manifest: dict) -> list[str]:
    """The ``[metrics]`` and ``[trajectories]`` settings that differ from the stored campaign file's, as text.

    ``["metrics.hold: 5.0 then, 3.0 now"]``: those whose canonical form
    (:func:`~wingwatch.campaign.plan.result_settings`) differs at some point;
    in a directory written by earlier code, whose fingerprints cover the
    settings as written, those written otherwise. None when the
    stored file cannot be read (a manifest written by hand).
    """
    stored = _stored_config(manifest)
    if stored is None:
        return []
    now = plan.campaign.config
    then_written, now_written = written_settings(stored), written_settings(now)

    def differs(section: str, key: str, then: dict, current: dict) -> bool:
        """A setting of both canonical forms that differs, or one of only one (``hold`` once ``convergence_time``
        is kept) written otherwise."""
        if key in then and key in current:
            return then[key] != current[key]
        return then_written[section][key] != now_written[section][key]

    differing = set()
    for point in plan.points:
        then, current = result_settings(stored, point.scenario), result_settings(now, point.scenario)
        differing |= {(section, key) for section in current for key in {*then[section], *current[section]}
                      if differs(section, key, then[section], current[section])}
    if not differing and any(entry["fingerprint"] == fingerprint(point.scenario, then_written)
                             for point, entry in zip(plan.points, manifest["points"])):
        differing = {(section, key) for section, settings in now_written.items() for key, value in settings.items()
                     if then_written[section][key] != value}
    return [f"{section}.{key}: {json.dumps(then_written[section][key])} then, {json.dumps(value)} now"
            for section, settings in now_written.items() for key, value in settings.items()
            if (section, key) in differing]


def _resumes(point: SweepPoint, stored: str, config) -> bool:
    """Whether ``point`` goes on with the stored point of fingerprint ``stored``: the same canonical fingerprint,
    or, for a directory written by earlier code (up to commit 6672003), the same fingerprint of the settings as
    written in ``config`` (the current campaign file's)."""
    return stored == point.fingerprint or stored == fingerprint(point.scenario, written_settings(config))


def with_stored_fingerprints(plan: CampaignPlan, manifest: dict | None) -> CampaignPlan:
    """``plan`` with its points' fingerprints as ``manifest`` stores them, the manifest that
    :meth:`CampaignStore.check` accepted for ``plan`` (None: a new campaign, ``plan`` as it is).

    They differ in a directory written by earlier code (up to commit 6672003), whose
    fingerprints hash the settings as written (:func:`_resumes`): the
    batches still to run carry the stored fingerprint, as the manifest
    does, so that loading finds them of the same campaign.
    """
    if manifest is None:
        return plan
    points = tuple(dataclasses.replace(point, fingerprint=entry["fingerprint"])
                   for point, entry in zip(plan.points, manifest["points"]))
    return dataclasses.replace(plan, points=points)


def _sessions(manifest: dict) -> list[dict]:
    """The manifest's sessions (start time, wingwatch version); one, from its other fields, in a manifest without."""
    return manifest.get("sessions") or [{"started": manifest.get("written", ""),
                                         "wingwatch_version": manifest["wingwatch_version"]}]


#: What the manifest keeps of where a campaign's runs come from, which :func:`load_campaign_results` (and so
#: summary.nc) carries as attributes: the campaign file's text, the base scenario's and the base seed (the last two
#: absent in directories written by earlier code).
MANIFEST_PROVENANCE = ("campaign_file", "scenario", "seed")

_MANIFEST_FIELDS = {"name": str, "description": str, "wingwatch_version": str, "runs": list, "parameters": list,
                    "points": list}
_POINT_FIELDS = {"label": str, "fingerprint": str, "has_wind": bool, "values": dict}


def _manifest_problem(manifest: Any) -> str | None:
    """What is wrong with a manifest read from disk (missing fields, wrong types, unknown format), or None."""
    if not isinstance(manifest, dict):
        return f"a JSON object expected, got {type(manifest).__name__}"
    if manifest.get("format") != FORMAT:
        return f"format {manifest.get('format')!r}, expected {FORMAT!r}"

    def wrong(entry: dict, fields: dict, where: str) -> str | None:
        for key, kind in fields.items():
            if key not in entry:
                return f"{where}no field {key!r}"
            if not isinstance(entry[key], kind):
                return f"{where}{key!r} is {type(entry[key]).__name__}, not {kind.__name__}"
        return None

    if problem := wrong(manifest, _MANIFEST_FIELDS, ""):
        return problem
    if not all(isinstance(r, int) and not isinstance(r, bool) for r in manifest["runs"]):
        return "'runs' must be a list of integer run indices"
    if not isinstance(manifest.get("sessions") or [], list):
        return "'sessions' must be a list"
    for k, session in enumerate(manifest.get("sessions") or []):
        if not isinstance(session, dict) or (problem := wrong(session, {"wingwatch_version": str}, f"sessions[{k}]: ")):
            return problem or f"sessions[{k}] is not an object"
    for k, parameter in enumerate(manifest["parameters"]):
        if not isinstance(parameter, dict) or (problem := wrong(parameter, {"name": str, "path": str},
                                                                  f"parameters[{k}]: ")):
            return problem or f"parameters[{k}] is not an object"
        if not isinstance(parameter.get("random", False), bool):  # absent in manifests written by earlier code
            return f"parameters[{k}]: 'random' is {type(parameter['random']).__name__}, not bool"
    for k, point in enumerate(manifest["points"]):
        if not isinstance(point, dict) or (problem := wrong(point, _POINT_FIELDS, f"points[{k}]: ")):
            return problem or f"points[{k}] is not an object"
        missing = [p["name"] for p in manifest["parameters"] if p["name"] not in point["values"]]
        if missing:
            return f"points[{k}]: no value of parameter(s) {', '.join(missing)}"
    return None


def check_results_directory(directory: str | Path) -> None:
    """Refuse (ScenarioError) a results directory that cannot be one: a file, or a path through a file.

    Checked before the campaign is planned, so that the mistake (``--out``
    naming the campaign file, say) is said before the sweep's warnings and
    not, as the directory's creation fails once the cluster runs, as
    ``.../batches: Not a directory``. Creates nothing.
    """
    path = Path(directory)
    blocking = next((folder for folder in (path, *path.parents) if folder.exists()), None)
    if blocking is not None and not blocking.is_dir():
        where = "it is a file" if blocking == path else f"{blocking} is a file"
        raise ScenarioError(f"cannot write the campaign's results to {path}: {where}, not a directory; give the "
                            "path of a new directory (or of this campaign's results, to resume them)")


class CampaignStore:
    """The results directory of one campaign.

    Parameters
    ----------
    directory : path
        The directory.
    history : str
        The command (or Python call) whose session writes here: the
        ``history`` of the files it writes (:func:`~wingwatch.provenance.file_attrs`) and of its session in the
        manifest.
    """

    def __init__(self, directory: str | Path, history: str = "wingwatch.campaign.store.CampaignStore") -> None:
        self.directory = Path(directory)
        self.history = history
        self.batch_dir = self.directory / "batches"
        self.setup_dir = self.directory / "points"
        self.manifest_path = self.directory / "manifest.json"
        self.unreadable: list[Path] = []  # batch files check() could not read on resume; begin() renames them
        self.failed_before = 0  # failed runs in the batch files check() read on resume
        # (point, path, warning records) of each batch file check() read on resume: the warnings_before() it keeps
        self._warnings_before: list[tuple[int, Path, list[tuple[str, str, int]]]] = []

    # manifest -------------------------------------------------------------
    def manifest(self) -> dict:
        """The stored manifest (ScenarioError if the directory holds no campaign)."""
        if not self.manifest_path.exists():
            raise ScenarioError(f"{self.directory} holds no campaign results (no manifest.json)")
        try:
            manifest = json.loads(self.manifest_path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise ScenarioError(f"cannot read {self.manifest_path}: {exc}") from None
        problem = _manifest_problem(manifest)
        if problem:
            raise ScenarioError(f"{self.manifest_path} is not a valid campaign manifest: {problem}")
        return manifest

    def prepare(self, plan: CampaignPlan, resume: bool, setups: Mapping[int, xr.Dataset] | None = None) -> None:
        """:meth:`check` the directory for ``plan``, then :meth:`begin` the session (of the plan with the stored
        fingerprints: :func:`with_stored_fingerprints`), keeping ``setups``."""
        previous = self.check(plan, resume)
        self.begin(with_stored_fingerprints(plan, previous), previous, setups)

    def check(self, plan: CampaignPlan, resume: bool) -> dict | None:
        """Whether ``plan`` may start (or, with ``resume``, finish) here; the stored manifest when resuming.

        The refusals of :meth:`check_manifest`; then resuming with a wingwatch
        version that none of the campaign's earlier sessions ran warns
        (:class:`RuntimeWarning`): the runs already stored may differ from
        what this version computes, by rounding or more. So does each batch
        file that cannot be read (every file is opened, about 4 ms a file): its
        runs count as not done (:meth:`finished`) and :meth:`begin` renames it
        to ``*.nc.unreadable``; the failed runs of the others are counted
        (``failed_before``) and their warnings kept (:meth:`warnings_before`),
        in that one read of each file. Writes nothing.

        Raises
        ------
        ScenarioError, SimulationError
            As :meth:`check_manifest`.
        """
        previous, files = self._checked_manifest(plan, resume)
        if previous is not None:
            self._warn_of_other_versions(previous)
            self.unreadable, self.failed_before, self._warnings_before = self._read_batches(files)
        return previous

    def warnings_before(self) -> list[tuple[int, Path, list[tuple[str, str, int]]]]:
        """What :meth:`stored_warnings` returns, as :meth:`check` read it on resume (none before a resume's check).

        Reading the files again would double a resume's start-up: opening a
        batch file costs milliseconds, a campaign may have thousands.
        """
        return list(self._warnings_before)

    def check_manifest(self, plan: CampaignPlan, resume: bool) -> dict | None:
        """What :meth:`check` refuses, without opening a batch file; the stored manifest when resuming.

        Runs may be added on resume (a larger ``runs``), never left out: a
        smaller ``runs`` would rewrite the manifest to fewer runs and
        summaries would ignore the others without a word. The sweep points
        and everything that determines their results must be unchanged, and
        no run may be stored twice (:meth:`batch_files`). For a caller that
        must refuse early and runs the campaign later (``wingwatch run
        paper``), whose :func:`~wingwatch.campaign.execute.run_campaign` then
        checks (and reads the batch files) once.

        Raises
        ------
        ScenarioError
            Results already here without ``resume``, a changed campaign, or
            one without some of the stored runs.
        SimulationError
            Two batch files holding the same run of a point.
        """
        return self._checked_manifest(plan, resume)[0]

    def _checked_manifest(self, plan: CampaignPlan, resume: bool
                          ) -> tuple[dict | None, list[tuple[int, range, Path]]]:
        """:meth:`check_manifest`'s stored manifest (None: a new campaign) and the :meth:`batch_files` it listed
        (none for a new campaign), so that :meth:`check` reads them without listing the directory again."""
        exists = self.manifest_path.exists()
        if exists and not resume:
            raise ScenarioError(f"{self.directory} already holds campaign results; pass --resume to finish them "
                                "or choose another output directory")
        if not exists:
            return None, []
        previous = self.manifest()
        self._check_same_points(plan, previous)
        self._check_runs_kept(plan, previous)
        return previous, self.batch_files()

    def begin(self, plan: CampaignPlan, previous: dict | None, setups: Mapping[int, xr.Dataset] | None = None
              ) -> None:
        """Record a session of ``plan``, clear unfinished files and keep the points' set-ups.

        Parameters
        ----------
        plan : CampaignPlan
            The campaign's plan (with the stored fingerprints on resume).
        previous : dict or None
            The manifest :meth:`check` gave (None: a new campaign).
        setups : mapping of int to xarray.Dataset, optional
            By point index, the set-up of the point
            (:func:`~wingwatch.campaign.plan.check_points` returns them):
            kept by :meth:`write_setups`.
        """
        self.batch_dir.mkdir(parents=True, exist_ok=True)
        for stale in [*self.batch_dir.glob("*.partial"), *self.setup_dir.glob("*.partial")]:
            stale.unlink()
        for path in self.unreadable:  # kept for a look, out of the way of the batch that replaces it
            path.replace(path.with_name(path.name + UNREADABLE_SUFFIX))
        self._write_manifest(plan, previous)
        self.write_setups(plan, setups or {})

    def _check_same_points(self, plan: CampaignPlan, manifest: dict) -> None:
        """The points must be those stored, in order; their fingerprints say so (labels are for reading only).

        A fingerprint also covers the campaign's ``[metrics]`` and
        ``[trajectories]``, in their canonical form (a change that cannot
        alter a stored result, such as ``metrics.fault`` in another order, is
        no change): when only they changed, the error names their changed
        settings rather than every point.
        """
        stored, config = manifest["points"], plan.campaign.config
        changed = [(point, entry) for point, entry in zip(plan.points, stored)
                   if not _resumes(point, entry["fingerprint"], config)]
        if len(plan.points) == len(stored) and not changed:
            return
        settings = _changed_settings(plan, manifest)
        moved = [point.label for point, entry in changed
                 if json.loads(json.dumps(self._point_entry(point)["scenario"])) != entry.get("scenario")]
        if len(plan.points) != len(stored):
            detail = f"{len(stored)} sweep points then, {len(plan.points)} now"
        elif settings and not moved:
            raise ScenarioError(f"cannot resume in {self.directory}: the campaign's settings of what each run keeps "
                                f"differ from those its stored runs were computed with ({'; '.join(settings)}), so "
                                "the runs to do would not be comparable with them; set them back to finish this "
                                "campaign, or run the new settings in another output directory")
        else:
            detail = (f"changed sweep point(s): {', '.join(point.label for point, _ in changed)}"
                      + (f"; {'; '.join(settings)}" if settings else ""))
        raise ScenarioError(f"cannot resume in {self.directory}: the campaign differs from the one stored "
                            f"there ({detail}); only runs may be added. Use another output directory")

    def _check_runs_kept(self, plan: CampaignPlan, manifest: dict) -> None:
        """Every run of the stored campaign must stay in ``plan`` (``runs`` may grow, not shrink)."""
        stored, planned = manifest["runs"], plan.run_indices.tolist()
        left_out = sorted(set(stored) - set(planned))
        if left_out:
            option, runs = plan.campaign.runs_given_by, _runs_phrase(planned)
            asks, keep = ((f"{option} {len(planned)} asks for {runs}", f"give {option} {len(stored)} or more")
                          if option else (f"the campaign file asks for runs = {len(planned)} ({runs})",
                                          f"keep runs >= {len(stored)}"))
            first = f" and first_run = {min(stored)}" if min(stored) != min(planned) else ""
            raise ScenarioError(f"cannot resume in {self.directory}: {asks}, but the campaign stored there has "
                                f"{len(stored)} runs per point ({_runs_phrase(stored)}), and "
                                f"{_runs_phrase(left_out)} would be dropped from it; {keep}{first} to finish or extend "
                                "it, or use another output directory")

    def _warn_of_other_versions(self, manifest: dict) -> None:
        """Warn the first time this wingwatch version resumes a campaign that others ran, naming the changes of
        the metrics' definitions (:data:`~wingwatch.campaign.metric_labels.METRIC_DEFINITION_CHANGES`) since the
        earliest edition its sessions computed."""
        before = {session["wingwatch_version"] for session in _sessions(manifest)}
        current = code_version()
        if current in before:
            return
        earliest = min(session.get("metric_definitions", 1) for session in _sessions(manifest))
        changes = [METRIC_DEFINITION_CHANGES[k] for k in range(earliest + 1, METRIC_DEFINITIONS + 1)]
        mixed = (f"; and the metrics' definitions changed since: {'; '.join(changes)}: a point's runs will mix "
                 "both; run the campaign again into a new directory to have one") if changes else ""
        warnings.warn(f"resuming in {self.directory} a campaign begun with wingwatch "
                      f"{', '.join(sorted(before))}, with wingwatch {current}: its runs may differ from those "
                      "already stored; each batch file records the version that computed it (attribute "
                      f"wingwatch_version){mixed}", RuntimeWarning, stacklevel=caller_stacklevel())

    def _read_batches(self, files: list[tuple[int, range, Path]]
                      ) -> tuple[list[Path], int, list[tuple[int, Path, list[tuple[str, str, int]]]]]:
        """The batch files of ``files`` (:meth:`batch_files`) that cannot be read, each named in a warning; the
        failed runs the others hold; and (point, path, warning records) of each of those others, in order.

        A file whose warnings cannot be read counts as unreadable too: its
        runs are run again, as those of a file without a status.
        """
        import netCDF4

        unreadable, failed, recorded = [], 0, []
        for point, _, path in files:
            try:
                with netCDF4.Dataset(path) as ds:
                    status, records = np.asarray(ds["status"][:]), batch_warnings(ds)
                failed += int(np.count_nonzero(status == STATUS_FAILED))
                recorded.append((point, path, records))
            except Exception as exc:  # noqa: BLE001 - HDF5's OSError for a truncated file, no status, ...
                warnings.warn(f"{path} cannot be read ({type(exc).__name__}: {exc}): its runs will be run again "
                              f"and the file is renamed to {path.name}{UNREADABLE_SUFFIX}", RuntimeWarning,
                              stacklevel=caller_stacklevel())
                unreadable.append(path)
        return unreadable, failed, recorded

    def _write_manifest(self, plan: CampaignPlan, previous: dict | None) -> None:
        campaign = plan.campaign
        now = datetime.now(timezone.utc).isoformat(timespec="seconds")
        sessions = ([] if previous is None else _sessions(previous)) + [{"started": now,
                                                                         "wingwatch_version": code_version(),
                                                                         "metric_definitions": METRIC_DEFINITIONS,
                                                                         "history": self.history}]
        manifest = {
            "format": FORMAT,
            "name": campaign.config.name,
            "description": campaign.config.description,
            "written": now,
            "wingwatch_version": sessions[0]["wingwatch_version"],
            "sessions": sessions,
            "campaign_file": campaign.source_text,
            "scenario": campaign.scenario.stored_text(),
            "seed": campaign.scenario.seed,
            "runs": plan.run_indices.tolist(),
            "parameters": [{"name": p.name, "path": p.path, "random": p.is_random} for p in campaign.config.sweep],
            "points": [self._point_entry(p) for p in plan.points],
        }
        try:
            write_completed_text(self.manifest_path, json.dumps(manifest, indent=1))
        except OSError as exc:
            raise ResultsWriteError(f"cannot write the campaign's manifest {self.manifest_path} "
                                    f"({failure_reason(exc, with_file=False)}): the disk is full or the directory "
                                    "not writable; the batches finished before are kept", self.manifest_path) from None

    @staticmethod
    def _point_entry(point: SweepPoint) -> dict:
        return {"index": point.index, "label": point.label, "fingerprint": point.fingerprint,
                "values": {k: json_value(v) for k, v in point.values.items()}, "has_wind": point.has_wind,
                "seed": point.scenario.seed, "scenario": point.scenario.model_dump(mode="json")}

    # set-ups --------------------------------------------------------------
    def setup_path(self, point: int) -> Path:
        """Where the set-up (model, gains, graph) of sweep point ``point`` goes."""
        return self.setup_dir / f"p{point:04d}_setup.nc"

    def points_without_setup(self, plan: CampaignPlan) -> list[SweepPoint]:
        """The points of ``plan`` without a set-up file: all of them in a new campaign; on resume, those whose
        file was lost, or every point of a directory written before campaigns stored set-ups."""
        stored = {path.name for path in self.setup_dir.glob("p*_setup.nc")}
        return [point for point in plan.points if self.setup_path(point.index).name not in stored]

    def estimates_converge(self, n_points: int) -> np.ndarray:
        """Per sweep point, whether its estimates converge, as its set-up file says
        (:data:`~wingwatch.campaign.plan.CONVERGENCE_FLAGS`: 1 yes, 0 no, -1 unknown).

        Unknown where the point has no set-up file (its design is infeasible,
        or the directory was written before set-ups were stored) or one that
        does not say (written before it did) or cannot be read. Reads the
        files' attributes only (about 1 ms a file).

        Parameters
        ----------
        n_points : int
            The campaign's number of sweep points.
        """
        return self.setup_facts(n_points)["estimates_converge"]

    def setup_facts(self, n_points: int) -> dict[str, np.ndarray]:
        """Per sweep point, what its set-up file says of it: ``estimates_converge`` (int8, as
        :meth:`estimates_converge`) and each of :data:`~wingwatch.campaign.plan.DESIGN_FACTS` (float64, NaN
        where unknown: no set-up file, one written before it held them, or one that cannot be read).

        Parameters
        ----------
        n_points : int
            The campaign's number of sweep points.
        """
        import netCDF4

        facts = {"estimates_converge": np.full(n_points, CONVERGENCE_FLAGS[None], dtype=np.int8),
                 **{name: np.full(n_points, np.nan) for name in DESIGN_FACTS}}
        for point in range(n_points):
            path = self.setup_path(point)
            if path.exists():
                try:
                    with netCDF4.Dataset(path) as ds:
                        facts["estimates_converge"][point] = int(getattr(ds, "estimates_converge",
                                                                         CONVERGENCE_FLAGS[None]))
                        for name in DESIGN_FACTS:
                            facts[name][point] = float(getattr(ds, name, np.nan))
                except OSError:  # cut short: load_point_setup names it
                    pass
        return facts

    def write_setups(self, plan: CampaignPlan, setups: Mapping[int, xr.Dataset]) -> None:
        """Write each set-up of ``setups`` (by point index) to ``points/pNNNN_setup.nc`` where no such file is.

        A stored set-up is never rewritten: it holds the gains the points'
        runs were computed with (designed in the session that first built
        the point), which a later design may differ from in the last digits.

        Raises
        ------
        ResultsWriteError
            A file could not be written; those written before are kept.
        """
        for index, setup in setups.items():
            if not self.setup_path(index).exists():
                self._write_setup(plan.points[index], setup)

    def _write_setup(self, point: SweepPoint, setup: xr.Dataset) -> Path:
        """Write ``point``'s set-up atomically, its attributes naming the point (with its scenario's text and seed)
        and the version that built it."""
        attrs = {"point": point.index, "point_label": point.label, "fingerprint": point.fingerprint,
                 "seed": point.scenario.seed, "scenario": point.scenario.stored_text()}
        return self._write(setup.assign_attrs(attrs), self.setup_path(point.index), "set-up file",
                           "the set-ups and batches written before are kept")

    # batches --------------------------------------------------------------
    def batch_path(self, batch: Batch) -> Path:
        """Where a batch's results go."""
        return self.batch_dir / f"{batch.key}.nc"

    def write_batch(self, batch: Batch, result: xr.Dataset) -> Path:
        """Write one finished batch atomically.

        Raises
        ------
        ResultsWriteError
            The file could not be written (netCDF-C raises RuntimeError
            ``NetCDF: HDF error`` on a full disk, the system an OSError);
            nothing of it is left, and the batches written before are kept.
        """
        return self._write(result, self.batch_path(batch), "batch file",
                           f"the batches finished before are kept in {self.batch_dir}")

    def _write(self, ds: xr.Dataset, path: Path, what: str, kept: str) -> Path:
        """Write ``ds`` to ``path`` atomically with the attributes of :func:`~wingwatch.provenance.file_attrs` (of
        :attr:`history`; a ``wingwatch_version`` of ``ds``'s, a batch's worker's, is kept); ResultsWriteError
        naming ``what`` it is and what is ``kept``."""
        try:
            return write_results(ds.assign_attrs({**file_attrs(self.history), **ds.attrs}), path)
        except (OSError, RuntimeError) as exc:
            raise ResultsWriteError(f"cannot write {what} {path} ({failure_reason(exc, with_file=False)}): the "
                                    f"disk is full or HDF5 failed; {kept}", path) from None

    def batch_files(self) -> list[tuple[int, range, Path]]:
        """(point, runs, path) of every finished batch, from the file names.

        Raises :class:`~wingwatch.errors.SimulationError` naming two files
        that hold the same run of a point (even identical ones: which to keep
        is the user's call).
        """
        out = []
        for path in sorted(self.batch_dir.glob("*.nc")) if self.batch_dir.exists() else []:
            match = _BATCH_NAME.match(path.name)
            if match:
                point, first, last = (int(g) for g in match.groups())
                out.append((point, range(first, last + 1), path))
        reaching: dict[int, tuple[range, Path]] = {}  # per point, the file reaching the highest run so far
        for point, runs, path in sorted(out, key=lambda entry: (entry[0], entry[1].start)):
            if point in reaching and runs.start < reaching[point][0].stop:
                raise SimulationError(f"{reaching[point][1].name} and {path.name} in {self.batch_dir} both hold run "
                                      f"{runs.start} of sweep point {point}; each run must be stored once: move one "
                                      "of the files elsewhere")
            if point not in reaching or runs.stop > reaching[point][0].stop:
                reaching[point] = (runs, path)
        return out

    def finished(self) -> dict[int, set[int]]:
        """Point index -> run indices with a result (successful or failed), unreadable files left out."""
        done: dict[int, set[int]] = {}
        for point, runs, path in self.batch_files():
            if path not in self.unreadable:
                done.setdefault(point, set()).update(runs)
        return done

    def runs_saved(self) -> tuple[int, int]:
        """(the campaign's runs that have a batch file, the campaign's runs) as the manifest and the batch files'
        names say: what an interrupted campaign kept.

        Raises
        ------
        ScenarioError
            The directory holds no campaign (or a damaged manifest).
        """
        manifest = self.manifest()
        wanted = set(manifest["runs"])
        saved = sum(len(runs & wanted) for point, runs in self.finished().items() if point < len(manifest["points"]))
        return saved, len(manifest["points"]) * len(wanted)

    def stored_warnings(self) -> list[tuple[int, Path, list[tuple[str, str, int]]]]:
        """(sweep point, batch file, the (category, message, count) of the warnings it records) per batch file.

        The records are :func:`~wingwatch.campaign.batch.batch_warnings`'.

        Every finished batch, unreadable files left out (about 3 ms a file:
        only the warning variables are read).

        Raises
        ------
        SimulationError
            A batch file that cannot be read, naming it.
        """
        out = []
        for point, _, path in self.batch_files():
            if path in self.unreadable:
                continue
            out.append((point, path, _read_batch(path, batch_warnings)))
        return out


class StoredWarning(NamedTuple):
    """A warning a stored batch recorded: the batch's sweep point and file, the warning's class name, message, count."""

    point: int
    batch: Path
    category: str
    message: str
    count: int


def campaign_warnings(directory: str | Path) -> list[StoredWarning]:
    """The warnings raised while a campaign's stored batches were computed, one row per batch and distinct warning.

    A batch records each distinct warning (class name and message) with the
    times it was raised while it was computed (on the worker, which shows
    none); these rows are kept out of :func:`load_campaign_results`, whose
    variables are per run. ``pandas.DataFrame(campaign_warnings(DIR))`` makes
    a table of them; :func:`~wingwatch.campaign.execute.distinct_warnings`
    gathers them over batches, as :class:`~wingwatch.campaign.execute.CampaignReport` does.

    Parameters
    ----------
    directory : path
        A campaign's output directory.

    Raises
    ------
    ScenarioError
        The directory holds no campaign (or a damaged manifest).
    SimulationError
        A batch file that cannot be read, naming it.
    """
    store = CampaignStore(directory)
    store.manifest()
    return [StoredWarning(point, path, category, message, count)
            for point, path, records in store.stored_warnings() for category, message, count in records]


def load_campaign_results(directory: str | Path, trajectories: bool = False) -> xr.Dataset:
    """All finished runs of a campaign as one Dataset with dimensions (point, run, ...).

    Parameters
    ----------
    directory : path
        A campaign's output directory.
    trajectories : bool
        Also load the trajectories a campaign with ``[trajectories] keep =
        true`` stored: the ``traj_*`` variables on ``traj_time`` (s). Off by
        default, as they can be large; without it they are left out even
        where stored.

    Returns
    -------
    xarray.Dataset
        ``status`` (point, run): 0 ok, 1 failed, 2 not run yet; ``error_type``
        and ``error_message``; the kept metrics (point, run, agent, fault) and
        disturbance ratios (point, run), NaN where a run failed or is missing.
        Coordinates on ``point``: ``point_label``, ``has_wind``,
        ``estimates_converge`` (:meth:`CampaignStore.estimates_converge`: 0 at
        a point whose estimation error system is not stable, whose runs
        succeed though their estimates diverge), the point's design results
        ``gamma_d`` and ``certified_gamma``
        (:data:`~wingwatch.campaign.plan.DESIGN_FACTS`, from its set-up) and
        one per swept parameter. ``agent`` (and ``fault``) is the union of the points'
        labels in their order (:func:`merged_order`): for sweep points of 4
        and 12 UAVs L, F1, ..., F11, NaN where a point has no such agent.
        No encoding of the batch files is kept (their string widths are one
        file's). Attributes: ``campaign``, ``description``,
        ``wingwatch_version`` (the version that began the campaign),
        ``batch_wingwatch_versions`` (those that computed the stored batches,
        comma-separated: more than one after resuming with another version),
        ``run_indices`` (the campaign's runs, ``0-99``: run r of a point
        draws from the random streams (its seed, r)) and, as the manifest
        keeps them, ``campaign_file`` (the campaign file's text),
        ``scenario`` (the base scenario's TOML text, with the campaign's
        seed) and ``seed`` (the base seed; a point's own, derived from it
        without common random numbers, is in its batch files): a directory
        written before the manifest kept the last two has neither.
        Each variable keeps the attributes it has in the batch files
        (``units``, ``long_name``) where every point's agree (a metric's
        unit differs between points whose models give their fault channels
        different units); those of a batch (its point, fingerprint,
        version) are left out. The warnings the batches recorded are left
        out too (:func:`campaign_warnings`), and so are the points' set-ups
        (:func:`load_point_setup`).
    """
    store = CampaignStore(directory)
    manifest = store.manifest()
    runs = np.asarray(manifest["runs"], dtype=np.int64)
    points = manifest["points"]
    per_point: dict[int, list[xr.Dataset]] = {}
    versions = set()
    for point, names, path in store.batch_files():
        if point >= len(points):
            raise SimulationError(f"{path} belongs to point {point}, but the manifest has {len(points)} points")
        ds = _read_batch(path, lambda opened: opened.load())
        held = ds["run"].values.tolist() if "run" in ds.coords else []
        if held != list(names) or int(ds.attrs.get("point", point)) != point:
            raise SimulationError(f"{path} holds {_runs_phrase(held)} of sweep point {ds.attrs.get('point', point)},"
                                  f" not those its name says ({_runs_phrase(names)} of point {point}): a file "
                                  "renamed or copied by hand? Move it elsewhere")
        if ds.attrs.get("fingerprint") != points[point]["fingerprint"]:
            raise SimulationError(f"{path} was written for a different campaign (fingerprint mismatch)")
        versions.add(str(ds.attrs.get("wingwatch_version", "unrecorded")))
        ds = ds.drop_dims("warning", errors="ignore")  # per batch, not per run: campaign_warnings
        if not trajectories:
            ds = ds.drop_vars([v for v in ds.data_vars if v.startswith("traj_")] +
                              [c for c in ds.coords if c == "traj_time"], errors="ignore")
            used = {dim for var in ds.data_vars.values() for dim in var.dims}
            ds = ds.drop_vars([c for c in ds.coords if not set(ds[c].dims) <= used])
        per_point.setdefault(point, []).append(ds)
    blocks = [_point_block(per_point.get(k, []), runs) for k in range(len(points))]
    combined = xr.concat(blocks, dim="point", join="outer", data_vars="all", coords="minimal", compat="override",
                         combine_attrs=_shared_attrs,
                         fill_value={"status": STATUS_MISSING, "error_type": "", "error_message": ""})
    combined = combined.reindex(_labels_in_point_order(blocks, combined))  # the outer join sorts labels as text
    # the encodings read from one batch file do not hold for the union: its string width (<U2 for L .. F3)
    # wrote F10 and F11 as F1 to summary.nc, and error messages cut to one character to a file of the results
    combined = combined.drop_encoding()
    combined.attrs = {"campaign": manifest["name"], "description": manifest["description"],
                      "wingwatch_version": manifest["wingwatch_version"],
                      "batch_wingwatch_versions": ", ".join(sorted(versions)), "run_indices": _runs_text(runs),
                      **{key: manifest[key] for key in MANIFEST_PROVENANCE if key in manifest}}
    facts = store.setup_facts(len(points))
    converge = ("point", facts.pop("estimates_converge"), CONVERGENCE_ATTRS)
    design = {name: ("point", values, DESIGN_FACTS[name]) for name, values in facts.items()}
    return combined.assign_coords({**_point_coords(manifest), "estimates_converge": converge, **design})


def load_point_setup(directory: str | Path, point: int) -> xr.Dataset:
    """The set-up that sweep point ``point`` of a campaign was run with: its model, gains and starting graph.

    The variables of :func:`wingwatch.provenance.setup_variables` (``A`` ..
    ``F``, ``K1`` .. ``K4``, ``rho1``, ``rho2``, ``mu``, the graph's edge
    list and pinning gains) on the coordinates naming the point's agents and
    channels, with the channels' units; ``model_from_results``,
    ``gains_from_results`` and ``topology_from_results`` of
    :mod:`wingwatch.provenance` rebuild the objects from it. Gains designed
    by the LMI (``gains = "design"``) are those the campaign's first session
    designed in the process that ran it, to the bit. Attributes:
    ``point``, ``point_label``, ``fingerprint``, ``seed`` and ``scenario``
    (the point's scenario as TOML text) and those of
    :func:`~wingwatch.provenance.file_attrs` (the version that built it,
    when and by which command).

    Parameters
    ----------
    directory : path
        A campaign's output directory.
    point : int
        Index of the sweep point (the ``point`` coordinate of
        :func:`load_campaign_results`).

    Raises
    ------
    ScenarioError
        The directory holds no campaign, ``point`` is not one of its
        points, or the point has no set-up file (its design is infeasible,
        or the directory was written before campaigns stored set-ups).
    SimulationError
        The set-up file cannot be read.
    """
    store = CampaignStore(directory)
    count = len(store.manifest()["points"])
    if isinstance(point, bool) or not isinstance(point, (int, np.integer)) or not 0 <= point < count:
        raise ScenarioError(f"point must be the index of one of the campaign's {count} sweep points (0 to "
                            f"{count - 1}), got {point!r}")
    path = store.setup_path(int(point))
    if not path.exists():
        raise ScenarioError(f"{path} does not exist: sweep point {point}'s simulation could not be built (an "
                            "infeasible design: its runs' error says why), or the campaign was written before "
                            "wingwatch stored the points' set-ups")
    return _read_file(path, lambda opened: opened.load(), "set-up file")


def _read_batch(path: Path, read: Callable[[xr.Dataset], Any]) -> Any:
    """``read(dataset)`` of the batch file ``path`` opened lazily.

    Raises
    ------
    SimulationError
        The file cannot be read (cut short by a full disk or a bad copy),
        naming it and saying that resuming the campaign runs its runs again.
    """
    return _read_file(path, read, "batch file", "'wingwatch campaign run CAMPAIGN_FILE --out "
                      f"{path.parent.parent} --resume' runs its runs again (and renames the file to "
                      f"{path.name}{UNREADABLE_SUFFIX})")


def _read_file(path: Path, read: Callable[[xr.Dataset], Any], what: str, remedy: str = "") -> Any:
    """``read(dataset)`` of the campaign's netCDF file ``path`` opened lazily.

    Raises
    ------
    SimulationError
        The file cannot be read (cut short by a full disk or a bad copy),
        naming ``what`` it is (``"batch file"``) and the file, then the ``remedy``, if any.
    """
    try:
        with xr.open_dataset(path, engine="netcdf4") as ds:
            return read(ds)
    except (OSError, ValueError, RuntimeError) as exc:
        raise SimulationError(f"{what} {path} cannot be read ({type(exc).__name__}: {exc}; cut short by a full "
                              f"disk or a bad copy?){': ' + remedy if remedy else ''}") from None


def _shared_attrs(attrs: list[dict], context=None) -> dict:
    """The attributes that each of ``attrs`` (of one variable, per sweep point) holds with the same value.

    A variable has one ``units`` for all its values: a fault metric's
    differs between points whose models give their fault channels different
    units (or one and none), and is then left out, with the ``comment``
    that only some points have. (``context``: xarray's, unused.)
    """
    first, *others = attrs
    return {key: value for key, value in first.items()
            if all(key in other and np.array_equal(other[key], value) for other in others)}


def _runs_text(runs) -> str:
    """Run indices as text: ``"0-4"`` for consecutive ones, ``"2"`` for one (not ``"2-2"``), else listed."""
    runs = list(runs)
    consecutive = len(runs) > 1 and runs == list(range(runs[0], runs[-1] + 1))
    return "none" if not runs else f"{runs[0]}-{runs[-1]}" if consecutive else ", ".join(map(str, runs))


def _runs_phrase(runs) -> str:
    """Run indices with their noun: ``"runs 0-4"``, ``"run 2"``, ``"runs 1, 3"`` (:func:`_runs_text`)."""
    runs = list(runs)
    return f"{'run' if len(runs) == 1 else 'runs'} {_runs_text(runs)}"


def _point_block(batches: list[xr.Dataset], runs: np.ndarray) -> xr.Dataset:
    """One point's runs, reindexed onto the campaign's run indices (missing runs filled)."""
    if not batches:
        return xr.Dataset({"status": ("run", np.full(runs.size, STATUS_MISSING, dtype=np.int8),
                                      OUTCOME_ATTRS["status"]),
                           **{name: ("run", np.array([""] * runs.size, dtype=object), OUTCOME_ATTRS[name])
                              for name in ("error_type", "error_message")}},
                          coords={"run": runs})
    ds = xr.concat(batches, dim="run", join="outer", data_vars="minimal", coords="minimal", compat="override",
                   combine_attrs="drop_conflicts")  # keeps each variable's units and long_name
    ds = ds.sortby("run").sel(run=np.intersect1d(ds["run"].values, runs))
    return ds.reindex(run=runs, fill_value={"status": STATUS_MISSING, "error_type": "", "error_message": ""})


def _labels_in_point_order(blocks: list[xr.Dataset], combined: xr.Dataset) -> dict[str, list]:
    """Per dimension of text labels of ``combined`` (``agent``, ``fault``, the channels of kept trajectories),
    its labels in the order the points' ``blocks`` give them (:func:`merged_order`).

    ``xr.concat`` with an outer join sorts the union of the points' labels as
    text: the agents of formations of 4 and 12 UAVs came as F1, F10, F11,
    F2, ..., F9, L.
    """
    dims = [dim for dim in combined.dims if dim in combined.indexes and combined.indexes[dim].dtype.kind in "OSU"]
    return {dim: merged_order(block[dim].values.tolist() for block in blocks if dim in block.dims) for dim in dims}


def merged_order(orders: Iterable[list]) -> list:
    """The labels of all the lists ``orders``, each once, in their lists' order: a label the lists before did
    not hold comes right after the label before it in its own list (first if it is its list's first).

    Sweep points of 4 and 12 UAVs give the leader, then the followers by
    number; ``metrics.agents`` in an order of the user's (the same at every
    point) stays in it.

    Parameters
    ----------
    orders : iterable of list
        The labels of each sweep point (of a dimension such as ``agent``), in its order.

    >>> merged_order([["L", "F1", "F3"], ["L", "F1", "F2", "F3", "F4"]])
    ['L', 'F1', 'F2', 'F3', 'F4']
    """
    merged: list = []
    for labels in orders:
        for k, label in enumerate(labels):
            if label not in merged:
                merged.insert(merged.index(labels[k - 1]) + 1 if k else 0, label)
    return merged


def _point_coords(manifest: dict) -> dict:
    points = manifest["points"]
    coords = {"point": ("point", np.arange(len(points))),
              "point_label": ("point", np.array([p["label"] for p in points], dtype=object),
                              {"long_name": "label of the sweep point (its swept values)"}),
              "has_wind": ("point", np.array([p["has_wind"] for p in points]),
                           {"long_name": "the sweep point's scenario has wind"})}
    for parameter in manifest["parameters"]:
        values = [p["values"][parameter["name"]] for p in points]
        array, attrs = _coordinate(values, parameter["path"])
        if "random" in parameter:  # manifests written by earlier code do not say; figures guess
            attrs["sweep"] = "random" if parameter["random"] else "grid"
        coords[parameter["name"]] = ("point", array, attrs)
    return coords


def _coordinate(values: list, path: str) -> tuple[np.ndarray, dict]:
    """A swept parameter's values as a point coordinate, and its attributes (``path``, ``encoding``, the unit).

    Numbers as numbers and text as text (``encoding = "text"``), so that
    ``results.where(results.graph == "star")`` selects; anything else (a
    matrix, a mix of types, null) as JSON text (``encoding = "json"``),
    which netCDF can hold. The field's unit, that of the figures' axis, is
    ``units`` where CF reads it, otherwise a ``comment``
    (:func:`~wingwatch.campaign.metric_labels.sweep_attrs`); a text's, a
    comment (``units`` is of numbers).
    """
    described = {"long_name": f"swept scenario field {path}", "path": path}
    if all(isinstance(v, (int, float)) for v in values):
        return np.array(values), {**described, **sweep_attrs(path)}
    unit = {"comment": f"in {text}"} if (text := sweep_axis(path, path).unit) else {}
    if all(isinstance(v, str) for v in values):
        return np.array(values, dtype=object), {**described, "encoding": "text", **unit}
    return (np.array([json.dumps(v) for v in values], dtype=object),
            {**described, "long_name": f"swept scenario field {path}, as JSON text", "encoding": "json", **unit})
