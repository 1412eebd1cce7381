"""Reading and writing results files (netCDF4/HDF5 via the netCDF-C library).

The netCDF4 engine (netCDF-C) is used rather than h5netcdf (h5py): the files
are the same format, but a campaign's small batch files write and read about
seven times faster through it (15 ms against 100 ms for a 50-run batch), and
the campaign client writes every batch.

Files written here open in Python (``xarray.open_dataset(path)``), MATLAB
(``ncread(path, 'f_hat')``; note MATLAB reverses the dimension order) and any
netCDF4 or HDF5 tool. Writes go to a temporary file first and are renamed
into place, so an interrupted write never leaves a truncated file behind.

Every file follows the CF conventions (global attribute ``Conventions`` =
:data:`CONVENTIONS`), which :func:`write_results` sees to for all of them:
the shared coordinates get their ``long_name``, ``units`` and ``comment``
(:data:`COORDINATE_ATTRS`; the times are elapsed seconds, no CF time
coordinate: :data:`ELAPSED_TIMES`) and no ``_FillValue``; text is stored as
fixed-length char arrays (NC_CHAR, UTF-8, on a dimension ``<name>_strlen``
as long as the longest value's bytes), not as variable-length NC_STRING, which the ``ncread`` of older
MATLAB releases cannot read; ``flag_values`` are arrays of their variable's
type; a boolean variable is stored as int8 0/1 with ``flag_values`` [0, 1]
and ``flag_meanings`` "false true" (and xarray's ``dtype = "bool"``, so
that xarray reads it back as bool). docs/campaigns.md ("Reading the files
elsewhere") shows how to read them in MATLAB.
"""

from __future__ import annotations

import ast
import contextlib
import os
from collections.abc import Collection, Iterator
from pathlib import Path

import dask
import numpy as np
import xarray as xr

from wingwatch.errors import SimulationError, require_variables
from wingwatch.interrupts import held_interrupt
from wingwatch.events import FORMATION_AGENT, FORMATION_EVENT_KINDS

#: The dimension of the whole formation's per-UAV variables in results recording some UAVs
#: (``[simulation] record_agents``); the simulator names it from here.
FORMATION_AGENT_DIM = "formation_agent"

__all__ = ["write_results", "completed_file", "write_completed_text", "partial_file", "load_results", "open_results",
           "fault_onsets", "agent_fault_onsets", "window_ends", "recorded_agents_view", "formation_view",
           "require_dataset", "CONVENTIONS", "COORDINATE_ATTRS", "ELAPSED_TIMES", "BOOLEAN_FLAGS"]

#: The conventions the files follow: their global attribute ``Conventions``.
CONVENTIONS = "CF-1.10"

_SINCE_START = "since the start of the run"
#: The coordinates of elapsed time since the start of the run (s), as plain numbers: units "s", and neither
#: ``axis = "T"`` nor ``standard_name = "time"``, which make a CF time coordinate, whose units must be
#: "<unit> since <epoch>" (CF-1.10 section 4.4) and which xarray decodes to dates; a run has no date.
#: :func:`write_results` drops the ``axis`` "T" that files of earlier versions gave them.
ELAPSED_TIMES = ("time", "health_time", "traj_time")
#: The CF attributes of the coordinates the files share, by name; :func:`write_results` gives a coordinate those
#: of its name it lacks. The comments give each time coordinate's instants (docs/campaigns.md, "Conventions of
#: the files"): a 40 s run's records are at 0, 0.1, ..., 39.9 s, its health evaluations at 0.1, ..., 40 s.
COORDINATE_ATTRS = {
    "time": {"long_name": f"elapsed time of the record {_SINCE_START}", "units": "s",
             "comment": "records every record_dt s from 0 to before the end of the run (0 to 39.9 s of a 40 s run "
                        "at 0.1 s): a record at t holds the state at t and the inputs held over [t, t + dt)"},
    "health_time": {"long_name": f"elapsed time of the health monitor's evaluation {_SINCE_START}", "units": "s",
                    "comment": "an evaluation every health period from one period to the end of the run (0.1 to "
                               "40 s of a 40 s run at 0.1 s): the evaluation at t judges the estimates up to t"},
    "traj_time": {"long_name": f"elapsed time of the kept trajectory sample {_SINCE_START}", "units": "s",
                  "comment": "every trajectories.every s of the records' times (time), from 0"},
    "run": {"long_name": "run index (the run draws its random streams from the seed and this index)", "units": "1"},
    "agent": {"long_name": "UAV label (L the leader, F1, F2, ... the followers)"},
    FORMATION_AGENT_DIM: {"long_name": "UAV label of every UAV of the formation, where the trajectories (agent) "
                                       "are of some of them ([simulation] record_agents)"},
    "state": {"long_name": "state channel of the agent model x (eq. 3)"},
    "input": {"long_name": "control input channel u (eq. 3)"},
    "fault": {"long_name": "fault channel f (eq. 3)"},
    "disturbance": {"long_name": "disturbance channel d (eq. 3)"},
    "output": {"long_name": "measured output channel y (eq. 3)"},
    "point": {"long_name": "index of the campaign's sweep point", "units": "1"},
    "statistic": {"long_name": "statistic over the runs of the sweep point (n: count of finite values)"},
}

#: The CF flag attributes of a boolean variable, stored as int8 0/1.
BOOLEAN_FLAGS = {"flag_values": np.array([0, 1], dtype=np.int8), "flag_meanings": "false true"}


def _netcdf_safe_attrs(attrs: dict) -> dict:
    """Attributes netCDF can store: booleans as 0/1, numeric 1-D arrays kept (CF ``flag_values``), others as text."""
    safe = {}
    for key, value in attrs.items():
        if isinstance(value, (bool, np.bool_)):
            safe[key] = int(value)
        elif isinstance(value, (str, int, float, np.integer, np.floating)):
            safe[key] = value
        elif isinstance(value, np.ndarray) and value.ndim == 1 and value.dtype.kind in "iuf":
            safe[key] = value
        elif value is None:
            continue
        else:
            safe[key] = str(value)
    return safe


def require_dataset(ds, name: str) -> None:
    """Raise :class:`~wingwatch.errors.SimulationError` unless ``ds`` is an xarray Dataset (of results), naming
    ``name`` (what was given it: ``"ds"``, ``"fault_estimation_metrics: ds"``) and the type it is instead.

    >>> require_dataset({}, "fault_estimation_metrics: ds")
    Traceback (most recent call last):
    ...
    wingwatch.errors.SimulationError: fault_estimation_metrics: ds must be an xarray.Dataset of results, got dict
    """
    if not isinstance(ds, xr.Dataset):
        hint = " (convert it with .to_dataset(name=...))" if isinstance(ds, xr.DataArray) else ""
        raise SimulationError(f"{name} must be an xarray.Dataset of results, got {type(ds).__name__}{hint}")


def _check_path(path, name: str = "path") -> Path:
    if isinstance(path, (str, os.PathLike)) and str(path):
        return Path(path)
    raise SimulationError(f"{name} must be a file name (str or pathlib.Path), got {type(path).__name__} {path!r}")


def _cf_dataset(ds: xr.Dataset) -> tuple[xr.Dataset, dict[str, dict]]:
    """A copy of ``ds`` as the files store it (CF, see the module's docstring) and the encoding of every variable.

    The encoding is set afresh for every variable, whatever ``ds`` read
    from a file holds (a char dimension's width, chunks), so that a file's
    layout depends on its values alone.
    """
    out = ds.copy()
    out.attrs = {"Conventions": CONVENTIONS, **_netcdf_safe_attrs(ds.attrs)}
    encoding = {}
    for name, variable in out.variables.items():
        attrs = {**COORDINATE_ATTRS.get(name, {}), **variable.attrs} if name in out.coords else dict(variable.attrs)
        if name in ELAPSED_TIMES and attrs.get("axis") == "T":
            del attrs["axis"]  # an earlier version's: no CF time coordinate (ELAPSED_TIMES)
        if variable.dtype == bool:
            attrs = {**attrs, **BOOLEAN_FLAGS}
        flags = attrs.pop("flag_values", None)
        variable.attrs = _netcdf_safe_attrs(attrs)
        if flags is not None:
            variable.attrs["flag_values"] = _flag_values(name, flags, np.int8 if variable.dtype == bool
                                                         else variable.dtype)
        encoding[name] = _text_encoding(name, variable) if variable.dtype.kind in "OUS" else {}
        if name in out.coords:
            encoding[name]["_FillValue"] = None  # CF: coordinates have no missing values
    return out, encoding


def _flag_values(name: str, flags, dtype: np.dtype) -> np.ndarray:
    """CF's ``flag_values`` of variable ``name``, of type ``dtype``: an array of that type (earlier versions
    stored a list as its text, ``'[0, 1, 2, 3]'``, read back here), refused (ValueError) where a value is no
    integer or does not fit the type."""
    if isinstance(flags, str):
        try:
            flags = ast.literal_eval(flags)
        except (ValueError, SyntaxError):
            raise ValueError(f"variable {name}: flag_values {flags!r} is no list of integers") from None
    values = np.asarray(flags).ravel()
    if values.dtype.kind not in "iub" or not np.issubdtype(dtype, np.integer):
        raise ValueError(f"variable {name}: flag_values {flags!r} must be integers, and the variable of integer "
                         f"type (it is {dtype})")
    cast = values.astype(dtype)
    if not np.array_equal(cast, values):
        raise ValueError(f"variable {name}: flag_values {flags!r} do not fit its type {dtype}")
    return cast


def _text_encoding(name: str, variable: xr.Variable) -> dict:
    """The encoding writing text variable ``name`` as a fixed-length char array (NC_CHAR, UTF-8) on a dimension
    ``<name>_strlen`` (so that files of the same kind have the same dimensions, whatever their texts' lengths),
    as long as its longest value's bytes (at least 1); ValueError naming it where a value is not text.

    An empty object array (no edges, no events) is given a text type, which xarray would otherwise take for
    numbers.
    """
    values = variable.values.ravel().tolist()
    if variable.dtype.kind == "O" and not all(isinstance(value, str) for value in values):
        kinds = sorted({type(value).__name__ for value in values if not isinstance(value, str)})
        raise ValueError(f"variable {name} holds values that are not text ({', '.join(kinds)}) among its text: "
                         "netCDF has no type for such mixed values")
    if variable.size == 0 and variable.dtype.kind == "O":
        variable.data = variable.values.astype(str)
    return {"dtype": "S1", "char_dim_name": f"{name}_strlen"}


def write_results(ds: xr.Dataset, path: str | Path) -> Path:
    """Write ``ds`` to ``path`` as netCDF4 following CF (module docstring), atomically; a failed write leaves no
    partial file behind.

    A Ctrl-C (SIGINT, in the main thread) while the file is written is held
    until it is complete, then raises KeyboardInterrupt: one inside
    xarray's write left its file lock taken and the process waiting for it
    for ever (:mod:`wingwatch.interrupts`).

    Parameters
    ----------
    ds : xarray.Dataset
        What to store; its attributes as netCDF holds them (booleans 0/1,
        ``None`` left out, lists and other values as text, ``flag_values``
        as an array of their variable's type), its coordinates with the
        attributes of :data:`COORDINATE_ATTRS` they lack.
    path : str or Path
        The file; its directory is created if need be.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    SimulationError
        ``ds`` is no Dataset, or ``path`` no file name (a directory).
    ValueError
        A variable netCDF cannot store (text mixed with other values, ``flag_values`` that are not integers of
        its type), naming it.
    KeyboardInterrupt
        A Ctrl-C came while the file was written; ``path`` is complete.
    """
    require_dataset(ds, "ds")
    path = _check_path(path)
    if path.is_dir():
        raise SimulationError(f"results path {path} is a directory; give a file name, e.g. {path / 'results.nc'}")
    path.parent.mkdir(parents=True, exist_ok=True)
    out, encoding = _cf_dataset(ds)
    # With a dask.distributed Client active (a campaign's client writes every batch), xarray
    # guards the write with a cluster-wide lock: a scheduler round trip per variable, which
    # cost the client more CPU than the write itself. The data are in memory; a local lock does.
    # a Ctrl-C inside xarray's write would leave its file lock taken and its clean-up waiting for it for ever: held
    # until the file is complete and renamed (every press: a second one would do the same)
    with held_interrupt(), completed_file(path) as tmp, dask.config.set(scheduler="synchronous"):
        out.to_netcdf(tmp, engine="netcdf4", encoding=encoding)
    return path


def partial_file(path: str | Path) -> Path:
    """Where :func:`completed_file` has ``path`` written before renaming it to ``path``: ``.NAME.partial`` beside it.

    >>> partial_file("figures/fig01_faults.pdf").as_posix()
    'figures/.fig01_faults.pdf.partial'
    """
    path = Path(path)
    return path.with_name(f".{path.name}.partial")


@contextlib.contextmanager
def completed_file(path: str | Path, partial: str | Path | None = None) -> Iterator[Path]:
    """The :func:`partial_file` to write ``path`` to (or ``partial``, beside it); renamed to ``path``
    (``os.replace``) when the block ends without an error, removed when the block or the rename raises (a
    Ctrl-C, a full disk).

    So that a file of the project's (results, a figure, a campaign's
    manifest or summary) exists under its name only when complete, whenever
    its writing stops; a process killed meanwhile leaves the partial file,
    which a caller may remove. A file that several processes may write at
    once (a compiled kernel's source, :mod:`wingwatch.kernels`) needs a
    ``partial`` of each process's own: through a shared one, a process could
    rename into place a file that another is still writing.
    """
    partial = partial_file(path) if partial is None else Path(partial)
    try:
        yield partial
        os.replace(partial, path)
    except BaseException:  # the rename's failure too: no partial file is left
        partial.unlink(missing_ok=True)
        raise


def write_completed_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` through :func:`completed_file`; returns ``path``.

    For the project's text files (metrics.json, comparison.md, a design
    file, a figure's caption, a campaign's manifest): a Ctrl-C or a full disk
    mid-write leaves no truncated file, and an older complete file stays
    until the new one is whole.
    """
    with completed_file(path) as partial:
        partial.write_text(text, encoding="utf-8")
    return Path(path)


def load_results(path: str | Path, required: Collection[str] = ()) -> xr.Dataset:
    """Open a results file written by :func:`write_results` (loaded into memory).

    Parameters
    ----------
    path : str or Path
    required : collection of str, optional
        Variables the caller needs, e.g. ``wingwatch.metrics.REQUIRED_VARIABLES``
        (``f``, ``f_hat``, ``fault_onset``) for fault-estimation metrics. By
        default none: results recorded with ``variables=[...]`` hold only
        some trajectories.

    Returns
    -------
    xarray.Dataset
        The file's contents; in files of earlier versions, the formation-wide
        events filed under the leader are filed under
        :data:`~wingwatch.supervision.FORMATION_AGENT`, and a ``fault_onset``
        per agent (the earliest of its channels) is given to every fault
        channel of the agent (:func:`fault_onsets`).

    Raises
    ------
    SimulationError
        The file does not exist, is not netCDF, or lacks a ``required``
        variable; the message names the file and what is missing.
    """
    with open_results(path, required) as ds:
        return ds.load()


def open_results(path: str | Path, required: Collection[str] = ()) -> xr.Dataset:
    """Open a results file as :func:`load_results` does, but lazily: values are read from the file when used.

    A selection (``ds.isel(run=0).sel(agent=["L", "F1"])``) reads only
    what it selects, and the dataset pickles as the file's name and what to
    read, not as its values (the figure processes of
    :func:`wingwatch.plots.write_figures` read what they draw). Close it
    when done: ``with open_results(path) as ds: ...``; selections of it
    read from the file until then.
    """
    path = _check_path(path)
    if isinstance(required, str) or not all(isinstance(name, str) for name in required):
        raise SimulationError(f"required must be a collection of variable names, got {required!r}")
    if not path.exists():
        raise SimulationError(f"results file {path} does not exist")
    try:
        stored = xr.open_dataset(path, engine="netcdf4")
    except (OSError, ValueError) as exc:
        raise SimulationError(f"cannot read results file {path}: it is not a netCDF file of results ({exc}); "
                              "wingwatch run writes one as results.nc") from None
    missing = [name for name in required if name not in stored.variables]
    if missing:
        stored.close()
        raise SimulationError(f"results file {path} lacks variable(s) {', '.join(missing)} "
                              f"(it holds {', '.join(map(str, stored.data_vars)) or 'no variables'})")
    ds = _formation_events(stored)
    if "fault_onset" in ds.variables and "fault" in ds.dims and FORMATION_AGENT_DIM not in ds.dims:
        ds = ds.assign(fault_onset=fault_onsets(ds))  # older files' onset per agent (a new file's is per channel)
    if ds is not stored:  # a mended copy closes the file it reads from
        ds.set_close(stored.close)
    return ds


def fault_onsets(ds: xr.Dataset) -> xr.DataArray:
    """The ``fault_onset`` of results ``ds`` per agent and fault channel, dims (agent, fault) (s; inf: none): of
    the UAVs whose trajectories ``ds`` holds (:func:`recorded_agents_view`).

    Results written before onsets were per channel hold one per agent, the
    earliest of its channels; it is given to each of them (as those versions
    scored every channel from it).

    Raises
    ------
    SimulationError
        ``ds`` holds no ``fault_onset``, or one per agent without a ``fault``
        dimension to give it to.
    """
    require_variables(ds.variables, ("fault_onset",), "fault_onsets")
    onset = recorded_agents_view(ds)["fault_onset"]
    if "fault" in onset.dims:
        return onset.transpose(..., "agent", "fault")
    if "fault" not in ds.dims:
        raise SimulationError(f"results hold fault_onset over {onset.dims} and no fault dimension to give it to; "
                              "fault_onset is over (agent, fault)")
    return onset.expand_dims(fault=ds["fault"]).transpose(..., "agent", "fault")


def agent_fault_onsets(ds: xr.Dataset) -> xr.DataArray:
    """Each agent's earliest fault onset over its channels in results ``ds``, dims (agent,) (s; inf: none).

    For what is per UAV (its line in a flight figure, an event's report); a
    ``fault_onset`` per agent of older results is already that.
    """
    onset = ds["fault_onset"]
    return onset.min("fault") if "fault" in onset.dims else onset


def _formation_events(ds: xr.Dataset) -> xr.Dataset:
    """``ds`` with its formation-wide events filed under :data:`~wingwatch.supervision.FORMATION_AGENT`.

    Earlier versions filed the gain checks and redesigns
    (:data:`~wingwatch.supervision.FORMATION_EVENT_KINDS`) under the leader
    (``event_agent`` = its label); read back, their files hold the same
    representation as new ones, so that no reader mistakes them for the
    leader's events. Files written since (their ``event_agent`` describes
    the formation's label) are left as they are.
    """
    if "event_agent" not in ds.variables or "event_kind" not in ds.variables:
        return ds
    if FORMATION_AGENT in ds["event_agent"].attrs.get("long_name", ""):  # written with the formation's agent
        return ds  # as recorded: a user's supervisor may file its own "redesign" under a UAV
    agents = ds["event_agent"].values.astype(str)
    formation = np.isin(ds["event_kind"].values.astype(str), list(FORMATION_EVENT_KINDS))
    if not np.any(formation & (agents != FORMATION_AGENT)):
        return ds
    return ds.assign(event_agent=ds["event_agent"].copy(data=np.where(formation, FORMATION_AGENT, agents)))


def recorded_agents_view(ds: xr.Dataset) -> xr.Dataset:
    """Results ``ds`` of a run whose ``record_agents`` left UAVs out, laid out as a run recording only those: the
    per-UAV variables of the whole formation (along ``formation_agent``: ``fault_onset``, ``departure_time``,
    ``pinning``, the health monitor's outputs) taken at the recorded UAVs, along ``agent`` with the trajectories.

    What the fault metrics and the figures read. Results of every UAV are
    returned as they are; a lazily opened file stays lazy (labels are
    selected, nothing is read).
    """
    if FORMATION_AGENT_DIM not in ds.dims:
        return ds
    names = [name for name in ds.data_vars if FORMATION_AGENT_DIM in ds[name].dims]
    picked = ds[names].sel({FORMATION_AGENT_DIM: ds["agent"].values}).drop_vars(FORMATION_AGENT_DIM)
    picked = picked.rename_dims({FORMATION_AGENT_DIM: "agent"})
    return ds.drop_dims(FORMATION_AGENT_DIM).assign({name: picked[name].variable for name in names})


def formation_view(ds: xr.Dataset) -> xr.Dataset:
    """Results ``ds`` without the trajectories of a run whose ``record_agents`` left UAVs out, the whole
    formation's per-UAV variables along ``agent`` (as every run lays them out): what the detection metrics and the
    graph (:func:`~wingwatch.provenance.topology_from_results`) read. Results of every UAV are returned as they are.
    """
    if FORMATION_AGENT_DIM not in ds.dims:
        return ds
    return ds.drop_dims("agent").rename({FORMATION_AGENT_DIM: "agent"})


def window_ends(ds: xr.Dataset) -> np.ndarray | None:
    """Where each agent's error window ends in results ``ds``: its ``departure_time`` (s, inf: never left),
    (N,) for one run or (R, N) for a batch, of the UAVs whose trajectories ``ds`` holds; None for results without
    departures recorded."""
    if "departure_time" not in ds:
        return None
    ds = recorded_agents_view(ds)  # of the UAVs whose trajectories ds holds ([simulation] record_agents)
    return ds["departure_time"].transpose(*(("run",) if "run" in ds["departure_time"].dims else ()), "agent").values
