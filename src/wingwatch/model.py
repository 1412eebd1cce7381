"""The per-agent linear model of the formation (paper eq. 3).

Each UAV i obeys

    x_i' = A x_i + B u_i + F f_i + E d_i,     y_i = C x_i,

with the state x (n), control input u (m), fault f (q), disturbance d (r) and
measured output y (p). :class:`LinearModel` carries the five matrices with
their input partition, validates them once, and answers the structural
questions the estimator design depends on (observability, rank of C, the
observer matching condition, detectability of the augmented pair).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from wingwatch.errors import ModelError
from wingwatch.systems import marginal_band
from wingwatch.values import checked_labels

__all__ = ["LinearModel", "StructureReport", "CHANNEL_VECTORS", "as_matrix", "channel_labels", "channel_units",
           "observability_rank", "unobservable_eigenvalues"]

#: The model's vectors whose channels are named and given units (``<vector>_names``, ``<vector>_units``).
CHANNEL_VECTORS = ("state", "input", "fault", "disturbance", "output")


def as_matrix(value, name: str, shape: tuple[int | None, int | None] | None = None) -> np.ndarray:
    """Return ``value`` as a finite 2-D float array, or raise naming ``name``.

    A 1-D input is read as a column vector, except where ``shape`` fixes
    the number of columns to its length and leaves the rows free (an output
    matrix C of one row: ``C = [1, 0, 0]``). ``shape`` entries that are not
    None must match exactly. Complex entries are refused: the model is real.
    """
    try:
        if np.iscomplexobj(np.asarray(value)):
            raise ModelError(f"{name} has complex entries; the model's matrices are real")
        array = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{name} must be a numeric matrix: {exc}") from None
    if array.ndim == 1:
        as_row = shape is not None and shape[0] is None and shape[1] == array.size
        array = array.reshape(1, -1) if as_row else array.reshape(-1, 1)
    if array.ndim != 2:
        raise ModelError(f"{name} must be 2-D, got an array with {array.ndim} dimensions")
    if not np.all(np.isfinite(array)):
        raise ModelError(f"{name} contains NaN or infinite entries")
    if shape is not None:
        for axis, (want, got) in enumerate(zip(shape, array.shape)):
            if want is not None and want != got:
                raise ModelError(
                    f"{name} has shape {array.shape}; expected {shape[0] or 'any'} x "
                    f"{shape[1] or 'any'} (axis {axis} must be {want})"
                )
    return array


def channel_labels(given, count: int, name: str, channels: str, prefix: str) -> tuple[str, ...]:
    """The labels ``given`` for ``count`` channels (``prefix`` 1, 2, ... where none are), or raise naming ``name``.

    The checks are :func:`~wingwatch.values.checked_labels`' (Topology's labels pass the same).
    """
    return checked_labels(given, count, name=name, channels=channels,
                          default=[f"{prefix}{k + 1}" for k in range(count)], error=ModelError)


def channel_units(given, count: int, name: str, channels: str) -> tuple[str, ...]:
    """The units ``given`` for ``count`` channels, one string each ("" where unknown), or raise naming ``name``.

    An empty sequence means every unit unknown. The channels of one vector
    may differ in unit (the paper's state mixes m, rad/s and rad), so the
    results carry them per channel. A single string is refused, as for the
    labels: ``'m'`` is not read as the unit of every channel.
    """
    if isinstance(given, str):
        raise ModelError(f"{name} must be a sequence of {count} unit strings (one per channel), not the single "
                         f"string {given!r}")
    try:
        units = tuple(given)
    except TypeError:
        raise ModelError(f"{name} must be a sequence of {count} unit strings, got {type(given).__name__}") from None
    wrong = [repr(unit) for unit in units if not isinstance(unit, str)]
    if wrong:
        raise ModelError(f"{name} must hold strings ('' for an unknown unit), got {', '.join(wrong)}")
    if units and len(units) != count:
        raise ModelError(f"{name} has {len(units)} units for {count} {channels}; give one per channel, or none")
    return units or ("",) * count


def observability_rank(A: np.ndarray, C: np.ndarray) -> int:
    """Rank of the observability matrix [C; CA; ...; CA^(n-1)] of (A, C)."""
    n = A.shape[0]
    blocks = [C]
    for _ in range(n - 1):
        blocks.append(blocks[-1] @ A)
    return int(np.linalg.matrix_rank(np.vstack(blocks)))


def unobservable_eigenvalues(A: np.ndarray, C: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Eigenvalues of A that fail the PBH test rank [A - s I; C] = n (relative rank tolerance ``tol``)."""
    n = A.shape[0]
    bad = []
    for s in np.linalg.eigvals(A):
        pencil = np.vstack([A - s * np.eye(n), C])
        if np.linalg.matrix_rank(pencil, tol=tol * max(1.0, np.abs(pencil).max())) < n:
            bad.append(s)
    return np.array(bad)


def same_fields(first: object, second: object) -> bool:
    """Whether two dataclasses of one type have equal fields, arrays by ``np.array_equal`` (NotImplemented for
    another type): the ``==`` of the dataclasses that hold arrays (:class:`LinearModel`,
    :class:`~wingwatch.estimator.EstimatorGains`)."""
    if type(first) is not type(second):
        return NotImplemented
    for name in first.__dataclass_fields__:
        mine, theirs = getattr(first, name), getattr(second, name)
        if isinstance(mine, np.ndarray) or isinstance(theirs, np.ndarray):
            if not np.array_equal(mine, theirs):
                return False
        elif mine != theirs:
            return False
    return True


@dataclass(frozen=True)
class StructureReport:
    """Structural facts about a :class:`LinearModel`, each with a sentence.

    Attributes
    ----------
    observable : bool
        (A, C) is observable.
    detectable : bool
        Every unobservable mode of (A, C) is stable.
    output_rank : int
        rank(C); below p means some outputs are linear combinations of others.
    matching_condition : bool
        rank(C F) = rank(F), the observer matching condition of classical
        fault estimators. It is *not* needed by the intermediate estimator.
    augmented_detectable : bool
        rank [[A, F], [C, 0]] = n + q and (A, C) detectable: the condition
        under which the intermediate estimator's gains exist.
    messages : list of str
        One plain-language line per fact.
    """

    observable: bool
    detectable: bool
    output_rank: int
    matching_condition: bool
    augmented_detectable: bool
    messages: list[str] = field(default_factory=list)

    def __str__(self) -> str:
        return "\n".join(self.messages)


@dataclass(frozen=True)
class LinearModel:
    """Linear time-invariant agent model with named input channels (eq. 3).

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix.
    B : array_like, shape (n, m)
        Control input matrix (u, lateral acceleration in m/s^2 in the paper).
    C : array_like, shape (p, n)
        Output matrix.
    E : array_like, shape (n, r)
        Disturbance input matrix (d: damage and wind, m/s in the paper); keyword only.
    F : array_like, shape (n, q)
        Fault input matrix (f: actuator fault); keyword only, as E: eq. 3
        reads B u + F f + E d, and with as many faults as disturbances E and
        F given in the wrong order would build another model without error.
    state_names, input_names, fault_names, disturbance_names, output_names : sequence of str, optional
        The name of each channel of x, u, f, d and y: the coordinates of
        the results (``state``, ``input``, ``fault``, ``disturbance``,
        ``output``), the keys of the metrics and the figures' labels; keyword
        only. Unique non-empty strings, one per channel; by default ``x1``,
        ``u1``, ``f1``, ``d1``, ``y1``, ... (numbered from 1).
    state_units, input_units, fault_units, disturbance_units, output_units : sequence of str, optional
        The unit of each channel of x, u, f, d and y (``"m"``, ``"rad/s"``;
        ``""`` where unknown, an empty sequence when all are), written into
        the results (:meth:`wingwatch.simulate.Simulation.run`); keyword only.

    Examples
    --------
    >>> from wingwatch.presets import paper_model
    >>> model = paper_model()
    >>> model.n_states, model.n_inputs, model.n_faults, model.n_outputs
    (4, 1, 1, 3)
    >>> model.structure().matching_condition
    False
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    E: np.ndarray = field(kw_only=True)  # keywords only: with r = q (the paper's model) swapped positional
    F: np.ndarray = field(kw_only=True)  # E and F would build another model without an error
    state_names: tuple[str, ...] = field(default=(), kw_only=True)
    input_names: tuple[str, ...] = field(default=(), kw_only=True)
    fault_names: tuple[str, ...] = field(default=(), kw_only=True)
    disturbance_names: tuple[str, ...] = field(default=(), kw_only=True)
    output_names: tuple[str, ...] = field(default=(), kw_only=True)
    state_units: tuple[str, ...] = field(default=(), kw_only=True)
    input_units: tuple[str, ...] = field(default=(), kw_only=True)
    fault_units: tuple[str, ...] = field(default=(), kw_only=True)
    disturbance_units: tuple[str, ...] = field(default=(), kw_only=True)
    output_units: tuple[str, ...] = field(default=(), kw_only=True)

    def __eq__(self, other: object) -> bool:
        """Equal models: the same matrices (``np.array_equal``) and channel names and units.

        The generated ``==`` compared the matrices as tuples of arrays and raised "The truth value of an array with
        more than one element is ambiguous" for two equal models that are not the same object.
        """
        return same_fields(self, other)

    def __post_init__(self) -> None:
        A = as_matrix(self.A, "A")
        n = A.shape[0]
        if A.shape != (n, n):
            raise ModelError(f"A must be square, got shape {A.shape}")
        if n == 0:
            raise ModelError("A has shape (0, 0): the model has no states (n = 0); it needs at least one")
        B = as_matrix(self.B, "B", (n, None))
        C = as_matrix(self.C, "C", (None, n))
        if C.shape[0] == 0:  # the simulator's generated kernels and the design assume p >= 1
            raise ModelError(f"C has shape {C.shape}: the model has no outputs (p = 0), and an estimator needs "
                             "at least one output (p >= 1) to compare its estimate with")
        E = as_matrix(self.E, "E", (n, None))
        F = as_matrix(self.F, "F", (n, None))
        if np.linalg.matrix_rank(F) < F.shape[1]:
            raise ModelError(
                f"F ({F.shape[0]}x{F.shape[1]}) has rank {np.linalg.matrix_rank(F)}: "
                "fault channels must be linearly independent to be estimable"
            )
        for name, value in (("A", A), ("B", B), ("C", C), ("E", E), ("F", F)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        for vector, count, channels, prefix in (("state", n, "states", "x"), ("input", B.shape[1], "inputs", "u"),
                                                ("fault", F.shape[1], "fault channels", "f"),
                                                ("disturbance", E.shape[1], "disturbance channels", "d"),
                                                ("output", C.shape[0], "outputs", "y")):
            names, units = f"{vector}_names", f"{vector}_units"
            object.__setattr__(self, names, channel_labels(getattr(self, names), count, names, channels, prefix))
            object.__setattr__(self, units, channel_units(getattr(self, units), count, units, channels))

    @property
    def n_states(self) -> int:
        """Number of states n."""
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        """Number of control inputs m."""
        return self.B.shape[1]

    def input_errors_are_faults(self, tol: float = 1e-9) -> bool:
        """Whether every input error B du lies in the range of F: then it is exactly the fault F^+ B du.

        Otherwise (the paper's model: 97 % of B lies outside the range of F)
        the estimator's response to an input error is no fault of F's, and
        no equivalent fault describes it.
        """
        B = self.B
        return float(np.linalg.norm(B - self.F @ self.fault_input_gain())) <= tol * max(1.0, float(np.linalg.norm(B)))

    def fault_input_gain(self) -> np.ndarray:
        """F^+ B, shape (q, m): the additive fault through F equivalent to an input error.

        An actuator that applies u while the estimator is told u_cmd adds
        B (u - u_cmd) to x'; its least-squares equivalent through F is
        F^+ B (u - u_cmd), exact when B (u - u_cmd) lies in the range of F.
        """
        return np.linalg.pinv(self.F) @ self.B

    @property
    def n_faults(self) -> int:
        """Number of fault channels q."""
        return self.F.shape[1]

    @property
    def n_disturbances(self) -> int:
        """Number of disturbance channels r."""
        return self.E.shape[1]

    @property
    def n_outputs(self) -> int:
        """Number of measured outputs p."""
        return self.C.shape[0]

    def output_left_null_space(self, tol: float = 1e-9) -> np.ndarray:
        """Orthonormal rows spanning {v : v C = 0}; empty when C has full row rank.

        A gain column along such a v is annihilated by C: the output
        combination v y is identically zero and carries no information.
        """
        return scipy.linalg.null_space(self.C.T, rcond=tol).T

    def structure(self) -> StructureReport:
        """Check observability, rank of C, matching and detectability conditions."""
        A, C, F = self.A, self.C, self.F
        n, q, p = self.n_states, self.n_faults, self.n_outputs
        obs_rank = observability_rank(A, C)
        unobservable = unobservable_eigenvalues(A, C)
        detectable = bool(np.all(unobservable.real < -marginal_band(A)))  # a mode at -1e-16 is marginal
        c_rank = int(np.linalg.matrix_rank(C))
        matching = int(np.linalg.matrix_rank(C @ F)) == int(np.linalg.matrix_rank(F))
        rosenbrock = np.block([[A, F], [C, np.zeros((p, q))]])
        aug_rank = int(np.linalg.matrix_rank(rosenbrock))
        aug_ok = detectable and aug_rank == n + q
        messages = [
            f"(A, C) is {'observable' if obs_rank == n else 'not observable'} "
            f"(observability rank {obs_rank} of {n})"
            + ("" if obs_rank == n else f"; unobservable modes {np.round(unobservable, 4).tolist()}"
               + (" are stable, so (A, C) is detectable" if detectable else " include unstable ones")),
            f"rank(C) = {c_rank} of {p} outputs"
            + ("" if c_rank == p else f": {p - c_rank} output combination(s) are redundant"),
            f"observer matching condition rank(CF) = rank(F) "
            f"{'holds' if matching else 'fails'}"
            + ("" if matching else " (an intermediate estimator is needed)"),
            f"rank [[A, F], [C, 0]] = {aug_rank} (needs n + q = {n + q}); "
            f"intermediate estimator gains {'exist' if aug_ok else 'do not exist'}",
        ]
        return StructureReport(
            observable=obs_rank == n,
            detectable=detectable,
            output_rank=c_rank,
            matching_condition=matching,
            augmented_detectable=aug_ok,
            messages=messages,
        )
