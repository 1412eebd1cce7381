"""Design files: JSON with the gains, gamma, the certified region, poles and verification.

Format (all matrices as nested lists, complex numbers as [re, im])::

    {"format": "wingwatch-design", "version": 1,
     "K1": [[...]], "K2": ..., "K3": ..., "K4": ..., "rho1": .., "rho2": .., "mu": ..,
     "gamma": .., "spectrum_region": {"kind": "interval", "lo": .., "hi": .., ...},
     "poles": [{"lambda": [re, im], "poles": [[re, im], ...]}, ...],
     "verification": {...}, "P": [[...]], "options": {...}, "solver": .., "status": ..,
     "provenance": {"wingwatch_version": .., "date_created": .., "history": ..}}

Only K1..K4, rho1, rho2 and mu are needed to load gains (the gains mean
nothing without the weights they were designed for); the rest documents the
certificate, and ``provenance`` which code wrote the file, when and how
(:func:`~wingwatch.provenance.file_attrs`, as a results file's global
attributes). ``format`` and ``version`` may be left out of a hand-written
file, but when present they must be this format's.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np

from wingwatch.design.errors import PinnedDesignWarning
from wingwatch.errors import DesignError, ModelError, caller_stacklevel
from wingwatch.estimator import EstimatorGains
from wingwatch.formatting import number
from wingwatch.topology import PINNED_NOT_SIMULATED
from wingwatch.values import MAX_MAGNITUDE, checked_number

__all__ = [
    "PINNED_NOT_SIMULATED", "design_to_dict", "placement_to_dict", "write_design_file", "write_placement_file",
    "load_design_file", "load_design_certificate",
]

FORMAT = "wingwatch-design"

#: The format version written, and the only one read: a newer file may mean its keys differently.
VERSION = 1

#: Keys a design file must hold: the gains and the weights of eq. 9 and 13 they were designed for.
REQUIRED = ("K1", "K2", "K3", "K4", "rho1", "rho2", "mu")


#: Largest gain entry a design file may hold: beyond it the estimator's poles (and its matrices,
#: products of gains with the model, which overflow near 1e308) are far past any usable bandwidth. The bound of
#: every gain, weight and link weight (:data:`wingwatch.values.MAX_MAGNITUDE`).
MAX_GAIN = MAX_MAGNITUDE


def _pair(z: complex) -> list[float]:
    return [float(np.real(z)), float(np.imag(z))]


def design_to_dict(result, history: str | None = None) -> dict:
    """The JSON-ready content of a design file for a :class:`DesignResult`.

    Parameters
    ----------
    result : DesignResult
        The design.
    history : str, optional
        The command or call writing the file (``wingwatch design --preset paper --json d.json``): with it, the
        content has ``provenance`` (:func:`~wingwatch.provenance.file_attrs`).
    """
    info = result.info
    v = info.verification
    data = {"format": FORMAT, "version": VERSION, **result.gains.to_dict(), "gamma": float(result.gamma),
            "spectrum_region": info.region.to_dict(),
            "poles": [{"lambda": _pair(lam), "poles": [_pair(p) for p in sorted(poles, key=np.real)]}
                      for lam, poles in zip(v.eigenvalues, v.poles)
                      if any(np.isclose(lam, x) for x in info.region.vertices) or v.eigenvalues.size <= 16],
            "verification": v.to_dict(), "P": np.asarray(info.P).tolist(),
            "options": info.options.to_dict(), "solver": info.solver, "status": info.status,
            "solve_time_s": info.solve_time, "messages": list(info.messages)}
    return _with_provenance(data, history)


def placement_to_dict(gains: EstimatorGains, poles, verification=None, history: str | None = None) -> dict:
    """The JSON-ready content of a design file for gains placed by :func:`~wingwatch.design.place_estimator_poles`.

    The gains and weights a scenario's ``gains = "file"`` loads, the ``placed_poles`` (1/s, as [re, im]) and,
    given, the ``verification`` on the graph they were checked on and ``provenance`` (``history``). No
    ``spectrum_region``, ``gamma`` or ``P``: nothing was certified, so a scenario holds the gains to their
    H-infinity norm on its starting graph, which the placement makes the same on every graph (rho2 = 0).
    """
    data = {"format": FORMAT, "version": VERSION, **gains.to_dict(), "method": "pole placement",
            "placed_poles": [_pair(p) for p in poles]}
    if verification is not None:
        data["verification"] = verification.to_dict()
    return _with_provenance(data, history)


def _with_provenance(data: dict, history: str | None) -> dict:
    """``data`` with ``provenance`` (:func:`~wingwatch.provenance.file_attrs`) when ``history`` is given."""
    if history is not None:
        from wingwatch.provenance import file_attrs

        data["provenance"] = file_attrs(history)
    return data


def _write_json(data: dict, path) -> Path:
    """``data`` written as indented JSON to ``path`` (parent folders created), whole or not at all
    (:func:`~wingwatch.results.write_completed_text`); the path."""
    from wingwatch.results import write_completed_text

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_completed_text(path, json.dumps(data, indent=2) + "\n")


def write_placement_file(gains: EstimatorGains, poles, path, history: str = "wingwatch.design.write_placement_file",
                         verification=None) -> Path:
    """Write placed gains (:func:`placement_to_dict`) as JSON to ``path``, a design file
    :func:`load_design_file` reads; returns ``path``."""
    return _write_json(placement_to_dict(gains, poles, verification, history), path)


def write_design_file(result, path, history: str = "wingwatch.design.write_design_file") -> Path:
    """Write a design result as JSON to ``path`` (parent folders are created), whole or not at all
    (:func:`~wingwatch.results.write_completed_text`: a Ctrl-C part-way keeps an older file of that name).

    Parameters
    ----------
    result : DesignResult
        The design.
    path : path-like
        The file to write.
    history : str
        The command or call writing it: the file's ``provenance`` (:func:`design_to_dict`), as a results
        file's ``history``.

    Returns
    -------
    Path
        ``path``.
    """
    return _write_json(design_to_dict(result, history), path)


def load_design_file(path, *, for_laplacian: bool | None = None) -> EstimatorGains:
    """Read the gains K1..K4 (with rho1, rho2, mu) from a design file.

    ``for_laplacian`` says what a file whose certificate is for the
    leader-pinned L + G is loaded for (see :data:`PINNED_NOT_SIMULATED`):
    True (a simulation, as a scenario's ``gains = "file"``) refuses it,
    False (analysis, ``verify_gains(..., pinned=True)``) accepts it, and
    None (the default) accepts it with a :class:`PinnedDesignWarning`, since
    the certificate does not hold for a :class:`~wingwatch.simulate.Simulation`
    of these gains.

    Raises :class:`DesignError` naming the file and the key when the file
    is missing, is not JSON, is of another format or a newer version, lacks
    a gain or a weight (:data:`REQUIRED`: default weights would silently
    change what the gains do), holds a malformed value or a gain entry above
    :data:`MAX_GAIN`, or (``for_laplacian``) certifies L + G.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise DesignError(f"design file {path} does not exist") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise DesignError(f"design file {path} is not readable JSON: {exc}") from None
    if not isinstance(data, dict):
        raise DesignError(f"design file {path} must hold a JSON object")
    _check_format(path, data)
    missing = [k for k in REQUIRED if k not in data]
    if missing:
        raise DesignError(f"design file {path} lacks {', '.join(missing)}: the gains K1..K4 are only "
                          "meaningful with the weights rho1, rho2, mu they were designed for")
    region = data.get("spectrum_region")
    if isinstance(region, dict) and region.get("pinned"):
        if for_laplacian:
            raise DesignError(f"design file {path} certifies the leader-pinned L + G: {PINNED_NOT_SIMULATED}")
        if for_laplacian is None:
            warnings.warn(f"design file {path} certifies the leader-pinned L + G, so a scenario refuses its gains: "
                          f"{PINNED_NOT_SIMULATED}. Pass for_laplacian=True to refuse such a file for a simulation, "
                          "or for_laplacian=False to load it for analysis without this warning",
                          PinnedDesignWarning, stacklevel=caller_stacklevel())
    weights = {k: data[k] for k in ("rho1", "rho2", "mu")}
    for key, value in weights.items():  # rho2 = 0: the decentralised estimator
        checked_number(value, f"design file {path}: {key}", sign="non-negative" if key == "rho2" else "positive",
                       error=DesignError)
    for key in ("K1", "K2", "K3", "K4"):
        try:
            gain = np.asarray(data[key], dtype=float)
        except (TypeError, ValueError):
            raise DesignError(f"design file {path}: {key} must be a matrix of numbers (nested lists)") from None
        if not np.all(np.isfinite(gain)):
            raise DesignError(f"design file {path}: {key} must hold finite numbers")
        if gain.size and np.max(np.abs(gain)) > MAX_GAIN:
            raise DesignError(f"design file {path}: {key} has an entry of {number(np.max(np.abs(gain)), '.3g')}, above "
                              f"{number(MAX_GAIN)}: the estimator matrices built from it are not finite or resolvable")
    try:
        return EstimatorGains(data["K1"], data["K2"], data["K3"], data["K4"], **weights)
    except ModelError as exc:
        raise DesignError(f"design file {path}: {exc}") from None



def load_design_certificate(path, estimator):
    """The certificate a design file stores for ``estimator``, built on the file's gains; None if it stores none.

    Parameters
    ----------
    path : path-like
        A design file, already read by :func:`load_design_file`.
    estimator : IntermediateEstimator
        The estimator made of that file's gains.

    Returns
    -------
    Certificate or None
        The file's ``spectrum_region`` with its ``gamma`` and Lyapunov
        matrix ``P``, for :func:`~wingwatch.design.still_certified`; None for
        a hand-written file without a ``spectrum_region``.
    """
    from wingwatch.design.region import SpectrumRegion
    from wingwatch.design.verify import Certificate

    data = json.loads(Path(path).read_text())
    if data.get("spectrum_region") is None:
        return None
    try:
        region = SpectrumRegion.from_dict(data["spectrum_region"])
    except DesignError as exc:
        raise DesignError(f"design file {path}: {exc}") from None
    gamma, P = data.get("gamma"), data.get("P")
    return Certificate(estimator, region, None if gamma is None else float(gamma),
                       None if P is None else np.asarray(P, dtype=float))


def _check_format(path: Path, data: dict) -> None:
    """Refuse a file whose ``format`` is not :data:`FORMAT` or whose ``version`` is not :data:`VERSION`.

    Either key may be absent (a hand-written file); a present one that
    differs means a file of another tool, or of a newer wingwatch whose keys
    this one may misread.
    """
    if "format" in data and data["format"] != FORMAT:
        raise DesignError(f"design file {path}: format is {data['format']!r}, not {FORMAT!r}: "
                          "not a wingwatch design file")
    version = data.get("version", VERSION)
    if isinstance(version, bool) or not isinstance(version, int):
        raise DesignError(f"design file {path}: version must be the integer {VERSION}, got {version!r}")
    if version > VERSION:
        raise DesignError(f"design file {path}: version {version} is newer than this wingwatch reads "
                          f"(version {VERSION}); update wingwatch to read it")
    if version < VERSION:
        raise DesignError(f"design file {path}: version {version} is unknown; design files have version "
                          f"{VERSION}")
