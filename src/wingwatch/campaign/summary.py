"""A campaign's summary over its runs (seeds): statistics, table, figures and the paper's numbers, in one place.

What ``wingwatch campaign summarize`` writes comes from modules of one concern each:

- :mod:`~wingwatch.campaign.seed_statistics`: the statistics over seeds per
  sweep point, summary.nc and summary.csv, the printed table and its notes;
- :mod:`~wingwatch.campaign.summary_figures`: the distribution and versus
  figures, which read the sweep through :mod:`~wingwatch.campaign.summary_sweep`
  and lay out their panels with :mod:`~wingwatch.campaign.summary_layout`;
- :mod:`~wingwatch.campaign.paper_numbers`: the paper's numbers against the
  campaign's.

This module defines nothing: it gathers their public names (and the metric
and sweep-axis tables of :mod:`~wingwatch.campaign.metric_labels`), so that
``from wingwatch.campaign.summary import summarize`` finds any of them. None
of those modules imports it: it is the last of their one-way chain.
"""

from wingwatch.campaign.metric_labels import FIELD_UNITS, METRIC_LABELS, STATISTICS, SWEEP_AXES, SweepAxis, sweep_axis
from wingwatch.campaign.paper_numbers import (PAPER_DISTURBANCE_RATIO, PAPER_FAULT_ERROR_PCT, paper_campaign_rows,
                                              seeds_reaching)
from wingwatch.campaign.seed_statistics import (DECAYED_FRACTION, ERROR_ABOVE_FAULT_NOTE, POOR_ESTIMATE_NOTE,
                                                SMALL_FAULT_NOTE, divergence_notes, large_relative_error_notes,
                                                metric_names, relative_error_note, render_summary_table,
                                                summarize, summary_rows, sweep_coordinates, undefined_notes,
                                                write_summary)
from wingwatch.campaign.summary_figures import (MAX_BOX_ROWS, MAX_HISTOGRAMS, metric_label, plot_distribution,
                                                plot_versus, summary_datasets, summary_figure_jobs,
                                                valueless_figures, write_summary_figures)

__all__ = ["summarize", "summary_rows", "render_summary_table", "undefined_notes", "write_summary",
           "write_summary_figures", "summary_figure_jobs", "valueless_figures", "summary_datasets", "plot_distribution",
           "plot_versus",
           "paper_campaign_rows", "seeds_reaching", "metric_names", "metric_label", "sweep_axis", "SweepAxis",
           "STATISTICS", "sweep_coordinates", "divergence_notes", "large_relative_error_notes",
           "relative_error_note", "SMALL_FAULT_NOTE", "POOR_ESTIMATE_NOTE", "ERROR_ABOVE_FAULT_NOTE",
           "DECAYED_FRACTION",
           "METRIC_LABELS", "SWEEP_AXES", "FIELD_UNITS", "MAX_HISTOGRAMS", "MAX_BOX_ROWS", "PAPER_FAULT_ERROR_PCT",
           "PAPER_DISTURBANCE_RATIO"]
