"""The flight figures and the animation: what they draw, checked against the recorded flight."""

import json
import math
import re
import shutil
from collections.abc import Sequence

import numpy as np
import xarray as xr
import pytest
from PIL import Image
from scipy.spatial.distance import pdist, squareform

from wingwatch.errors import ScenarioError
from wingwatch.flight import plots as fp
from wingwatch.plots import NUMERICAL_ZERO
from wingwatch.scenario import load_scenario

#: F1's actuator locks at 6 s, F3's receiver fails 8-12 s, F2's transceiver fails for good at 15 s (it
#: leaves); the leader turns from 4 s; collision handling on with distances unlike the defaults.
SCENARIO = """
name = "flight_plots"
seed = 3
[simulation]
duration = 24.0
dt = 0.01
record_dt = 0.05
[model]
preset = "paper"
[topology]
preset = "paper_both_way"
[estimator]
gains = "paper"
[[actuator_failures]]
agent = "F1"
kind = "lock_in_place"
onset = 6.0
[[communication_failures]]
agent = "F3"
kind = "receiver"
start = 8.0
end = 12.0
[[communication_failures]]
agent = "F2"
kind = "transceiver"
start = 15.0
[control]
source = "flight"
[flight]
initial_offset = [-20.0, 10.0]
[flight.leader_path]
kind = "turn"
turn_rate_deg_s = 3.0
turn_start = 4.0
[flight.collision]
enabled = true
r_min = 7.0
r_desire = 18.0
r_max = 45.0
avoidance_gain = 10.0
radius = 1.2
"""


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    path = tmp_path_factory.mktemp("scenario") / "flight_plots.toml"
    path.write_text(SCENARIO, encoding="utf-8")
    return load_scenario(path).build().run()


def positions(ds):
    """(time, agent, 2) ground positions."""
    return np.stack([ds["pos_x"].transpose("time", "agent").values, ds["pos_y"].transpose("time", "agent").values],
                    axis=-1)


def record(ds, t):
    return int(np.argmin(np.abs(ds["time"].values - t)))


def by_gid(ax, gid):
    found = [artist for artist in ax.get_children() if artist.get_gid() == gid]
    assert len(found) == 1, (gid, found)
    return found[0]


def test_the_figures_written_and_control_inputs_left_to_figs_17_18(flight, tmp_path):
    paths = fp.write_flight_figures(flight, tmp_path)
    assert sorted(p.name for p in paths) == sorted(f"flight_{s}.{e}" for s in ("trajectories", "slot_errors",
                                                                                "separation") for e in ("png", "pdf"))
    assert [job.name for job in fp.flight_figure_jobs("run", tmp_path)] == ["flight_trajectories",
                                                                             "flight_slot_errors"]
    no_collision = flight.drop_vars(["nearest_distance", "reward"])
    assert "flight_separation" not in [job.name for job in fp.flight_figure_jobs("run", tmp_path, 0, no_collision)]


def test_uav_status_follows_the_events(flight):
    status = fp.uav_status(flight)
    codes = dict(zip(fp.STATUS_MARKERS, range(4)))

    def at(agent, t):
        return int(status.sel(agent=agent).values[record(flight, t)])

    assert status.attrs["flag_meanings"] == "in_formation link_lost faulty departed"
    assert [at("F1", t) for t in (5.9, 6.0, 20.0)] == [codes["in formation"], codes["faulty"], codes["faulty"]]
    assert [at("F3", t) for t in (7.95, 8.0, 11.95, 12.0)] == [0, codes["link lost"], codes["link lost"], 0]
    assert [at("F2", t) for t in (14.95, 15.0, 24.0)] == [0, codes["departed"], codes["departed"]]  # lost, and left
    assert np.all(status.sel(agent="L").values == 0)


def test_track_markers_sit_where_each_status_begins(flight):
    fig = fp.plot_trajectories(flight)
    track = fig.axes[0]
    assert (track.get_xlabel(), track.get_ylabel()) == ("ground position x (m)", "ground position y (m)")
    xy = positions(flight)
    for gid, agent, t, marker in (("departure F2", 2, float(flight["departure_time"].sel(agent="F2")), "^"),
                                  ("fault onset F1", 1, 6.0, "X"), ("link lost F3", 3, 8.0, "s"),
                                  ("link restored F3", 3, 12.0, "s"), ("start L", 0, 0.0, "o")):
        mark = by_gid(track, gid)
        assert mark.get_marker() == marker
        np.testing.assert_allclose(np.ravel(mark.get_data()), xy[record(flight, t), agent])
    assert by_gid(track, "link restored F3").get_markerfacecolor() == "white"  # hollow
    legend = [text.get_text() for text in fig.legends[0].get_texts()]
    assert legend[:4] == ["L", "F1: fault at 6 s", "F2", "F3"]
    assert {"start / in formation", "link lost", "link restored", "fault onset / faulty", "departure / departed",
            "slot (panels)"} <= set(legend)
    assert "flight_plots, seed 3" in fig.get_suptitle()
    # zoomed to the data: the tracks fill the longer axis to within the 8 % margin
    span = max(np.ptp(xy[..., 0]), np.ptp(xy[..., 1]))
    assert max(np.ptp(track.get_xlim()), np.ptp(track.get_ylim())) == pytest.approx(1.08 * span)


def test_formation_panels_show_the_uavs_and_slots_in_the_leaders_frame(flight):
    fig = fp.plot_trajectories(flight, snapshots=[10.0, 20.0])
    panels = fig.axes[1:3]
    for ax, t in zip(panels, (10.0, 20.0)):
        k = record(flight, t)
        assert ax.get_title() == f"({1 + (t > 10)}) t = {t:.2f} s"  # to the decimals of the 0.05 s record step
        p = positions(flight)[k]
        psi = float(flight["heading"].sel(agent="L").values[k])
        ahead = (p - p[0]) @ np.array([math.cos(psi), math.sin(psi)])
        right = (p - p[0]) @ np.array([math.sin(psi), -math.cos(psi)])
        status = fp.uav_status(flight).values[k]
        for code, name in enumerate(fp.STATUS_MARKERS):
            np.testing.assert_allclose(by_gid(ax, name).get_offsets(), np.column_stack([right, ahead])[status == code],
                                       atol=1e-9)
        slots = p + np.stack([flight["slot_error_x"].values[k], flight["slot_error_y"].values[k]], axis=-1)
        followers = np.isfinite(slots).all(axis=1) & (np.arange(4) > 0)
        slot_right = ((slots - p[0]) @ np.array([math.sin(psi), -math.cos(psi)]))[followers]
        np.testing.assert_allclose(by_gid(ax, "slots").get_offsets()[:, 0], slot_right, atol=1e-9)
    last = panels[1]
    assert by_gid(last, "departed").get_offsets().shape == (1, 2)  # F2, gone at 15 s, with no slot
    assert by_gid(last, "slots").get_offsets().shape == (2, 2)


def test_snapshot_times_read_to_the_record_steps_decimals(flight):
    """collision's snapshots read "t = 20 s", "39.99 s", "59.99 s"; all now have the decimals of the record
    step (here 0.05 s: two)."""
    times = flight["time"].values
    assert np.median(np.diff(times)) == pytest.approx(0.05)
    fig = fp.plot_trajectories(flight, snapshots=[8.0, 16.0, float(times[-1])])
    titles = [ax.get_title() for ax in fig.axes[1:4]]
    assert titles == [f"(1) t = {8.0:.2f} s", f"(2) t = {16.0:.2f} s", f"(3) t = {times[-1]:.2f} s"]
    assert titles[0] == "(1) t = 8.00 s"


def test_formation_panels_share_their_axes_and_point_to_a_uav_off_view(flight):
    """The panels of a flight whose F2 leaves had the limits of each snapshot's slots: the panel after the
    departure lost F2's slot and so showed another x-range than the one before. They now share one view, and a
    UAV outside it gets an arrow in its colour at the panel's edge, pointing towards it."""
    far = flight.copy(deep=True)  # F2, gone at 15 s, 300 m further out by 24 s (comf_follower2's is 1.1 km away)
    far["pos_x"].loc[{"agent": "F2"}] = far["pos_x"].sel(agent="F2") + np.clip(far["time"] - 15.0, 0.0, None) * 33.0
    flight = far
    fig = fp.plot_trajectories(flight, snapshots=[10.0, 24.0])
    panels = fig.axes[1:3]
    assert panels[0].get_xlim() == panels[1].get_xlim() and panels[0].get_ylim() == panels[1].get_ylim()
    k = record(flight, 24.0)
    p = positions(flight)[k]
    psi = float(flight["heading"].sel(agent="L").values[k])
    f2 = np.array([(p[2] - p[0]) @ np.array([math.sin(psi), -math.cos(psi)]),
                   (p[2] - p[0]) @ np.array([math.cos(psi), math.sin(psi)])])
    (x0, x1), (y0, y1) = panels[1].get_xlim(), panels[1].get_ylim()
    assert not (x0 <= f2[0] <= x1 and y0 <= f2[1] <= y1), "the fixture's F2 should have flown off view by 24 s"
    # comf_follower2's F2, just off view, was drawn as half a triangle at the edge: now drawn whole or not at all
    statuses = [c for c in panels[1].collections if c.get_gid() in fp.STATUS_MARKERS]
    shown = np.vstack([c.get_offsets() for c in statuses])
    shown = shown[np.isfinite(shown).all(axis=1)]
    assert shown.shape[0] == flight.sizes["agent"] - 1 and not np.any(np.all(np.isclose(shown, f2), axis=1))
    assert all(not c.get_clip_on() for c in statuses)  # one at the edge whole
    arrow = by_gid(panels[1], "off view F2")
    head, tail = np.array(arrow.xy), np.array(arrow.xyann)
    assert x0 - 1e-9 <= head[0] <= x1 + 1e-9 and y0 - 1e-9 <= head[1] <= y1 + 1e-9  # at the edge
    assert min(head[0] - x0, x1 - head[0], head[1] - y0, y1 - head[1]) == pytest.approx(0.0, abs=1e-9)
    direction = (head - tail) / np.linalg.norm(head - tail)
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
    np.testing.assert_allclose(direction, (f2 - centre) / np.linalg.norm(f2 - centre), atol=1e-9)
    assert any(text.get_text().startswith("off view: F2") for text in panels[1].texts)
    assert not [a for a in panels[0].get_children() if str(a.get_gid()).startswith("off view")]


def test_slot_error_log_panel_masks_zero_errors(flight):
    fig = fp.plot_slot_errors(flight)
    top, bottom = fig.axes[:2]
    error = np.hypot(flight["slot_error_x"].values, flight["slot_error_y"].values)  # (time, agent)
    leader = bottom.get_lines()[0]
    assert (error[:, 0] == 0).sum() >= 2, "the fixture should start with the leader exactly on its path"
    values = np.asarray(leader.get_ydata(), dtype=float)
    assert np.all(np.isnan(values[error[:, 0] < NUMERICAL_ZERO]))  # left out, not clamped: zero and round-off
    resolved = error[:, 0] >= NUMERICAL_ZERO
    np.testing.assert_array_equal(values[resolved], error[resolved, 0])
    assert not np.any(np.isclose(values, 1e-4))
    np.testing.assert_array_equal(top.get_lines()[0].get_ydata(), error[:, 0])
    labels = [line.get_label() for line in top.get_lines()[:4]]
    assert labels == ["L: path error", "F1: fault at 6 s", "F2", "F3"]
    styles = {(line.get_color(), str(line.get_linestyle()), line.get_marker()) for line in top.get_lines()[:4]}
    assert len(styles) == 4  # coinciding followers stay apart
    marks = {(round(float(line.get_xdata()[0]), 6), line.get_linestyle(), line.get_label())
             for line in top.get_lines()[4:]}
    assert (6.0, "--", "fault onset") in marks
    assert {(8.0, ":"), (12.0, ":"), (15.0, ":")} <= {(t, dash) for t, dash, _ in marks}
    from wingwatch.plots import MARK_STYLE

    assert all(line.get_color() == MARK_STYLE[line.get_label()]["color"] for line in top.get_lines()[4:])  # as in
    # the paper figures: a detection is told apart from the other events there too
    texts = [text.get_text() for text in top.texts]
    assert "F1 fault" in texts and "F3 link loss" in texts and "F2 link loss, departure" in texts
    assert "$|e_F|$" in top.get_ylabel() and "flight_plots, seed 3" in fig.get_suptitle()


def test_slot_error_log_panel_draws_no_round_off(flight):
    """collision's slot errors: the leader's path error and F3's, 1e-10 to 1e-12 m, were drawn as curves, and
    stretched the log axis from 1e-12 to 1e2, the errors squeezed into its top quarter. By the rule of the fault
    panels, values below NUMERICAL_ZERO are not drawn, the axis starts there, and a UAV whose error is round-off
    throughout is named as such."""
    error = np.hypot(flight["slot_error_x"].values, flight["slot_error_y"].values)  # (time, agent)
    assert np.any((error[:, 0] > 0) & (error[:, 0] < NUMERICAL_ZERO)), "the leader's error should reach round-off"
    tiny = flight.copy(deep=True)
    for name in ("slot_error_x", "slot_error_y"):  # the leader's error round-off throughout, as in collision
        tiny[name][:, 0] = 1e-11 * np.sign(tiny[name].values[:, 0])
    for ds, zero in ((flight, []), (tiny, ["L"])):
        bottom = fp.plot_slot_errors(ds).get_axes()[1]
        drawn = np.concatenate([np.asarray(line.get_ydata(), dtype=float) for line in bottom.get_lines()[:4]])
        assert np.nanmin(drawn) >= NUMERICAL_ZERO
        assert bottom.get_ylim()[0] == pytest.approx(NUMERICAL_ZERO)
        notes = [text.get_text() for text in bottom.texts if "round-off" in text.get_text()]
        assert notes == ([f"L: zero to round-off (all |values| < {NUMERICAL_ZERO:.0e})"] if zero else []), notes
    assert np.all(np.isnan(np.asarray(bottom.get_lines()[0].get_ydata(), dtype=float)))


def test_round_off_note_is_not_struck_through_by_the_event_lines(flight):
    """comf_follower2: "L: zero to round-off" at the bottom left was crossed by the event lines at 10 and 20 s.
    It now lies in a white box over them."""
    from matplotlib.colors import to_rgba

    tiny = flight.copy(deep=True)
    for name in ("slot_error_x", "slot_error_y"):
        tiny[name][:, 0] = 0.0
    fig = fp.plot_slot_errors(tiny)
    bottom = fig.get_axes()[1]
    (note,) = [text for text in bottom.texts if "round-off" in text.get_text()]
    fig.canvas.draw()
    box = note.get_window_extent()
    crossing = [line for line in bottom.get_lines() if len(line.get_xdata()) == 2
                and box.x0 < bottom.transData.transform((float(line.get_xdata()[0]), 1.0))[0] < box.x1]
    assert crossing, "the fixture's event lines at 6 and 8 s should run through the note"
    patch = note.get_bbox_patch()
    assert patch is not None and to_rgba(patch.get_facecolor())[:3] == (1.0, 1.0, 1.0) and patch.get_alpha() >= 0.85
    assert note.get_zorder() > max(line.get_zorder() for line in crossing)


def test_slot_error_log_axis_fits_errors_far_above_round_off(flight):
    """multi_fault's and the paper's slot errors, 1e-4 to 1e2 m after an exact zero at the start (the UAVs start
    in their slots), had a log axis down to NUMERICAL_ZERO, 5-6 empty decades, though no line was left out there.
    The axis now fits the errors drawn, and starts at the floor only when round-off (above 0) is left out."""
    far = flight.copy(deep=True)
    error = np.hypot(flight["slot_error_x"].values, flight["slot_error_y"].values)
    lifted = np.where(error > 0, np.maximum(error, 1e-3) / np.where(error > 0, error, 1.0), 0.0)
    for name in ("slot_error_x", "slot_error_y"):  # each error at least 1e-3 m, the exact zeros kept
        far[name] = far[name] * lifted
    kept = np.hypot(far["slot_error_x"].values, far["slot_error_y"].values)
    assert np.any(kept == 0) and np.nanmin(kept[kept > 0]) == pytest.approx(1e-3)
    bottom = fp.plot_slot_errors(far).get_axes()[1]
    assert 1e-4 < bottom.get_ylim()[0] <= 1e-3
    assert not [text for text in bottom.texts if "round-off" in text.get_text()]
    near = far.copy(deep=True)
    near["slot_error_x"][5, 1], near["slot_error_y"][5, 1] = 3e-10, 4e-10  # one error of 5e-10 m: round-off
    assert fp.plot_slot_errors(near).get_axes()[1].get_ylim()[0] == pytest.approx(NUMERICAL_ZERO)


def test_separation_figure_against_distances_from_the_positions(flight):
    """The distances to the nearest UAV, from the positions, and the rewards, each up to the UAV's departure: F2,
    gone at 15 s, had its reward drawn at 1 for the rest of the run; nothing of it is drawn after it left."""
    fig = fp.plot_separation(flight)
    top, bottom = fig.axes[:2]
    xy = positions(flight)
    distances = np.array([squareform(pdist(p)) for p in xy])  # (time, agent, agent)
    distances[:, np.arange(4), np.arange(4)] = np.inf
    nearest = distances.min(axis=2)
    nearest[nearest > 45.0] = np.nan  # no neighbour within r_max
    assert np.isnan(nearest[:, 0]).any() and np.isfinite(nearest[:, 0]).any()
    gone = flight["time"].values >= 15.0  # F2's transceiver fails for good
    assert flight["departure_time"].sel(agent="F2") == pytest.approx(15.0)
    nearest[gone, 2] = np.nan
    for j, name in enumerate(["L", "F1", "F2", "F3"]):
        reward = flight["reward"].sel(agent=name).values.copy()
        reward[gone & (name == "F2")] = np.nan
        np.testing.assert_allclose(by_gid(top, f"distance {name}").get_ydata(), nearest[:, j], rtol=1e-12)
        np.testing.assert_array_equal(by_gid(bottom, f"reward {name}").get_ydata(), reward)
    assert np.isfinite(flight["reward"].sel(agent="F2").values[gone]).all()  # recorded, and not drawn
    for gid, value in (("r_min", 7.0), ("r_desire", 18.0), ("r_max", 45.0), ("contact", 2.4)):
        np.testing.assert_allclose(by_gid(top, gid).get_ydata(), [value, value])
    k, j = np.unravel_index(np.nanargmin(nearest), nearest.shape)
    assert top.get_title().startswith(f"closest approach {nearest[k, j]:.2f} m at {flight['time'].values[k]:.2f} s")


@pytest.mark.parametrize("size", ["page", "column"])
def test_the_separation_figures_y_labels_keep_to_their_panels_at_every_size(flight, size):
    """At column size, "distance to nearest UAV (m)" (139 px) was taller than its panel (123 px) and ran down to
    5 px above "collision reward": the two read as one label. Each label's box, as drawn, lies within the height
    of its own panel, and the two are apart (tests/_text_fit.y_label_clashes); the distance label is the whole
    text, on two lines at column size."""
    from _text_fit import y_label_clashes

    from wingwatch.plots import figure_settings

    with figure_settings(size=size):
        fig = fp.plot_separation(flight)
        assert y_label_clashes(fig) == []
    top, bottom = fig.axes[:2]
    assert " ".join(top.get_ylabel().split()) == "distance to nearest UAV (m)"
    assert bottom.get_ylabel() == "collision reward"
    # one column of labels: their edges towards the panels at one x, whatever the width of each panel's ticks
    assert top.yaxis.label.get_window_extent().x1 == pytest.approx(bottom.yaxis.label.get_window_extent().x1, abs=1)


@pytest.mark.parametrize("size", ["page", "column"])
@pytest.mark.parametrize("draw", [fp.plot_separation, fp.plot_trajectories, fp.plot_slot_errors])
def test_the_flight_figures_titles_lie_inside_the_figure_at_every_size(flight, draw, size):
    """The separation figure's subtitle, "closest approach 11.84 m at 22.70 s (F2, F3); no line: no UAV within
    r_max" at 9 pt, ran from -87 to 369 px of a 350 px column-wide figure. What a gap in a line means is now a
    legend entry, and every title (the figure's, the panels') is measured inside the figure as drawn."""
    from _text_fit import titles_outside

    from wingwatch.plots import figure_settings

    with figure_settings(size=size):
        fig = draw(flight)
        assert titles_outside(fig) == []
    if draw is fp.plot_separation:
        (legend,) = fig.legends
        assert fp.SEPARATION_GAPS in [text.get_text() for text in legend.get_texts()]
        assert fig.axes[0].get_title().endswith("(F2, F3)")  # the pair, and no more, in the subtitle


@pytest.fixture(scope="module")
def all_left(tmp_path_factory):
    """The fixture's flight with every follower's transceiver failing for good at 10 s: all of them leave."""
    text = SCENARIO.replace('kind = "receiver"\nstart = 8.0\nend = 12.0', 'kind = "transceiver"\nstart = 10.0')
    text = text.replace('start = 15.0', 'start = 10.0') + '[[communication_failures]]\nagent = "F1"\n' \
        'kind = "transceiver"\nstart = 10.0\n'
    path = tmp_path_factory.mktemp("scenario") / "all_left.toml"
    path.write_text(text.replace('name = "flight_plots"', 'name = "all_left"'), encoding="utf-8")
    ds = load_scenario(path).build().run()
    np.testing.assert_array_equal(ds["departure_time"].values, [np.inf, 10.0, 10.0, 10.0])
    return ds


@pytest.mark.parametrize("size", ["page", "column"])
@pytest.mark.parametrize("draw", [fp.plot_separation, fp.plot_trajectories])
@pytest.mark.parametrize("case", ["flight", "all_left"])
def test_no_text_of_a_flight_figure_leaves_the_figure_or_covers_another(flight, all_left, case, draw, size):
    """Every text drawn (titles, axis and tick labels, the levels' labels, the off-view notes, the legend), by its
    rendered box, at both sizes: "r_min = 5 m" printed over "contact 2r = 3 m", and when every follower had left
    the notes "off view: F1 44 m, F2 44 m, F3 62 m" ran past their panels into the next and out of the figure."""
    from _text_fit import overlapping_texts, texts_outside

    from wingwatch.plots import figure_settings

    with figure_settings(size=size):
        fig = draw({"flight": flight, "all_left": all_left}[case])
        assert texts_outside(fig) == []
        assert overlapping_texts(fig) == []
    if draw is fp.plot_trajectories and case == "all_left":
        notes = [text for ax in fig.axes[1:] for text in ax.texts if text.get_gid() == "off view"]
        assert notes and all(text.get_text().startswith("off view: ") or text.get_text().startswith("off view:\n")
                             for text in notes)


def test_formation_panels_show_the_formation_flown_when_every_follower_has_left(all_left):
    """With no slot left at any snapshot, the panels showed 10 m round the leader and only arrows: they now span
    the slots the followers flew (here the start's, from the positions and slot errors in the leader's frame)."""
    fig = fp.plot_trajectories(all_left, snapshots=[12.0, 20.0])
    p, e = positions(all_left)[0], np.stack([all_left[f"slot_error_{c}"].values[0] for c in "xy"], axis=-1)
    psi = float(all_left["heading"].sel(agent="L").values[0])
    slots = (p + e - p[0]) @ np.array([[math.sin(psi), math.cos(psi)], [-math.cos(psi), math.sin(psi)]])
    for ax in fig.axes[1:3]:
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        assert np.all((x0 <= slots[1:, 0]) & (slots[1:, 0] <= x1) & (y0 <= slots[1:, 1]) & (slots[1:, 1] <= y1))
        assert x1 - x0 > 40.0  # not the 20 m of the default view


def test_without_titles_the_closest_approach_goes_to_the_caption(flight, tmp_path):
    """--no-titles left the separation figure's subtitle drawn (and cut at both edges of a column); it is a
    description, like the figure's title, and goes with it into name.txt."""
    from wingwatch.plots import figure_settings, save_figure

    with figure_settings(size="column", titles=False):
        fig = fp.plot_separation(flight)
        assert [ax.get_title() for ax in fig.axes] == ["", ""] and fig._suptitle is None
        save_figure(fig, tmp_path, "separation")
    with_titles = fp.plot_separation(flight).axes[0].get_title()
    assert with_titles.startswith("closest approach ")
    caption = (tmp_path / "separation.txt").read_text(encoding="utf-8").splitlines()
    assert caption[0] == "Separation and collision reward, eq. 22" and caption[1].endswith(f"; {with_titles}")


@pytest.mark.parametrize("size", ["page", "column"])
def test_the_collision_distance_labels_sit_outside_the_axes_beside_their_lines(flight, size):
    """Scenario collision: "r_min = 10 m", written inside the axes at the right end of its line, covered the UAV
    curves there. Each label now sits right of the axes (no curve is drawn there), inside the figure, centred on
    its line's height; where two lines lie closer than a line of text ("r_min = 5 m" was printed over "contact
    2r = 3 m"), the labels are moved apart, in the lines' order, the lower one kept at its line."""
    from wingwatch.plots import figure_settings

    with figure_settings(size=size):
        fig = fp.plot_separation(flight)
    top = fig.axes[0]
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    boxes, lines = [], []
    for key, value in sorted(fp.collision_distances(flight).items(), key=lambda item: item[1]):
        (label,) = [text for text in top.texts if text.get_text().endswith(f" = {value:g} m")]
        boxes.append(label.get_window_extent(renderer))
        lines.append(top.transData.transform((0.0, value))[1])
        assert top.bbox.x1 < boxes[-1].x0 and boxes[-1].x1 <= fig.bbox.x1, key
    centres = [(box.y0 + box.y1) / 2 for box in boxes]
    gap = 1.2 * top.texts[0].get_fontsize() * fig.dpi / 72.0  # a line of the labels' text (px)
    assert centres[0] == pytest.approx(lines[0], abs=1.0)  # contact 2r = 2.4 m, the lowest, at its line
    for k in range(1, 4):  # each at its line, or a line of text above the one below if that is closer
        assert centres[k] == pytest.approx(max(lines[k], centres[k - 1] + gap), abs=1.0)
    assert all(low.y1 <= high.y0 + 0.5 for low, high in zip(boxes, boxes[1:]))  # in order, none over another
    # r_min, 4.6 m above contact: moved up exactly where the two lines lie closer than a line of text
    assert (centres[1] - lines[1] > 1.0) == (lines[1] - lines[0] < gap - 1.0)


def test_labels_of_close_levels_spread_apart_by_the_least_move():
    """spread_apart against the hand-worked placements: none move when apart, a pair too close moves its upper
    one up, a stack pushed above the top comes back down under it."""
    np.testing.assert_array_equal(fp.spread_apart([30.0, 0.0, 10.0], 5.0), [30.0, 0.0, 10.0])
    np.testing.assert_array_equal(fp.spread_apart([2.0, 0.0], 5.0), [5.0, 0.0])
    np.testing.assert_array_equal(fp.spread_apart([0.0, 1.0, 2.0], 4.0, top=6.0), [-2.0, 2.0, 6.0])


def test_collision_distances_from_the_stored_scenario_or_given(flight):
    expected = {"r_min": 7.0, "r_desire": 18.0, "r_max": 45.0, "contact": 2.4}
    assert fp.collision_distances(flight) == expected
    as_json = flight.copy()
    as_json.attrs["scenario"] = json.dumps({"name": "x", "flight": {"collision": {"enabled": True, "r_min": 3.0}}})
    assert fp.collision_distances(as_json) == {"r_min": 3.0, "r_desire": 15.0, "r_max": 40.0, "contact": 3.0}
    bare = flight.copy()
    bare.attrs.pop("scenario")
    assert fp.collision_distances(bare) is None
    assert fp.collision_distances(bare, {"r_min": 2.0, "r_desire": 4.0, "r_max": 8.0})["r_max"] == 8.0
    with pytest.raises(ScenarioError, match="r_min < r_desire < r_max"):
        fp.collision_distances(bare, {"r_min": 9.0, "r_desire": 4.0})
    note = [t.get_text() for t in fp.plot_separation(bare).axes[0].texts]
    assert "collision distances unknown (no scenario in the results)" in note


def test_snapshots_must_be_at_least_one(flight):
    with pytest.raises(ScenarioError, match="at least one"):
        fp.plot_trajectories(flight, snapshots=0)


def test_animation_marks_status_by_shape_and_follows_the_formation(flight, tmp_path):
    out = fp.animate(flight, tmp_path / "flight.gif", max_frames=4, trail=5.0)
    with Image.open(out) as gif:
        assert gif.n_frames == 4 and gif.size == (768, 672)
    fig, draw = fp._animation_figure(flight, "flight_plots, seed 3", trail=5.0)
    ax = fig.axes[0]
    scatters = {c.get_gid(): c for c in ax.collections if c.get_gid() in fp.STATUS_MARKERS}
    k = record(flight, 20.0)
    draw(k)
    xy = positions(flight)[k]
    np.testing.assert_array_equal(scatters["departed"].get_offsets(), xy[[2]])
    np.testing.assert_array_equal(scatters["faulty"].get_offsets(), xy[[1]])
    assert ax.get_title(loc="left") == "t = 20.0 s   faulty: F1   departed: F2"
    draw(record(flight, 10.0))
    np.testing.assert_array_equal(scatters["link lost"].get_offsets(), positions(flight)[record(flight, 10.0)][[3]])


@pytest.mark.parametrize("frame", [0, 1])
def test_an_animation_cut_short_keeps_the_older_one_whole(flight, tmp_path, monkeypatch, frame):
    """animate wrote in place, and matplotlib saves the frames grabbed when the drawing stops: a Ctrl-C at the
    second frame replaced an older animation by one of a frame (at the first, an IndexError replaced the Ctrl-C).
    It is written whole or not at all; uncut, the file is the one matplotlib's PillowWriter writes in place."""
    import contextlib

    from matplotlib.animation import PillowWriter

    out = fp.animate(flight, tmp_path / "flight.gif", max_frames=4, trail=5.0)
    older = out.read_bytes()
    grab_frame, grabbed = PillowWriter.grab_frame, []

    def pressed_at_the_frame(writer, **kwargs):
        if len(grabbed) == frame:
            raise KeyboardInterrupt
        grabbed.append(grab_frame(writer, **kwargs))

    with monkeypatch.context() as patched:
        patched.setattr(PillowWriter, "grab_frame", pressed_at_the_frame)
        with pytest.raises(KeyboardInterrupt):
            fp.animate(flight, out, max_frames=3, trail=5.0)
    assert [path.name for path in tmp_path.iterdir()] == ["flight.gif"] and out.read_bytes() == older

    @contextlib.contextmanager
    def in_place(path):
        yield path

    monkeypatch.setattr(fp, "completed_file", in_place)  # the write as it was: matplotlib's writer, in place
    monkeypatch.setattr(fp, "_GifWriter", PillowWriter)
    assert fp.animate(flight, tmp_path / "in_place.gif", max_frames=4, trail=5.0).read_bytes() == older


def test_an_mp4_is_written_under_its_temporary_name_as_an_mp4(flight, tmp_path, monkeypatch):
    """The MP4 goes to the temporary name of completed_file, whose suffix (.partial) ffmpeg cannot read a format
    from: ffmpeg is told it (-f mp4), its other arguments those of an .mp4 written in place. (No ffmpeg is run.)"""
    from matplotlib.animation import FFMpegWriter, FuncAnimation

    saved = []

    def save(animation, path, writer, dpi):
        saved.append((path, writer))
        animation._draw_was_started = True  # else matplotlib warns, when it is collected, that nothing was drawn

    monkeypatch.setattr(fp.shutil, "which", lambda name: f"/usr/bin/{name}")
    monkeypatch.setattr(FuncAnimation, "save", save)
    out = tmp_path / "flight.mp4"
    with pytest.raises(FileNotFoundError):  # nothing was written to rename
        fp.animate(flight, out, fps=12, max_frames=3)
    (path, writer), = saved
    in_place = FFMpegWriter(fps=12)
    in_place.outfile, writer.outfile = out, path
    assert path == tmp_path / ".flight.mp4.partial" and writer.fps == 12
    assert writer.output_args == in_place.output_args[:-2] + ["-f", "mp4", "-y", path]


def test_mp4_without_ffmpeg_and_bad_suffix_are_refused(flight, tmp_path):
    with pytest.raises(ScenarioError, match="gif or .mp4"):
        fp.animate(flight, tmp_path / "flight.avi")
    if shutil.which("ffmpeg") is None:
        with pytest.raises(ScenarioError, match="ffmpeg"):
            fp.animate(flight, tmp_path / "flight.mp4")


def test_animation_view_follows_a_formation_on_a_long_track(flight):
    """Stretched along x by 100 m/s (slot errors unchanged), the track is far wider than the formation."""
    stretched = flight.assign(pos_x=flight["pos_x"] + 100.0 * flight["time"])
    fig, draw = fp._animation_figure(stretched, "", trail=5.0)
    ax = fig.axes[0]
    k = record(flight, 10.0)
    draw(k)
    xy = positions(stretched)[k]
    slots = xy + np.stack([flight["slot_error_x"].values[k], flight["slot_error_y"].values[k]], axis=-1)
    box = np.vstack([xy[:1], slots[1:]])
    np.testing.assert_allclose([np.mean(ax.get_xlim()), np.mean(ax.get_ylim())], (box.min(0) + box.max(0)) / 2)
    assert np.ptp(ax.get_xlim()) < 0.2 * np.ptp(positions(stretched)[..., 0])
    assert np.all((xy[:, 0] > ax.get_xlim()[0]) & (xy[:, 0] < ax.get_xlim()[1]))
    view = ax.child_axes[0].patches[0]  # the overview's rectangle of the view
    np.testing.assert_allclose([view.get_x(), view.get_x() + view.get_width()], ax.get_xlim())


def test_a_batch_run_is_drawn_with_its_own_events(flight):
    """Run 1 of a two-run batch loses F3's link at 9 s instead of 8 s: its slot-error figure and status mark
    9 s, run 0's mark 8 s (a figure reading run 0's events for every run passed the other tests)."""
    events = flight[[v for v in flight.data_vars if "event" in flight[v].dims]]
    moved = events.assign(event_run=events["event_run"] * 0 + 1,
                          event_time=events["event_time"].where(
                              (events["event_kind"] != "link_loss") | (events["event_agent"] != "F3"),
                              events["event_time"] + 1.0))
    table = xr.concat([events, moved], dim="event")
    two = xr.concat([flight.drop_dims("event")] * 2, dim="run").assign_coords(run=[0, 1]).merge(table)
    for run, loss in ((0, 8.0), (1, 9.0)):
        fig = fp.plot_slot_errors(two, run=run)
        marked = {float(line.get_xdata()[0]) for line in fig.get_axes()[0].get_lines() if line.get_label() == "event"}
        assert loss in marked and ({8.0, 9.0} - {loss}).isdisjoint(marked)
        status = fp.uav_status(two, run=run).sel(agent="F3").values
        times = two["time"].values
        assert status[np.searchsorted(times, loss - 0.05)] == 0 and status[np.searchsorted(times, loss)] != 0


def _with_detection(flight, time: float, agent: str = "F1") -> xr.Dataset:
    """``flight`` with a detection of ``agent`` at ``time`` added to its event table."""
    row = xr.Dataset({"event_time": ("event", [time]), "event_run": ("event", [0]), "event_agent": ("event", [agent]),
                      "event_kind": ("event", ["detection"]), "event_detail": ("event", [""])})
    events = flight[[v for v in flight.data_vars if "event" in flight[v].dims]]
    return flight.drop_dims("event").merge(xr.concat([events, row], dim="event"))


def test_labels_of_an_onset_and_its_detection_just_after_it_sit_by_their_own_lines(flight):
    """comf_follower2's slot errors: F1's fault onset (10 s) and detection (10.3 s) read, left to right, "F1
    detection", the two lines, "F1 fault": each label against the other's line. A line a fraction of a second
    from a label's own used to count as the same line, so that "after" and "before" let the other line lie
    between a label and its own. Here F1's onset is at 5.5 s and its detection at 5.55 s (as few pixels apart on this
    24 s axis as 0.3 s on comf_follower2's 100 s), 2.5 s before the 8 s line of F3's link loss: as there, "F1 fault"
    fits in the gap after the detection, "F1 detection" does not."""
    from _mark_labels import assert_labels_beside_their_lines

    ds = _with_detection(flight, 5.55)
    ds["fault_onset"] = ds["fault_onset"].where(ds["agent"] != "F1", 5.5)
    fig = fp.plot_slot_errors(ds)
    top = fig.get_axes()[0]
    assert assert_labels_beside_their_lines(top) >= 3
    texts = {text.get_text(): text for text in top.texts}
    assert texts["F1 fault"].xy[0] == 5.5 and texts["F1 fault"].get_ha() == "right"  # the detection's line after it
    (detection,) = [text for text in top.texts if text.xy[0] == pytest.approx(5.55)]  # no room on either side
    assert detection.get_text() == "①" and detection.get_ha() == "center"
    assert "① F1 detection (5.55 s)" in [text.get_text() for text in fig.legends[0].get_texts()]


def test_a_detection_is_drawn_as_in_the_paper_figures(flight):
    from wingwatch.plots import MARK_STYLE

    top = fp.plot_slot_errors(_with_detection(flight, 7.0)).get_axes()[0]
    (line,) = [line for line in top.get_lines() if line.get_label() == "detection"]
    assert float(line.get_xdata()[0]) == 7.0
    assert (line.get_color(), line.get_linestyle()) == (MARK_STYLE["detection"]["color"], "-.")


def test_a_figure_of_results_that_did_not_fly_names_every_flight_variable_missing():
    """A flight figure named only the first variable missing; the flight's metrics named them all."""
    from wingwatch.flight.metrics import flight_metrics

    calm = xr.Dataset({"x": (("time", "agent"), np.zeros((3, 2)))}, coords={"time": [0.0, 0.1, 0.2],
                                                                           "agent": ["L", "F1"]})
    expected = r"no flight variables \['pos_x', 'pos_y', 'slot_error_x', 'slot_error_y'\]; the run did not fly"
    with pytest.raises(ScenarioError, match=expected):
        fp.plot_slot_errors(calm)
    with pytest.raises(ScenarioError, match=expected):
        flight_metrics(calm)


def test_a_uav_keeps_its_colour_in_every_figure_and_no_role_takes_it(flight):
    """F1 was blue and F2 orange in the flight figures, while blue and orange were "without wind" / "with wind"
    and orange the estimate elsewhere: a UAV's colour is plots.agent_colour in every figure that tells UAVs apart
    by colour, and no role's colour (estimate, detection mark, cases) is a UAV's."""
    from wingwatch import plots

    tracks = fp.plot_trajectories(flight).get_axes()[0]
    errors = fp.plot_slot_errors(flight).get_axes()[0]
    for name in ("L", "F1", "F2", "F3"):
        colours = {next(line.get_color() for line in ax.get_lines() if line.get_label().split(":")[0] == name)
                   for ax in (tracks, errors)}
        assert colours == {plots.agent_colour(name)}, name
    drawn = {plots.agent_colour(f"F{k}") for k in range(1, 13)} | {plots.agent_colour("L")}
    roles = {plots.ESTIMATE_COLOUR, plots.MARK_STYLE["detection"]["color"], plots.CASE_COLOURS[1]}
    assert not drawn & roles
    assert plots.agent_colour("F2") == plots.agent_colour("x", 2)  # a label of another form: by its position


def test_eight_uavs_have_eight_colours_and_24_have_24_looks():
    """F1 and F5 were drawn in one blue, and the formation panels and the animation have no dash pattern to tell
    them apart: the leader and F1-F7 each have their own colour, none a role's; from F8 a colour returns with
    another dash pattern, so that no two of 24 UAVs pair colour and dash alike, in the lines of every flight
    figure (their line style), the formation panels' links and the animation's trails."""
    from matplotlib.colors import to_hex

    from wingwatch import plots

    names = ["L", *[f"F{k}" for k in range(1, 24)]]
    colours = [plots.agent_colour(name) for name in names]
    assert len(set(colours[:8])) == 8 and set(colours) == set(colours[:8])
    looks = {(fp._line_style(name, names)["color"], str(fp._line_style(name, names)["linestyle"]))
             for name in names}
    assert len(looks) == 24
    assert set(colours[1:8]) <= set(plots.TOL_MUTED) and colours[0] == "#000000"
    roles = {to_hex(c).upper() for c in (plots.ESTIMATE_COLOUR, plots.MARK_STYLE["detection"]["color"])}
    assert not roles & set(colours)
    # the same looks in the drawn formation panel: each link in its UAV's colour and dash pattern
    assert [str(dash) for dash in fp._dashes(names, names)] == [str(fp._line_style(n, names)["linestyle"])
                                                               for n in names]


def v_formation(n: int = 300, faulty: Sequence[int] = (1, 43, 295), spacing: float = 10.0, duration: float = 3.0):
    """Flight variables of a V of ``n`` UAVs flying +x at 20 m/s (heading 0), ``spacing`` m apart along each arm,
    each 0.5 m behind and 0.2 m left of its slot, with a fault from 1 s on each of the ``faulty`` UAVs (by index):
    drawn as a run of ``wingwatch run`` draws them, without simulating 300 UAVs."""
    t = np.arange(0.0, duration, 0.1)
    arm = (np.arange(n) + 1) // 2 * np.where(np.arange(n) % 2 == 1, 1.0, -1.0)  # 0, 1, -1, 2, -2, ...: + left
    x = 20.0 * t[:, None] - spacing * np.abs(arm)[None, :]
    onset = np.full((n, 1), np.inf)
    onset[list(faulty)] = 1.0
    series = {name: (("time", "agent"), np.broadcast_to(value, (t.size, n)).copy()) for name, value in
              (("pos_x", x), ("pos_y", spacing * arm), ("heading", 0.0), ("slot_error_x", 0.5),
               ("slot_error_y", 0.2))}
    return xr.Dataset({**series, "fault_onset": (("agent", "fault"), onset)},
                      coords={"time": t, "agent": ["L", *[f"F{k}" for k in range(1, n)]], "fault": ["f1"]})


def _looks(ax) -> dict[str, tuple]:
    """Colour and dash pattern of each UAV's line on ``ax``, by the UAV named in its label ("F1: fault at 1 s");
    not the marks of times ("fault onset")."""
    uavs = [line for line in ax.get_lines() if re.fullmatch(r"L|F\d+", line.get_label().split(":")[0])]
    return {line.get_label().split(":")[0]: (line.get_color(), line._unscaled_dash_pattern)  # the pattern drawn
            for line in uavs}


def test_the_uavs_a_figure_of_300_shows_all_look_different_and_alike_in_every_figure():
    """F1, F43 and F295 were drawn in one colour and one dash pattern (their label numbers modulo 7 colours and
    6 dashes): each UAV's style is now chosen by its place among the 12 shown, which every figure of a run shows,
    so the 12 look different and each looks the same in the tracks and the slot errors; the tracks carry sparse
    markers as the time plots do."""
    ds = v_formation()
    shown = ["L", "F1", "F2", "F3", "F4", "F5", "F6", "F7", "F8", "F9", "F43", "F295"]
    tracks = _looks(fp.plot_trajectories(ds).axes[0])
    errors = _looks(fp.plot_slot_errors(ds).axes[0])
    assert list(tracks) == list(errors) == shown
    assert len(set(tracks.values())) == len(shown)  # no two alike
    assert tracks == errors
    assert tracks["F1"] != tracks["F43"] != tracks["F295"] != tracks["F1"]
    markers = {line.get_marker() for line in fp.plot_trajectories(ds).axes[0].get_lines()}
    assert len(markers - {"None", ""}) >= 7


def test_every_figure_of_some_of_the_uavs_says_so_in_its_title():
    """flight_slot_errors drew 12 of 300 UAVs with no word of it, while the per-UAV figures say "12 of 300 UAVs"."""
    note = "12 of 300 UAVs: the leader, those with faults or events, then by index"
    ds = v_formation()
    assert fp.plot_slot_errors(ds).get_suptitle().replace("\n", " ").endswith(f"({note})")
    assert fp.plot_trajectories(ds).get_suptitle().replace("\n", " ").endswith(f"(tracks of {note})")
    assert "UAVs:" not in fp.plot_slot_errors(v_formation(12, faulty=(1,))).get_suptitle()


def test_the_formation_panels_of_300_uavs_fit_the_v_and_grey_the_uavs_not_shown():
    """At 300 UAVs the panels were a solid black V, on square axes running to twice its depth (-6 km for a V
    3.2 km deep): they now fit the slots (and the leader) with a margin of 8 % of the larger extent, the 288
    UAVs not shown are small grey points, and only the 12 shown are joined to their slots."""
    ds = v_formation()
    fig = fp.plot_trajectories(ds, snapshots=1)
    panel = fig.axes[1]
    slots = np.column_stack([-(ds["pos_y"] + ds["slot_error_y"]).values[-1] + ds["pos_y"].values[-1, 0],
                             (ds["pos_x"] + ds["slot_error_x"]).values[-1] - ds["pos_x"].values[-1, 0]])[1:]
    points = np.vstack([[0.0, 0.0], slots])  # (right of L, ahead of L), heading 0
    low, high = points.min(axis=0), points.max(axis=0)
    margin = 0.08 * np.max(high - low)
    np.testing.assert_allclose([panel.get_xlim(), panel.get_ylim()],
                               np.column_stack([low - margin, high + margin]), rtol=1e-12)
    grey = by_gid(panel, "not shown")
    assert grey.get_offsets().shape == (288, 2)
    assert {matplotlib_hex(c) for c in grey.get_facecolors()} == {fp.UNSHOWN_COLOUR}
    (links,) = [c for c in panel.collections if c.get_gid() is None and len(c.get_segments())]
    assert len(links.get_segments()) == 11  # the shown followers


def matplotlib_hex(colour) -> str:
    from matplotlib.colors import to_hex

    return to_hex(colour).upper()


def test_the_stacked_formation_panels_of_100_uavs_keep_their_texts_apart():
    """big100 (a V of 100 UAVs 30 m apart): the formation panels, stacked beside the square track, each wrote
    "right of L (m)" over the next one's title. Only the lowest panel of a column names its x-axis (they share
    their axes), and no text of the figure covers another (tests/_text_fit)."""
    from _text_fit import overlapping_texts, texts_outside

    fig = fp.plot_trajectories(v_formation(100, faulty=(5,), spacing=30.0, duration=60.0))
    panels = fig.axes[1:]
    assert len({ax.get_subplotspec().colspan for ax in panels}) == 1  # stacked in one column
    assert [ax.get_xlabel() for ax in panels] == ["", "", "right of L (m)"]
    assert overlapping_texts(fig) == [] and texts_outside(fig) == []


def test_the_track_above_the_formation_panels_keeps_its_x_label_off_their_titles():
    """collision (four UAVs flying 1.2 km straight on, slots 30-70 m behind the leader): the track, drawn to
    scale, was centred in its taller cell, and its "ground position x (m)" hung over the middle panel's title
    "(2) t = 39.99 s". It sits at the bottom of its cell now, where the layout left room for its labels."""
    from _text_fit import overlapping_texts
    from wingwatch.plots import PNG_DPI, lay_out

    ds = v_formation(4, faulty=(), duration=60.0)
    ds["pos_x"].values[:] = 20.0 * ds["time"].values[:, None] + np.array([0.0, -30.0, -30.0, -70.0])
    ds["pos_y"].values[:] = np.array([0.0, 20.0, -20.0, 0.0])
    fig = fp.plot_trajectories(ds)
    lay_out(fig, PNG_DPI)  # as save_figure lays it out
    track, panels = fig.axes[0], fig.axes[1:3 + 1]
    assert all(ax.get_position().y1 < track.get_position().y0 for ax in panels)  # the panels under the track
    assert overlapping_texts(fig) == []
    renderer = fig.canvas.get_renderer()
    assert all(not track.xaxis.label.get_window_extent(renderer).overlaps(ax.title.get_window_extent(renderer))
               for ax in panels)
