"""Publication figures of a simulation, in the layout of the paper's Figs. 9-18.

Every function takes the xarray Dataset returned by :meth:`wingwatch.simulate.Simulation.run` and returns a
:class:`matplotlib.figure.Figure`. Figures are built on an explicit Agg canvas, never through
:mod:`matplotlib.pyplot`: nothing is displayed, the global backend is left alone and no figure is kept alive by a
pyplot registry (the writers additionally clear each figure after saving it).

Modules
-------
Every public name of these modules is importable from :mod:`wingwatch.plots` itself, but for the helpers they
share with one another (the names that end each module's ``__all__``); each module imports only modules listed
above it:

=========================================  ===============================================================
module                                     what it holds
=========================================  ===============================================================
:mod:`wingwatch.plots.appearance`          palettes, the lines of each role, the style, FigureSettings
:mod:`wingwatch.plots.data`                input checks, the run and window drawn, the UAVs shown, labels
:mod:`wingwatch.plots.events`              the events marked, from the event table and ``attrs["events"]``
:mod:`wingwatch.plots.readback`            scenario, model, equivalent fault and J read back from results
:mod:`wingwatch.plots.drawing`             new figures, panels per UAV, lines of a role, round-off
:mod:`wingwatch.plots.marks`               mark lines, their labels and ticks, departures shaded
:mod:`wingwatch.plots.finishing`           legend, panel titles, the title and its provenance caption
:mod:`wingwatch.plots.estimation_figures`  Figs. 9-18: states, disturbance, faults, fault error, inputs
:mod:`wingwatch.plots.health_figures`      health timeline and overview, detection statistic
:mod:`wingwatch.plots.files`               PNG and PDF files, their metadata and captions
:mod:`wingwatch.plots.jobs`                figure jobs, drawn here or in a pool of processes
:mod:`wingwatch.plots.run_figures`         the figures of a run and of the paper's two cases
=========================================  ===============================================================

Figure files
------------
:func:`write_run_figures` and :func:`write_paper_figures` (:mod:`wingwatch.plots.run_figures`) save each figure as
PNG (300 dpi) and PDF (:mod:`wingwatch.plots.files`) under a name that carries the number of the matching figure of
Shen et al. (2021), Section 3 (:func:`figure_settings`: page or column width, the PNG's dpi, titles or none, the
text then in ``NAME.txt``):

=====================================  ==========================================  ===========
file name (without extension)          content                                     paper
=====================================  ==========================================  ===========
``fig09_states_X``                     X and its estimate, one panel per UAV       Fig. 9
``fig10_states_Y``                     Y and its estimate                          Fig. 10
``fig11_states_omega``                 heading rate omega and its estimate         Fig. 11
``fig12_states_psi``                   heading angle psi and its estimate          Fig. 12
``fig13_disturbance_comparison``       d without and with wind, per UAV            Fig. 13
``fig14_faults``                       f and f_hat per UAV, run without wind       Fig. 14
``fig15_faults``                       f and f_hat per UAV, run with wind          Fig. 15
``fig14_faults_zoom``, ``fig15_...``   the same around the fault onsets (paper)    Figs. 14-15
``fig16_fault_error_comparison``       f - f_hat of follower 1, without/with wind  Fig. 16
``fig17_control_inputs``               applied input u per UAV, without wind       Fig. 17
``fig18_control_inputs``               applied input u per UAV, with wind          Fig. 18
``health_timeline``                    health state of every UAV (health monitor)  -
``detection_statistic``                J(t) against J_th per UAV (health monitor)  -
=====================================  ==========================================  ===========

A figure none of whose panels draws data (:func:`draws_data`: the fault figure of a run without faults whose
estimates are round-off) is not written; the writers return its name in :attr:`FigureFiles.skipped`. Of results
recorded with fewer variables (``Simulation.run(variables=...)``), the writers draw the figures they can and return
the others, each with the variables it lacks, in :attr:`FigureFiles.left_out`, and warn of them
(:class:`FiguresLeftOutWarning`, :mod:`wingwatch.plots.jobs`).

The paper calls psi a "pitch angle"; in the planar model it is the heading angle (see docs/math.md), and the figures
say so. A run counts as "with wind" when its Dataset has a ``wind_speed`` variable, and every title of
:func:`run_figure_jobs` names the case. Models with several fault, input or disturbance channels get one file per
channel, with the channel name appended (``fig14_faults_f2``).

Batches
-------
A batch Dataset (leading ``run`` dimension) is drawn for one run, selected by position with ``run=k`` (default: the
first run), or, with ``run="band"``, as the mean over runs with a shaded 5-95 % percentile band. The figure title
states the seed and which (:func:`one_run`, :mod:`wingwatch.plots.data`). Every function also takes
``window=(t0, t1)`` to draw only that time interval (s): the full 400 s runs are dense because the disturbances are
held random samples. A dense reference (more than :data:`~wingwatch.plots.drawing.DENSE_REVERSALS` reversals) is
drawn as a thin line over its translucent estimate.

Events
------
Vertical lines mark each UAV's fault onset (variable ``fault_onset``, inf = none, dashed grey) and detection
(dash-dotted, reddish purple, a triangle at the top) on that UAV's panel, and the other events of
:func:`event_times` on every panel: the entries of ``ds.attrs["events"]`` (a time in s, a ``(time, label)`` pair or
a mapping with keys ``time`` and ``label``) and the rows of the simulator's event table (``event_time``,
``event_kind``, ``event_agent``, ``event_run``) whose kind is in :data:`~wingwatch.plots.events.MARKED_EVENTS`, for
the drawn run; a band marks the events common to all its runs, and its title says which runs have others
(:mod:`wingwatch.plots.events`). Each event is labelled once, by the one rule of :mod:`wingwatch.plots.marks`,
beside its line or as a number whose key ends the legend. A UAV's panels are shaded from its ``departure_time`` on
("left"). Values below :data:`NUMERICAL_ZERO` are drawn as a flat zero, and every panel spans at least
:data:`~wingwatch.plots.drawing.MIN_RELATIVE_SPAN` of its figure's largest span, so that round-off is not drawn as a
signal (:mod:`wingwatch.plots.drawing`).

Shared with the other figure modules
------------------------------------
:mod:`wingwatch.flight.plots` and :mod:`wingwatch.campaign.summary` build their figures with the helpers here, and
nothing here imports them: a figure starts with :func:`new_figure` and ends with :func:`finish_figure` (legend,
title and provenance caption), is written by :func:`save_and_clear`; one run of a batch is selected by
:func:`one_run`, and the events of one instant are labelled by :func:`event_label`.
"""

from wingwatch._lazy import lazy_attributes
from wingwatch.plots.appearance import (
    AGENT_COLOURS, AGENT_DASHES, CASE_COLOURS, ESTIMATE_COLOUR, FIGURE_WIDTHS, PNG_DPI, TOL_MUTED, FigureSettings,
    agent_colour, agent_dash, agent_index, agent_style_number, current_settings, figure_settings, style,
)
from wingwatch.plots.data import MAX_AGENT_PANELS, agent_title, one_run, selected_run, shown_agents, shown_note
from wingwatch.plots.drawing import (
    NUMERICAL_ZERO, draws_data, new_figure, note_round_off, report_data, shows_signal, without_round_off,
)
from wingwatch.plots.estimation_figures import (
    CASE_ROLES, WIND_CASES, case_labels, equivalent_label, peak_ratio_definition, plot_control_inputs,
    plot_disturbance_comparison, plot_fault_error_comparison, plot_faults, plot_states, state_title,
)
from wingwatch.plots.events import event_label, event_table, event_times, marked_events
from wingwatch.plots.files import PNG_COMPRESSION, FigureFiles, lay_out, save_and_clear, save_drawn, save_figure
from wingwatch.plots.finishing import finish_figure, title_characters
from wingwatch.plots.health_figures import plot_detection_statistic, plot_health_overview, plot_health_timeline
from wingwatch.plots.jobs import (
    FIGURE_VARIABLES, FigureJob, FiguresLeftOutWarning, drawable_jobs, left_out_notes, write_figures,
)
from wingwatch.plots.marks import mark_times
from wingwatch.plots.readback import detection_statistic, equivalent_fault, paper_states, scenario_section
from wingwatch.plots.run_figures import (
    onset_window, paper_figure_jobs, run_figure_jobs, write_paper_figures, write_run_figures,
)

__all__ = [
    "style", "plot_states", "plot_disturbance_comparison", "plot_faults",
    "plot_fault_error_comparison", "plot_control_inputs", "plot_health_timeline", "plot_detection_statistic",
    "plot_health_overview",
    "write_run_figures", "write_paper_figures", "event_times", "equivalent_fault", "detection_statistic",
    "shown_agents", "shown_note", "selected_run", "agent_title", "scenario_section", "MAX_AGENT_PANELS",
    "state_title", "paper_states", "equivalent_label", "onset_window", "save_figure", "PNG_DPI", "PNG_COMPRESSION",
    "lay_out", "FigureJob",
    "write_figures", "run_figure_jobs", "paper_figure_jobs", "one_run", "event_table", "marked_events", "event_label",
    "new_figure", "finish_figure", "save_and_clear", "mark_times", "without_round_off", "note_round_off",
    "NUMERICAL_ZERO", "shows_signal", "report_data", "draws_data", "save_drawn", "FigureFiles", "FIGURE_VARIABLES",
    "drawable_jobs", "left_out_notes", "FiguresLeftOutWarning", "FigureSettings", "figure_settings",
    "current_settings", "agent_colour", "AGENT_COLOURS", "agent_dash", "agent_index", "AGENT_DASHES",
    "agent_style_number", "TOL_MUTED", "CASE_COLOURS",
    "ESTIMATE_COLOUR", "FIGURE_WIDTHS", "title_characters", "case_labels", "WIND_CASES", "CASE_ROLES",
    "peak_ratio_definition",
]

#: The modules' other names, attributes of wingwatch.plots since it was one module, each found in its module at
#: first use (PEP 562): documents name them (``plots.OKABE_ITO``, ``plots.MARKED_EVENTS``).
_ELSEWHERE = {
    "appearance": ["OKABE_ITO", "ROLE", "SERIES_COLOURS", "TIME_LABEL"],
    "data": ["RunSelection", "TimeWindow"],
    "events": ["FORMATION_EVENTS", "LABEL_AGENTS", "MARKED_EVENTS", "OWN_PANEL_EVENTS"],
    "drawing": ["COLUMN_HEIGHT", "DENSE_ESTIMATE", "DENSE_REFERENCE", "DENSE_REVERSALS", "MIN_RELATIVE_SPAN"],
    "marks": ["EVENT_KEY", "EVENT_RANK", "LEFT_LABEL", "LEFT_STYLE", "MARK_HALO", "MARK_ORDER", "MARK_STYLE",
              "MAX_EVENT_LABELS", "MINOR_TICK", "ONSET_RAISE", "unlabelled_note"],
    "finishing": ["LEGEND_SHARE", "TITLE_CHARACTERS_PER_INCH"],
    "estimation_figures": ["PAPER_STATE_NOTE", "PEAK_RATIO_DEFINITION", "STATE_INFO"],
    "health_figures": ["HEALTH_STYLE", "OVERVIEW_COLOURS"],
    "jobs": ["FIGURES_PER_PROCESS", "POOL_STOP_SECONDS"],
    "run_figures": ["STATE_FIGURE_NUMBER", "ZOOM_MARGINS"],
}

__getattr__ = lazy_attributes(__name__, {name: f"wingwatch.plots.{module}" for module, names in _ELSEWHERE.items()
                                         for name in names})
