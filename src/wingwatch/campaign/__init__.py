"""Monte Carlo campaigns: many seeds and parameter sweeps, locally or on a Dask cluster.

- :mod:`~wingwatch.campaign.config`: the campaign file (TOML, validated);
- :mod:`~wingwatch.campaign.plan`: sweep points, runs and batches;
- :mod:`~wingwatch.campaign.batch`: one batch on a worker (simulation and metrics);
- :mod:`~wingwatch.campaign.execute`: dask.distributed execution;
- :mod:`~wingwatch.campaign.store`: per-batch netCDF files, manifest, resume;
- :mod:`~wingwatch.campaign.summary`: statistics over seeds, tables and figures.

See docs/campaigns.md.
"""

from wingwatch.campaign.config import Campaign, CampaignFile, load_campaign, parse_campaign
from wingwatch.campaign.execute import CampaignReport, run_campaign
from wingwatch.campaign.plan import CampaignPlan, plan_campaign
from wingwatch.campaign.store import load_campaign_results

__all__ = ["Campaign", "CampaignFile", "CampaignPlan", "CampaignReport", "load_campaign", "load_campaign_results",
           "parse_campaign", "plan_campaign", "run_campaign"]
