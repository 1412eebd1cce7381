"""Regenerate the figures and the paper comparison of docs/flight.md.

Run:  PYTHONPATH=src python docs/figures/make_flight_figures.py

The paper's four UAVs (our diamond geometry), PNG gain N = 3.0, followers
starting 22 m off their slots, the leader flying straight for 100 s and
then turning at 2 deg/s; F1's actuator locks in place at 60 s, on the straight leg.
Once without wind, once with the paper's wind model (Table 2, shared by
all UAVs, blowing towards +Y), seed 0, 400 s at dt = 0.01 s.
"""

from pathlib import Path

from wingwatch.actuators import ActuatorFailure
from wingwatch.flight import FlightConfig
from wingwatch.flight.metrics import flight_metrics, paper_control_comparison
from wingwatch.flight.plots import write_flight_figures
from wingwatch.presets import paper_estimator
from wingwatch.signals import DisturbanceModel, FaultSchedule, WindModel
from wingwatch.simulate import Simulation
from wingwatch.topology import Topology

HERE = Path(__file__).parent


def run(wind: WindModel | None):
    flight = FlightConfig(initial_offset=(-20.0, 10.0),
                          leader_path={"kind": "turn", "turn_rate_deg_s": 2.0, "turn_start": 100.0})
    sim = Simulation(paper_estimator(), Topology.paper_both_way(), FaultSchedule(4, 1),
                     DisturbanceModel(1, wind=wind),
                     actuator_failures={1: [ActuatorFailure("lock_in_place", onset=60.0)]},
                     control=flight.build(4), duration=400.0, dt=0.01, record_dt=0.1, seed=0)
    return sim.run()


def main() -> None:
    metrics = {}
    for label, wind in (("no_wind", None), ("wind", WindModel(direction_deg=90.0))):
        ds = run(wind)
        metrics[label] = flight_metrics(ds)
        for path in write_flight_figures(ds, HERE / label):
            if path.suffix == ".pdf":
                path.unlink()  # keep the repository small: PNG only here
    print(paper_control_comparison(metrics["no_wind"], metrics["wind"]))
    for label, m in metrics.items():
        print(f"\n{label}: closest approach {m['closest_approach']['distance_m']:.1f} m "
              f"({' and '.join(m['closest_approach']['pair'])} at {m['closest_approach']['time_s']:.1f} s)")
        for name, a in m["agents"].items():
            print(f"  {name}: RMSE {a['slot_rmse_m']:.2f} m, settled {a['settling_time_s']:.1f} s, "
                  f"peak |u| {a['peak_control_mps2']:.2f} m/s^2, u converged {a['control_convergence_time_s']:.1f} s")


if __name__ == "__main__":
    main()
