"""The set-up a results file carries: the model, the estimator's gains and the starting graph.

:meth:`wingwatch.simulate.Simulation.run` adds these variables to its
results, so that a run can be interpreted and rebuilt from its file alone
(designed gains differ between machines in their last digits, and a
scenario's text names ``gains = "design"``, not the gains):

=================== ===================== =====================================================
variable            dims                  meaning
=================== ===================== =====================================================
``A``               (state, state_from)   x' = A x + B u + F f + E d (eq. 3); A[i, j] multiplies
                                          state j (``state_from``) in the derivative of state i
``B``               (state, input)        control input matrix
``C``               (output, state)       output matrix, y = C x
``E``               (state, disturbance)  disturbance input matrix
``F``               (state, fault)        fault input matrix
``K1``, ``K2``      (state, output)       state-equation gains on zeta1, zeta2 (eq. 9)
``K3``, ``K4``      (fault, output)       intermediate-variable gains on zeta1, zeta2 (eq. 9)
``rho1``, ``rho2``  ()                    weights of zeta1 and zeta2 (eq. 9)
``mu``              ()                    the scalar of S = mu F^T (eq. 13)
``edge_receiver``   (edge)                label of agent i of each nonzero Gamma[i, j] (eq. 5)
``edge_sender``     (edge)                label of agent j, whose information i receives
``edge_weight``     (edge)                Gamma[i, j]; attribute ``directed`` (0 or 1)
``pinning``         (agent)               leader pinning gain g_i (diagonal of G)
=================== ===================== =====================================================

The graph is the one the run starts on (reconfigurations are in the event
table). It is stored as an edge list, one entry per nonzero of the
adjacency Gamma in row order (an undirected link appears twice, once per
direction), not as the dense N x N matrix: that would take 8 N^2 bytes
(800 MB for 10,000 UAVs) where the edges take a few per UAV. The agents
are named by their labels (the ``agent`` coordinate), so that a file whose
agents were selected or reordered cannot rebuild another graph silently.

Every file wingwatch writes (results, a campaign's batch, set-up and summary
files) says which code wrote it, when, and how, in its global attributes
(:func:`file_attrs`): ``wingwatch_version`` (:func:`code_version`: the
version and a digest of the source, which tells two checkouts of the same
version apart), ``date_created`` (ISO 8601, UTC) and ``history`` (the
command or Python call that made it, after the time, as CF's ``history``).
The files that are not netCDF carry the same facts: ``metrics.json`` and a
design file (``wingwatch design --json``) as their object ``provenance``,
``comparison.md`` as a sentence at its end (:func:`provenance_sentence`).
"""

from __future__ import annotations

import functools
import hashlib
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import xarray as xr

import wingwatch
from wingwatch.errors import SimulationError
from wingwatch.estimator import EstimatorGains
from wingwatch.model import CHANNEL_VECTORS, LinearModel
from wingwatch.results import formation_view
from wingwatch.topology import Topology

__all__ = ["code_version", "source_digest", "file_attrs", "provenance_sentence", "FILE_ATTRS", "SETUP_VARIABLES",
           "setup_variables",
           "setup_dataset", "channel_coordinates", "model_from_results",
           "gains_from_results", "topology_from_results", "unit_attrs"]

#: Dims of the model's matrices in the results (:func:`setup_variables`).
MATRIX_DIMS = {"A": ("state", "state_from"), "B": ("state", "input"), "C": ("output", "state"),
               "E": ("state", "disturbance"), "F": ("state", "fault")}

#: Dims of the estimator's gains (its weights rho1, rho2, mu are scalars).
GAIN_DIMS = {"K1": ("state", "output"), "K2": ("state", "output"), "K3": ("fault", "output"),
             "K4": ("fault", "output")}
#: The long_name of each gain and weight.
GAIN_LONG_NAMES = {"K1": "estimator state gain on the centralized output error zeta1 (eq. 9)",
                   "K2": "estimator state gain on the distributed output error zeta2 (eq. 9)",
                   "K3": "intermediate-variable gain on the centralized output error zeta1 (eq. 9)",
                   "K4": "intermediate-variable gain on the distributed output error zeta2 (eq. 9)",
                   "rho1": "weight of the centralized output error zeta1 (eq. 9)",
                   "rho2": "weight of the distributed output error zeta2 (eq. 9)",
                   "mu": "scalar of S = mu F^T (eq. 13)"}
#: The long_name of each matrix of the model.
MATRIX_LONG_NAMES = {"A": "state matrix of the agent model (eq. 3)", "B": "control input matrix (eq. 3)",
                     "C": "output matrix (eq. 3)", "E": "disturbance input matrix (eq. 3)",
                     "F": "fault input matrix (eq. 3)"}
GRAPH_VARIABLES = ("edge_receiver", "edge_sender", "edge_weight", "pinning")

#: The variables of :func:`setup_variables`.
SETUP_VARIABLES = (*MATRIX_DIMS, *GAIN_LONG_NAMES, *GRAPH_VARIABLES)


#: The global attributes of :func:`file_attrs`: which code wrote a file, when, and how.
FILE_ATTRS = ("wingwatch_version", "date_created", "history")


def code_version() -> str:
    """wingwatch's version and a digest of its source files, ``0.1.0+3f2a1b9c0d12``: what a campaign's processes share.

    Two checkouts with the same version number but different code (a
    development tree, a patched install) differ here. Every file wingwatch
    writes records it (:func:`file_attrs`), and
    :func:`~wingwatch.campaign.execute.run_campaign` asks every worker for
    it (``client.run``) before the first batch: a worker that cannot import
    this module cannot run the batches either.
    """
    version = wingwatch.__version__
    return f"{version}{'.' if '+' in version else '+'}{source_digest(Path(wingwatch.__file__).parent)}"


@functools.cache
def source_digest(root: Path) -> str:
    """The first 12 hex digits of the SHA-256 of the ``.py`` files under ``root`` (relative names and contents)."""
    digest = hashlib.sha256()
    try:
        for path in sorted(root.rglob("*.py")):
            digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    except OSError:
        return "unknown"
    return digest.hexdigest()[:12]


def file_attrs(history: str) -> dict[str, str]:
    """The global attributes that say which code wrote a file, when and how (:data:`FILE_ATTRS`).

    Parameters
    ----------
    history : str
        The command or Python call that made the file
        (``wingwatch run scenarios/x.toml --seed 7``).

    Returns
    -------
    dict
        ``wingwatch_version`` (:func:`code_version`), ``date_created`` (now,
        ISO 8601 in UTC to the second, ``2025-06-01T09:30:00Z``) and
        ``history``: ``date_created`` and ``history`` on one line, as CF's
        ``history`` begins each line with a time stamp (tools such as NCO
        append theirs below it).

    Examples
    --------
    >>> attrs = file_attrs("wingwatch run paper_wind --seed 7")
    >>> attrs["history"] == f"{attrs['date_created']} wingwatch run paper_wind --seed 7"
    True
    """
    now = datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    return {"wingwatch_version": code_version(), "date_created": now, "history": f"{now} {history}"}


def provenance_sentence(attrs: dict[str, str]) -> str:
    """The facts of :func:`file_attrs` as a sentence, for a text file (``comparison.md``).

    Parameters
    ----------
    attrs : dict
        What :func:`file_attrs` returned.

    Examples
    --------
    >>> attrs = {"wingwatch_version": "0.1.0+3f2a1b9c0d12", "date_created": "2025-06-01T09:30:00Z",
    ...          "history": "2025-06-01T09:30:00Z wingwatch run paper"}
    >>> provenance_sentence(attrs)
    'Written by wingwatch 0.1.0+3f2a1b9c0d12 on 2025-06-01T09:30:00Z: `wingwatch run paper`.'
    """
    command = attrs["history"].removeprefix(f"{attrs['date_created']} ")
    return f"Written by wingwatch {attrs['wingwatch_version']} on {attrs['date_created']}: `{command}`."


#: What a results file says of mu's unit: S = mu F^T (eq. 13) turns the state into the fault's units.
MU_UNIT_COMMENT = ("in model units: S = mu F^T (eq. 13) turns the state into the fault's units, so mu's unit "
                   "follows from those of x, f and F (none on the paper's model)")


def _matrix_attrs(long_name: str, dims: tuple[str, ...]) -> dict[str, str]:
    """The attributes of a matrix on channel dims ``dims``: its entries have no one unit (each relates its row's
    channel to its column's), which ``comment`` says instead of CF's ``units``."""
    row, column = (dim.removesuffix("_from") for dim in dims)
    return {"long_name": long_name, "comment": f"no single unit: each entry relates the unit of its {row} channel "
                                               f"to that of its {column} channel ({row}_units, {column}_units)"}


def setup_variables(model: LinearModel, gains: EstimatorGains, topology: Topology) -> dict[str, xr.Variable]:
    """The results variables recording ``model``, ``gains`` and ``topology`` (see the module's table): the
    matrices with a ``comment`` on their units, the weights rho1, rho2 dimensionless (``units`` "1"), and the
    scalar mu in the model's units (:data:`MU_UNIT_COMMENT`)."""
    variables = {name: xr.Variable(dims, getattr(model, name), _matrix_attrs(MATRIX_LONG_NAMES[name], dims))
                 for name, dims in MATRIX_DIMS.items()}
    variables["state_from"] = xr.Variable("state_from", list(model.state_names), {
        "long_name": "the state a column of A multiplies"})  # a coordinate: named as its dimension
    variables.update({name: xr.Variable(GAIN_DIMS[name], getattr(gains, name), _matrix_attrs(text, GAIN_DIMS[name]))
                      if name in GAIN_DIMS else xr.Variable((), getattr(gains, name), {"long_name": text, **(
                          {"comment": MU_UNIT_COMMENT} if name == "mu" else {"units": "1"})})
                      for name, text in GAIN_LONG_NAMES.items()})
    return {**variables, **_graph_variables(topology)}


def channel_coordinates(model: LinearModel, agents) -> dict[str, tuple]:
    """The coordinates naming ``agents`` (labels) and ``model``'s channels, with each channel's unit.

    ``agent``, ``state``, ``input``, ``fault``, ``disturbance``, ``output``
    and ``<vector>_units`` on each vector's dimension ('' where unknown):
    those :func:`model_from_results` and :func:`topology_from_results` read.
    """
    coords: dict[str, tuple] = {"agent": ("agent", list(agents))}
    coords.update({vector: (vector, list(getattr(model, f"{vector}_names"))) for vector in CHANNEL_VECTORS})
    coords.update({f"{vector}_units": (vector, list(getattr(model, f"{vector}_units")),
                                       {"long_name": f"unit of each {vector} ('': unknown)"})
                   for vector in CHANNEL_VECTORS})
    return coords


def unit_attrs(long_name: str, channel: str, units: tuple[str, ...]) -> dict[str, str]:
    """The attributes of a results variable along ``channel`` whose channels have the units ``units``.

    CF's ``units`` holds for every value of a variable: it is given when
    all its channels share one known unit. Where they differ (the paper's
    state: m, m, rad/s, rad) the units are those of the coordinate
    ``<channel>_units``, which ``comment`` names for readers that do not
    show coordinates (MATLAB's ``ncread``); where the model gives none (the
    paper's fault and outputs), ``comment`` says so, as the campaign's
    metrics of such a fault do.

    >>> unit_attrs("fault f", "fault", ("",))["comment"]
    'in model units: the model gives its fault channels no unit (fault_units)'
    """
    if len(set(units)) == 1 and units[0]:
        return {"long_name": long_name, "units": units[0]}
    if not any(units):
        return {"long_name": long_name,
                "comment": f"in model units: the model gives its {channel} channels no unit ({channel}_units)"}
    return {"long_name": long_name, "comment": f"units per {channel} channel in the coordinate {channel}_units"}


def setup_dataset(model: LinearModel, gains: EstimatorGains, topology: Topology) -> xr.Dataset:
    """The set-up of a simulation alone: :func:`setup_variables` on the coordinates that name its agents and
    channels (:func:`channel_coordinates`), from which the ``*_from_results`` readers rebuild it."""
    return xr.Dataset(setup_variables(model, gains, topology), coords=channel_coordinates(model, topology.labels))


def _graph_variables(topology: Topology) -> dict[str, xr.Variable]:
    """The edge list of ``topology``'s adjacency and its pinning gains."""
    gamma = topology.adjacency_sparse.tocoo()  # of a CSR array: in row order
    labels = np.array(topology.labels, dtype=object)
    return {
        "edge_receiver": xr.Variable("edge", labels[gamma.row], {
            "long_name": "agent i receiving along the edge: the row of adjacency Gamma[i, j] (eq. 5)"}),
        "edge_sender": xr.Variable("edge", labels[gamma.col], {
            "long_name": "agent j whose information agent i receives: the column of Gamma[i, j] (eq. 5)"}),
        "edge_weight": xr.Variable("edge", gamma.data.astype(float), {
            "long_name": "adjacency weight Gamma[i, j] of the starting graph (eq. 5)", "units": "1",
            "directed": int(topology.directed)}),
        "pinning": xr.Variable("agent", np.asarray(topology.pinning), {
            "long_name": "leader pinning gain g_i of the starting graph (diagonal of G)", "units": "1"}),
    }


def model_from_results(ds: xr.Dataset) -> LinearModel:
    """The agent model that ``ds`` (results of :meth:`Simulation.run`) was simulated with, channels named."""
    _require(ds, (*MATRIX_DIMS, *CHANNEL_VECTORS, *(f"{vector}_units" for vector in CHANNEL_VECTORS)))
    channels = {f"{vector}_names": tuple(map(str, ds[vector].values)) for vector in CHANNEL_VECTORS}
    channels.update({f"{vector}_units": tuple(map(str, ds[f"{vector}_units"].values)) for vector in CHANNEL_VECTORS})
    matrices = {name: ds[name].transpose(*dims).values for name, dims in MATRIX_DIMS.items()}
    return LinearModel(matrices["A"], matrices["B"], matrices["C"], E=matrices["E"], F=matrices["F"], **channels)


def gains_from_results(ds: xr.Dataset) -> EstimatorGains:
    """The estimator gains and weights that ``ds`` (results of :meth:`Simulation.run`) was simulated with."""
    _require(ds, tuple(GAIN_LONG_NAMES))
    return EstimatorGains(**{name: ds[name].transpose(*GAIN_DIMS.get(name, ())).values for name in GAIN_LONG_NAMES})


def topology_from_results(ds: xr.Dataset) -> Topology:
    """The graph that ``ds`` (results of :meth:`Simulation.run`) started on, with its labels and pinning.

    Raises SimulationError when an edge names an agent the file's ``agent``
    coordinate lacks (agents selected out of the results).
    """
    ds = formation_view(ds)  # the graph is over every UAV, whichever were recorded
    _require(ds, GRAPH_VARIABLES)
    labels = [str(label) for label in ds["agent"].values]
    position = {label: k for k, label in enumerate(labels)}
    ends = []
    for name in ("edge_receiver", "edge_sender"):
        named = [str(label) for label in ds[name].values]
        unknown = sorted(set(named) - set(position))
        if unknown:
            raise SimulationError(f"{name} names agent(s) {', '.join(unknown)} that the results' agent coordinate "
                                  f"({', '.join(labels)}) lacks: were agents selected out of the results?")
        ends.append(np.array([position[label] for label in named], dtype=np.int64))
    gamma = sp.csr_array((ds["edge_weight"].values, tuple(ends)), shape=(len(labels), len(labels)))
    return Topology(gamma, directed=bool(ds["edge_weight"].attrs["directed"]),
                    pinning=ds["pinning"].transpose("agent").values, labels=labels)


def _require(ds: xr.Dataset, names: tuple[str, ...]) -> None:
    """Refuse (SimulationError) results that lack any of ``names`` (written before they recorded the set-up)."""
    missing = [name for name in names if name not in ds.variables]
    if missing:
        raise SimulationError(f"the results lack {', '.join(missing)}: files written before wingwatch recorded "
                              "the model, gains and graph of a run cannot rebuild them")
