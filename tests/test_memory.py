"""The memory a run holds: its estimate against the arrays a run returns, the check before the run, and the
scenario key that records fewer variables."""

import collections
import dataclasses
import json
import re
import sys
import tomllib
import warnings

import numpy as np
import pytest
import xarray as xr
from typer.testing import CliRunner

from wingwatch.cli import app, command_memory
from wingwatch.errors import RecordMemoryError, ScenarioError
from wingwatch.memory import MemoryEstimate
from wingwatch.scenario import load_scenario, parse_scenario
from wingwatch.simulate import RESULT_VARIABLES

runner = CliRunner()

#: Dimensions along which a results variable grows with the run.
GROWING = {"time", "health_time"}


def _sized(name: str, runs, duration: float = 12.0, **simulation):
    """A built-in scenario shortened to ``duration`` s, recorded every 0.05 s unless ``simulation`` says."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the shortened runs' late onsets
        scenario = load_scenario(name).with_overrides(simulation={"duration": duration, "record_dt": 0.05,
                                                                  **simulation})
        return scenario.build(), runs


def _recording(names: list[str]):
    """Two runs of the shortened paper_wind that record only ``names`` (``Simulation.record``)."""
    simulation, runs = _sized("paper_wind", 2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return dataclasses.replace(simulation, record=names), runs


CONFIGURATIONS = {
    "no wind, one run": lambda: _sized("paper_no_wind", 1),
    "wind and flight, one run": lambda: _sized("paper_wind", 1),
    "wind and flight, three runs": lambda: _sized("paper_wind", 3),
    "health with accommodation, actuator failure, two runs": lambda: _sized("multi_fault", 2, duration=40.0),
    "a UAV leaves, threshold recomputed": lambda: _sized("comf_follower2", 1, duration=70.0),
    "three variables recorded": lambda: _recording(["f", "f_hat", "wind_speed"]),
    "two UAVs of four recorded, flight and health": lambda: _sized("paper_wind", 2, record_agents=["F1", "F3"]),
    "the leader recorded, a UAV leaves": lambda: _sized("comf_follower2", 1, duration=70.0, record_agents=["L"]),
}


def _growing_nbytes(ds: xr.Dataset) -> dict[str, int]:
    """nbytes of each variable of ``ds`` along the record or health instants (not the time coordinate)."""
    return {name: int(ds[name].nbytes) for name in ds.variables
            if name != "time" and GROWING & set(ds[name].dims)}


@pytest.fixture(scope="module", params=list(CONFIGURATIONS))
def estimated_and_returned(request):
    simulation, runs = CONFIGURATIONS[request.param]()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return simulation.memory_estimate(runs), simulation.run(runs)


def test_the_estimate_counts_each_variable_as_the_returned_dataset_holds_it(estimated_and_returned):
    """Every variable that grows with the run, by name, as many bytes as the Dataset's array of it."""
    estimate, ds = estimated_and_returned
    returned = _growing_nbytes(ds)
    conditional = {name: size for name, size in returned.items() if name not in estimate.variables}
    assert set(conditional) <= {"health_threshold"}  # held only when J_th was recomputed
    for name, size in conditional.items():
        assert size <= estimate.working["health_threshold (if J_th is recomputed)"]
    assert {name: returned[name] for name in estimate.variables} == dict(estimate.variables)


def test_the_peak_is_at_least_what_the_run_returns(estimated_and_returned):
    estimate, ds = estimated_and_returned
    assert estimate.peak >= sum(_growing_nbytes(ds).values())
    assert estimate.peak >= estimate.records + estimate.working["block buffers"] > estimate.records


def test_a_single_run_returns_its_records_in_order_for_a_file():
    """The results wrap the record arrays, one per variable, laid out as the file stores them: writing
    results.nc copies none (a state stored beside the estimate was a strided view, copied when written)."""
    simulation, _ = _sized("paper_wind", 1)
    ds = simulation.run()
    for name in simulation.recorded_channels():
        assert ds[name].values.flags.c_contiguous, name
    assert not np.shares_memory(ds["x"].values, ds["x_hat"].values)


def test_records_larger_than_the_available_memory_are_refused_before_the_run(monkeypatch):
    """np.zeros takes pages only when written: a run whose records cannot fit started, and failed (or was
    killed) once they outgrew the memory. The check counts the run's peak, and no more."""
    import psutil

    simulation, _ = _sized("paper_no_wind", 3)
    peak = simulation.memory_estimate(3, ["f", "f_hat"]).peak
    memory = collections.namedtuple("memory", "available")
    monkeypatch.setattr(psutil, "virtual_memory", lambda: memory(peak - 1))
    records = 8 * 240 * 3 * 4  # bytes of f, and of f_hat: 240 records (every 0.05 s) x 3 runs x 4 UAVs
    assert records == 23040
    with pytest.raises(RecordMemoryError, match=r"this run \(240 records x 3 run\(s\) x 4 UAVs\) needs .* at its "
                                                r"peak: .* of records \(f 23 kB, f_hat 23 kB, health .*\) and .* "
                                                r"besides \(block buffers .*\), more than the .* of memory available "
                                                r"on the system: raise record_dt, record fewer variables"):
        simulation.run(3, variables=["f", "f_hat"])
    monkeypatch.setattr(psutil, "virtual_memory", lambda: memory(peak))
    assert simulation.run(3, variables=["f", "f_hat"])["f_hat"].shape == (3, 240, 4, 1)


def test_the_command_counts_its_file_metrics_and_figures_beside_the_run():
    simulation, _ = _sized("paper_wind", 2)
    run = simulation.memory_estimate(2)
    with_figures, without = command_memory(simulation, 2, True), command_memory(simulation, 2, False)
    assert with_figures.variables == without.variables == run.variables
    assert without.peak > run.peak and with_figures.peak > without.peak
    assert {"writing results.nc", "metrics"} <= set(without.working) and "figure processes" in with_figures.working


def test_estimates_add_up_by_name():
    total = MemoryEstimate({"x": 3}, {"log": 1}) + MemoryEstimate({"x": 2, "f": 1}, {})
    assert total == MemoryEstimate({"x": 5, "f": 1}, {"log": 1}) and total.peak == 7 and total.records == 6


# ---------------------------------------------------------------------------
# [simulation] record
# ---------------------------------------------------------------------------
def _parsed(record: str, control: str = "zero"):
    return parse_scenario(tomllib.loads(_scenario_text(record, control)))


def _scenario_text(record: str, control: str = "zero") -> str:
    return (f'name = "slim"\n[simulation]\nduration = 20.0\nrecord_dt = 0.05\nrecord = {record}\n'
            '[[faults]]\nagent = "F1"\nkind = "step"\namplitude = 2.0\nonset = 5.0\n'
            f'[disturbances.wind]\n[health]\n[control]\nsource = "{control}"\n')


def test_the_scenario_key_records_only_its_variables_and_the_estimate_counts_only_them():
    simulation = _parsed('["f_hat", "f", "wind_speed"]').build()
    assert list(simulation.recorded_channels()) == ["f", "f_hat", "wind_speed"]
    ds = simulation.run()
    assert set(ds.data_vars) & set(RESULT_VARIABLES) == {"f", "f_hat", "wind_speed"}
    estimate = simulation.memory_estimate()
    assert {name: int(ds[name].nbytes) for name in ("f", "f_hat", "wind_speed")} == \
        {name: estimate.variables[name] for name in ("f", "f_hat", "wind_speed")}
    assert estimate.records < _parsed('["x", "f_hat", "f", "wind_speed"]').build() \
        .memory_estimate().records


@pytest.mark.parametrize("record, control, message", [
    ('["f_hat", "fhat"]', "zero", "simulation.record: unknown variable(s) 'fhat'; a run records x, x_hat, f, f_hat"),
    ('["f", "f"]', "zero", "simulation.record: names f more than once"),
    ('["f", "pos_x"]', "zero", "simulation.record: pos_x is recorded by the flight layer"),
    ('["reward"]', "flight", "simulation.record: reward is recorded by the flight layer"),
])
def test_a_variable_the_run_cannot_record_is_refused_naming_the_key(record, control, message):
    with pytest.raises(ScenarioError) as raised:
        _parsed(record, control).build()
    assert message in " ".join(str(raised.value).split())


def test_the_command_skips_what_needs_an_unrecorded_variable_and_says_so(tmp_path):
    path = tmp_path / "slim.toml"
    path.write_text(_scenario_text('["f", "f_hat"]'))
    result = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    said = " ".join(result.output.split())
    assert result.exit_code == 0, result.output
    assert "note: skipped figure fig09_states_X: it draws x, x_hat, which [simulation] record leaves out" in said
    assert "note: skipped figure fig18_control_inputs: it draws u" in said
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert "fault_estimation" in metrics and "detection" in metrics
    assert "figure fig09_states_X: it draws x, x_hat (not recorded)" in metrics["skipped"]
    drawn = sorted(p.stem for p in (tmp_path / "out" / "figures").glob("*.png"))
    assert drawn == ["detection_statistic", "fig15_faults", "health_timeline"]


def test_the_command_skips_the_fault_metrics_without_the_estimate(tmp_path):
    path = tmp_path / "slim.toml"
    path.write_text(_scenario_text('["x", "x_hat"]'))
    result = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "out"), "--quiet", "--no-figures"])
    assert result.exit_code == 0, result.output
    assert "note: skipped the fault-estimation metrics: they need f, f_hat" in " ".join(result.output.split())
    assert "fault_estimation" not in json.loads((tmp_path / "out" / "metrics.json").read_text())


# ---------------------------------------------------------------------------
# The memory available: the system's, and the limits on the process
# ---------------------------------------------------------------------------
GB = 10 ** 9


class _Process:
    """psutil.Process() of a process mapping ``vms`` bytes, ``data`` of them its data segment."""

    def __init__(self, vms: int, data: int) -> None:
        self.info = collections.namedtuple("pmem", "rss vms data")(data, vms, data)

    def memory_info(self):
        return self.info


def _limited(monkeypatch, tmp_path, system: int, address_space, data, cgroup_v2, cgroup_v1=None):
    """Readers of a process with ``system`` bytes available on the system, soft limits ``address_space`` and
    ``data`` (bytes, None: unlimited) over 1 GB mapped, 0.6 GB of it data, and control groups under
    ``tmp_path``: (limit, usage, inactive file cache) of a v2 job's group above the process's step group (the step
    itself unlimited), and of a v1 group, or None."""
    import resource

    import psutil

    from wingwatch import memory

    monkeypatch.setattr(psutil, "virtual_memory", lambda: collections.namedtuple("memory", "available")(system))
    monkeypatch.setattr(psutil, "Process", lambda: _Process(GB, 6 * GB // 10))
    soft = {resource.RLIMIT_AS: address_space, resource.RLIMIT_DATA: data}
    monkeypatch.setattr(resource, "getrlimit", lambda which: (
        resource.RLIM_INFINITY if soft.get(which) is None else soft[which], resource.RLIM_INFINITY))
    lines = ["0::/job_7/step_0"]
    _cgroup(tmp_path / "job_7", "memory.max", "memory.current", "inactive_file", cgroup_v2)
    _cgroup(tmp_path / "job_7" / "step_0", "memory.max", "memory.current", "inactive_file", ("max", GB, 0))
    if cgroup_v1 is not None:
        lines.insert(0, "4:memory:/batch")
        _cgroup(tmp_path / "memory" / "batch", "memory.limit_in_bytes", "memory.usage_in_bytes",
                "total_inactive_file", cgroup_v1)
    (tmp_path / "cgroup").write_text("\n".join(lines) + "\n")
    monkeypatch.setattr(memory, "CGROUP_ROOT", tmp_path)
    monkeypatch.setattr(memory, "PROC_CGROUP", tmp_path / "cgroup")


def _cgroup(group, limit_file: str, usage_file: str, cache_key: str, values) -> None:
    group.mkdir(parents=True, exist_ok=True)
    limit, usage, cache = values
    (group / limit_file).write_text(f"{limit}\n")
    (group / usage_file).write_text(f"{usage}\n")
    (group / "memory.stat").write_text(f"anon {usage - cache}\n{cache_key} {cache}\nfile {cache}\n")


ADDRESS_SPACE_TEXT = "under the process's address-space limit (ulimit -v, RLIMIT_AS)"


@pytest.mark.parametrize("limits, available, limit", [
    # system, RLIMIT_AS, RLIMIT_DATA, cgroup v2 job (limit, usage, reclaimable cache), cgroup v1
    ((20 * GB, None, None, ("max", GB, 0)), 20 * GB, "on the system"),
    ((20 * GB, 4 * GB, None, ("max", GB, 0)), 3 * GB, ADDRESS_SPACE_TEXT),  # 4 GB less the 1 GB mapped
    ((20 * GB, 4 * GB, 3 * GB, ("max", GB, 0)), 24 * GB // 10,  # 3 GB less the 0.6 GB of data
     "under the process's data-segment limit (ulimit -d, RLIMIT_DATA)"),
    ((20 * GB, 4 * GB, 3 * GB, (8 * GB, 7 * GB, GB // 2)), 15 * GB // 10,  # 8 GB less 7 GB held, 0.5 GB cache
     "under the memory limit of the process's control group (CGROUP/job_7/memory.max: a container's, a batch "
     "job's)"),
    ((20 * GB, None, None, ("max", GB, 0), (5 * GB, 4 * GB, GB)), 2 * GB,
     "under the memory limit of the process's control group (CGROUP/memory/batch/memory.limit_in_bytes: a "
     "container's, a batch job's)"),
    ((20 * GB, 2 * GB, None, (3 * GB, 4 * GB, 0)), 0,  # a group holding beyond its limit has no room
     "under the memory limit of the process's control group (CGROUP/job_7/memory.max: a container's, a batch "
     "job's)"),
])
def test_the_memory_available_is_the_least_the_system_and_the_process_s_limits_leave(
        limits, available, limit, monkeypatch, tmp_path):
    """Each source the least in turn; each limit counts less what is held under it: the process's virtual memory
    (RLIMIT_AS), its data segment (RLIMIT_DATA), the group's usage less its reclaimable page cache (a cgroup's,
    the job's group enclosing the process's own, which has no limit)."""
    from wingwatch.memory import available_memory, memory_limit

    _limited(monkeypatch, tmp_path, *limits)
    found = memory_limit()
    assert (found.available, found.limit.replace(str(tmp_path), "CGROUP")) == (available, limit)
    assert available_memory() == available


def test_a_run_beyond_a_limit_is_refused_naming_the_limit_to_raise(monkeypatch, tmp_path):
    simulation, _ = _sized("paper_no_wind", 1)
    peak = simulation.memory_estimate(1).peak
    _limited(monkeypatch, tmp_path, 20 * GB, GB + peak - 1, None, ("max", GB, 0))  # 1 byte short of the peak
    with pytest.raises(RecordMemoryError, match=rf"more than the .* of memory available "
                                                rf"{re.escape(ADDRESS_SPACE_TEXT)}: raise record_dt"):
        simulation.run()
    _limited(monkeypatch, tmp_path, 20 * GB, GB + peak, None, ("max", GB, 0))
    assert simulation.run()["f"].shape[0] == simulation.n_records


def _refuse_zeros(monkeypatch, shape: tuple[int, ...]) -> None:
    """np.zeros raises numpy's MemoryError for an array of ``shape``, as the system refusing its pages."""
    zeros = np.zeros

    def refusing(size, *args, **kwargs):
        if size == shape:
            raise MemoryError(f"Unable to allocate an array with shape {shape}")
        return zeros(size, *args, **kwargs)

    monkeypatch.setattr(np, "zeros", refusing)


def test_a_record_array_the_system_refuses_is_a_record_memory_error_naming_it(monkeypatch):
    """The estimate can fit and the allocation still fail: numpy's bare MemoryError named no variable and no
    remedy. Only the f array (its shape, one fault channel) is refused here, after x was allocated."""
    simulation, _ = _sized("paper_no_wind", 2)
    shape = (simulation.n_records, 2, simulation.topology.n_agents, simulation.estimator.model.n_faults)
    assert shape[-1] != simulation.estimator.model.n_states  # x's shape is another
    _refuse_zeros(monkeypatch, shape)
    size = 8 * np.prod(shape)  # bytes of float64
    with pytest.raises(RecordMemoryError) as raised:
        simulation.run(2, variables=["x", "f"])
    said = str(raised.value)
    assert said.startswith(f"the record array f of shape {shape} ({size / 1e3:.3g} kB) could not be allocated, "
                           "with ") and " of memory available " in said
    assert said.endswith("raise record_dt, record fewer variables (Simulation.run(variables=...), or "
                         "Simulation(record=...): a scenario's [simulation] record), or simulate fewer runs at a time")
    assert raised.value.__cause__ is None and raised.value.__suppress_context__


def test_the_command_names_a_record_array_the_system_refuses_and_the_keys_to_change(monkeypatch, tmp_path):
    path = tmp_path / "slim.toml"
    path.write_text(_scenario_text('["f", "f_hat"]'))
    simulation = _parsed('["f", "f_hat"]').build()
    shape = (simulation.n_records, 1, simulation.topology.n_agents, simulation.estimator.model.n_faults)
    _refuse_zeros(monkeypatch, shape)
    result = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "out"), "--quiet", "--no-figures"])
    said = " ".join(result.output.split())
    assert result.exit_code == 2 and "Traceback" not in said
    assert said.startswith(f"error: the record array f of shape {shape} (")
    assert ": raise [simulation] record_dt, record fewer variables ([simulation] record = [...], of f, f_hat)" in said


CHILD = """
import resource, sys, warnings

import psutil

import wingwatch.simulate
from wingwatch.errors import RecordMemoryError
from wingwatch.scenario import load_scenario


def built(duration):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_scenario("paper_no_wind").with_overrides(
            simulation={"duration": duration, "record_dt": 0.01}).build()


built(1.0).run()  # compiles the stepping code (numba, LLVM) before the limit: the room is for this run alone
simulation = built(2000.0)
room = int(sys.argv[1])
hard = resource.getrlimit(resource.RLIMIT_AS)[1]
limit = psutil.Process().memory_info().vms + room  # measured right before the limit is set
if hard != resource.RLIM_INFINITY and hard < limit:
    print(f"skip: the hard address-space limit {hard} B is below the {limit} B the test sets")
    sys.exit(0)
resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
try:
    simulation.run()
except RecordMemoryError as exc:
    print("refused:", exc)
wingwatch.simulate.check_memory = lambda *_: None  # the allocation itself, under the same limit
try:
    simulation.run()
except RecordMemoryError as exc:
    print("allocation:", exc)
"""

#: The child's address space beyond what it maps (bytes): room for Python's own allocations, and far below the
#: run's 289 MB peak (192 MB of records), so the check refuses the run and the allocation some record array.
CHILD_ROOM = 64 * 10 ** 6


@pytest.mark.skipif(sys.platform == "win32", reason="resource limits are POSIX")
def test_a_run_beyond_the_address_space_limit_is_refused_cleanly_in_a_limited_process():
    """Under ulimit -v the check passed (the system had 23.5 GB available) and numpy died with a bare MemoryError.
    The child limits its address space (keeping its hard limit) to CHILD_ROOM beyond what it maps once the
    stepping code is compiled: the run (289 MB at its peak) is refused by the check, and without the check a
    record array by the allocation, both naming the limit and what is left under it (less than CHILD_ROOM)."""
    import os
    import subprocess

    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    child = subprocess.run([sys.executable, "-c", CHILD, str(CHILD_ROOM)], capture_output=True, text=True,
                           env=env, timeout=300)
    assert child.returncode == 0 and "Traceback" not in child.stderr, child.stderr
    if child.stdout.startswith("skip: "):
        pytest.skip(child.stdout[len("skip: "):].strip())
    refused, allocation = child.stdout.splitlines()
    records = 200_000  # 2000 s every 0.01 s
    found = re.fullmatch(rf"refused: this run \({records} records x 1 run\(s\) x 4 UAVs\) needs 289 MB at its peak: "
                         rf".*, more than the (\d+(\.\d+)?) MB of memory available "
                         rf"{re.escape(ADDRESS_SPACE_TEXT)}: raise record_dt, .*", refused)
    assert found and float(found.group(1)) <= CHILD_ROOM / 1e6, refused
    found = re.match(rf"allocation: the record array \w+ of shape \({records}, 1, 4, (\d)\) \(([\d.]+) MB\) could "
                     r"not be allocated, with ([\d.]+) (k?B|MB) of memory available ", allocation)
    assert found, allocation
    assert float(found.group(2)) == pytest.approx(8 * records * 4 * int(found.group(1)) / 1e6, rel=1e-2)  # float64
    assert ADDRESS_SPACE_TEXT in allocation


def _large_formation(n_agents: int):
    """paper_no_wind on a random graph of ``n_agents`` UAVs, 2 s recorded every 0.1 s, input zero, with its
    health monitor; recording only L and F1 (``record_agents``). 2 s are budget-limited blocks from 2,000 UAVs
    on (BLOCK_ELEMENT_BUDGET), so the block buffers stay about the same between the two sizes measured."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scenario = load_scenario("paper_no_wind").with_overrides(
            topology={"family": "random", "n_agents": n_agents}, control={"source": "zero"},
            simulation={"duration": 2.0, "record_dt": 0.1, "record_agents": ["L", "F1"]})
        return scenario.build()


def _traced_peak(simulation) -> int:
    """The tracemalloc peak (bytes: numpy's and Python's allocations, deterministic) of a run of ``simulation``."""
    import tracemalloc

    tracemalloc.start()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            simulation.run()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


#: The sizes of formation measured, and how far above the traced peak the estimate may be (it sums what is held
#: at different moments of a block: the block's inputs with the kernel's workspace, the fault scale's samples).
LARGE_FORMATIONS = (2000, 6000)
ESTIMATE_FACTOR = 2.5


@pytest.fixture(scope="module")
def large_formation_peaks():
    """(estimate, traced peak) of a run recording L and F1 and of one recording every UAV, at each size."""
    _sized("paper_no_wind", 1, duration=0.5)[0].run()  # the kernel compiled, and loaded, before tracing
    peaks = {}
    for n_agents in LARGE_FORMATIONS:
        some = _large_formation(n_agents)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            every = dataclasses.replace(some, record_agents=None)
        for label, simulation in (("record_agents", some), ("all", every)):
            peaks[label, n_agents] = simulation.memory_estimate(1).peak, _traced_peak(simulation)
    return peaks


@pytest.mark.parametrize("recorded", ["record_agents", "all"])
@pytest.mark.parametrize("n_agents", LARGE_FORMATIONS)
def test_the_estimate_bounds_the_traced_peak_of_a_large_formation(large_formation_peaks, recorded, n_agents):
    """What a run holds of every UAV, recorded or not, is counted: before, the round-off's fault scale sampled
    all 1001 times of every UAV at once (16 kB a UAV, uncounted), so that a 20,000-UAV run recording 3 UAVs
    grew by 0.41 GB against an estimate of 54 MB."""
    estimate, traced = large_formation_peaks[recorded, n_agents]
    assert traced <= estimate <= ESTIMATE_FACTOR * traced


@pytest.mark.parametrize("recorded", ["record_agents", "all"])
def test_the_estimate_grows_with_the_formation_as_the_traced_peak_does(large_formation_peaks, recorded):
    """Bytes a UAV: the estimate's slope between the two sizes is the measured one's, to a factor 2 (the kernel's
    workspace and the fault scale's samples are not held at once)."""
    (small_estimate, small), (large_estimate, large) = (large_formation_peaks[recorded, n]
                                                        for n in LARGE_FORMATIONS)
    span = LARGE_FORMATIONS[1] - LARGE_FORMATIONS[0]
    measured, estimated = (large - small) / span, (large_estimate - small_estimate) / span
    assert measured <= estimated <= 2 * measured


def _wide_text(record_agents: str = "") -> str:
    """A 12-UAV random formation without wind, every UAV recorded unless ``record_agents`` (a TOML line) says."""
    return (f'name = "wide"\nseed = 3\n[simulation]\nduration = 20.0\nrecord_dt = 0.05\n{record_agents}\n'
            '[topology]\nfamily = "random"\nn_agents = 12\n'
            '[[faults]]\nagent = "F1"\nkind = "step"\namplitude = 2.0\nonset = 5.0\n'
            '[disturbances.wind]\nenabled = false\n[health]\n[control]\nsource = "zero"\n')


def _wide(record_agents: str = ""):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return parse_scenario(tomllib.loads(_wide_text(record_agents))).build()


def _short_of_memory(monkeypatch, available: int) -> None:
    import psutil

    monkeypatch.setattr(psutil, "virtual_memory", lambda: collections.namedtuple("memory", "available")(available))


#: The variables a run without wind and without the flight layer records, in the results' order.
WINDLESS = "x, x_hat, f, f_hat, d, u, u_cmd, y, residual"


def test_the_command_s_refusal_names_record_agents_with_what_the_leader_alone_needs(monkeypatch, tmp_path):
    """The documented tool for a large formation was never named, and wind_speed was offered to drop without wind.
    The leader's peak is the command's estimate of the same scenario recording L only, the saving its difference
    from the command's estimate recording all."""
    path = tmp_path / "wide.toml"
    path.write_text(_wide_text())
    leader_only = command_memory(_wide('record_agents = ["L"]'), 1, True).peak
    saved = command_memory(_wide(), 1, True).peak - leader_only  # 11 UAVs' records: kB
    _short_of_memory(monkeypatch, 1000)
    result = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    said = " ".join(result.output.split())
    assert result.exit_code == 2 and "Traceback" not in said
    assert said.endswith(f"of memory available on the system: raise [simulation] record_dt, record fewer variables "
                         f"([simulation] record = [...], of {WINDLESS}), record fewer UAVs ([simulation] "
                         f'record_agents = ["L", ...]: with only the leader L recorded the run needs '
                         f"{leader_only / 1e6:.3g} MB at its peak, {saved / 1e3:.3g} kB less), or lower "
                         "[simulation] runs or duration")


def test_the_command_s_refusal_leaves_record_agents_out_where_it_is_used(monkeypatch, tmp_path):
    path = tmp_path / "wide.toml"
    path.write_text(_wide_text('record_agents = ["L", "F1"]'))
    _short_of_memory(monkeypatch, 1000)
    result = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    said = " ".join(result.output.split())
    assert result.exit_code == 2 and "record_agents" not in said
    assert said.endswith(f"on the system: raise [simulation] record_dt, record fewer variables ([simulation] record "
                         f"= [...], of {WINDLESS}), or lower [simulation] runs or duration")


def test_the_four_uav_formation_is_not_told_of_record_agents(monkeypatch, tmp_path):
    """The paper's formation (FEW_UAVS) records few enough UAVs; without wind, wind_speed is not offered."""
    path = tmp_path / "slim.toml"
    path.write_text(_wide_text().replace('family = "random"\nn_agents = 12\n', ""))
    _short_of_memory(monkeypatch, 1000)
    result = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "out"), "--quiet", "--no-figures"])
    said = " ".join(result.output.split())
    assert result.exit_code == 2 and said.endswith(
        f"on the system: raise [simulation] record_dt, record fewer variables ([simulation] record = [...], of "
        f"{WINDLESS}), or lower [simulation] runs or duration")


def test_a_refused_run_names_record_agents_from_python_with_what_the_leader_alone_needs(monkeypatch):
    simulation = _wide()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        leader_only = dataclasses.replace(simulation, record_agents=["L"]).memory_estimate(1).peak
    saved = simulation.memory_estimate(1).peak - leader_only
    _short_of_memory(monkeypatch, 1000)
    with pytest.raises(RecordMemoryError) as raised:
        simulation.run()
    assert str(raised.value).endswith(
        "on the system: raise record_dt, record fewer variables (Simulation.run(variables=...), or "
        "Simulation(record=...): a scenario's [simulation] record), record fewer UAVs "
        "(Simulation(record_agents=[...]): a scenario's [simulation] record_agents; with only the leader recorded the "
        f"run needs "
        f"{leader_only / 1e6:.3g} MB at its peak, {saved / 1e3:.3g} kB less), or simulate fewer runs at a time")
