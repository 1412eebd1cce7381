"""The detection metrics of docs/metrics.md written out from a results file's event table, one run and UAV at a time.

An independent reading of the definitions for the tests: it shares no code with wingwatch.detection.
"""

import math
import re

#: An isolation event's detail as the health monitor writes it: the channel named, then J / J_th.
ISOLATION = re.compile(r"^actuator fault on channel (?P<channel>.+) \(J / J_th = [^()]*\)$")

#: A detection event's note of the crosstalk rule's hold (docs/failures.md), the seconds held.
HELD = re.compile(r"; held (?P<seconds>[0-9.e+-]+) s by crosstalk")


def _events(ds, run):
    """(time, agent, kind, detail) of run ``run``, in the table's order."""
    rows = zip(ds.event_time.values, ds.event_run.values, ds.event_agent.values, ds.event_kind.values,
               ds.event_detail.values)
    return [(float(t), str(a), str(k), str(d)) for t, r, a, k, d in rows if int(r) == run]


def _named(events, agent, t):
    """The channels the isolation events of ``agent`` at ``t`` name."""
    found = set()
    for time, who, kind, detail in events:
        match = ISOLATION.match(detail)
        if who == agent and kind == "isolation" and time == t and match:
            found.add(match["channel"])
    return found


def _held(events, agent, t):
    """The seconds the crosstalk rule held the detection of ``agent`` at ``t``, as its detail says (0: none)."""
    for time, who, kind, detail in events:
        if who == agent and kind == "detection" and time == t and (match := HELD.search(detail)):
            return float(match["seconds"])
    return 0.0


def detection_by_hand(ds, run=0):
    """{agent: {metric: value}} of run ``run`` of results ``ds`` (a batch or one run)."""
    events = _events(ds, run)
    departures = ds["departure_time"].sel(run=run) if "run" in ds["departure_time"].dims else ds["departure_time"]
    last = float(ds["health_time"].values[-1]) if "health_time" in ds else ds.attrs["duration"]
    out = {}
    for agent, end in zip(ds["agent"].values.tolist(), departures.values.tolist()):
        channels = dict(zip(ds["fault"].values.tolist(), ds["fault_onset"].sel(agent=agent).values.reshape(-1)))
        onset = min(channels.values())
        mine = [(t, k) for t, a, k, _ in events if a == agent and t < end]
        detections = sorted(t for t, k in mine if k == "detection")
        recoveries = sorted(t for t, k in mine if k == "recovery")
        false = [t for t in detections if t < onset]
        faulty = bool(onset < end and onset <= last)
        standing = bool(false) and not any(false[-1] < t <= onset for t in recoveries)
        judged = ([(false[-1], onset)] if standing and faulty else []) + [(t, t) for t in detections if t >= onset]

        def started(at):
            return {name for name, start in channels.items() if start <= at}

        out[agent] = {"faulty": faulty, "detected": bool(judged),
                      "detection_delay": judged[0][1] - onset if judged else math.nan,
                      "crosstalk_hold": (0.0 if judged[0][0] < onset else min(_held(events, agent, judged[0][0]),
                                                                              judged[0][1] - onset))
                      if judged else math.nan,
                      "isolated": bool(judged) and bool(_named(events, agent, judged[0][0])) and
                      _named(events, agent, judged[0][0]) == started(judged[0][1]),
                      "wrong_isolations": sum(bool(_named(events, agent, t) - started(at)) for t, at in judged),
                      "false_alarms": len(false), "first_false_alarm": false[0] if false else math.nan}
    return out
