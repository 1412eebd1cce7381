"""Monte Carlo campaigns: many seeds and parameter sweeps, locally or on a Dask cluster.

- :mod:`~wingwatch.campaign.config`: the campaign file (TOML, validated);
- :mod:`~wingwatch.campaign.plan`: sweep points, runs and batches;
- :mod:`~wingwatch.campaign.batch`: one batch on a worker (simulation and metrics);
- :mod:`~wingwatch.campaign.execute`: dask.distributed execution;
- :mod:`~wingwatch.campaign.store`: per-batch netCDF files, manifest, resume;
- :mod:`~wingwatch.campaign.summary`: the summary over seeds, its public names gathered from
  :mod:`~wingwatch.campaign.seed_statistics` (statistics, summary files, table),
  :mod:`~wingwatch.campaign.summary_figures` (figures; with :mod:`~wingwatch.campaign.summary_sweep` and
  :mod:`~wingwatch.campaign.summary_layout`) and :mod:`~wingwatch.campaign.paper_numbers` (the paper's
  numbers against the campaign's).

See docs/campaigns.md.
"""

from wingwatch.campaign.config import Campaign, CampaignFile, load_campaign, parse_campaign
from wingwatch.campaign.execute import CampaignReport, run_campaign
from wingwatch.campaign.plan import CampaignPlan, plan_campaign
from wingwatch.campaign.store import load_campaign_results

__all__ = ["Campaign", "CampaignFile", "CampaignPlan", "CampaignReport", "load_campaign", "load_campaign_results",
           "parse_campaign", "plan_campaign", "run_campaign"]
