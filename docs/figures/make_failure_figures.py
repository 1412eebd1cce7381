"""Figures of docs/failures.md, from the shipped scenarios.

Reproduce with:  python docs/figures/make_failure_figures.py
"""

from pathlib import Path

from wingwatch.flight.plots import write_flight_figures
from wingwatch.plots import plot_faults, plot_health_timeline
from wingwatch.scenario import BUILTIN_SCENARIOS, load_scenario

OUT = Path(__file__).resolve().parent / "failures"


def save(fig, name: str) -> None:
    fig.savefig(OUT / f"{name}.png", dpi=110)


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    for name in ("comf_follower2", "multi_fault", "collision"):
        if name not in BUILTIN_SCENARIOS:
            continue
        ds = load_scenario(name).build().run()
        if "health" in ds:
            save(plot_health_timeline(ds), f"{name}_health")
        save(plot_faults(ds, f"Faults and estimates: {name}"), f"{name}_faults")
        for path in write_flight_figures(ds, OUT / "tmp"):
            if path.suffix == ".png" and "trajector" in path.name:
                path.replace(OUT / f"{name}_trajectories.png")
    for leftover in (OUT / "tmp").glob("*"):
        leftover.unlink()
    (OUT / "tmp").rmdir()


if __name__ == "__main__":
    main()
