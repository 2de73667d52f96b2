"""Campaigns: grids of runs over parameters and sizes, on all cores or a Dask
cluster, that survive kills (see :mod:`netfrac.campaign.spec` for the spec
file and :mod:`netfrac.campaign.runner` for the runner)."""

from .spec import CampaignSpec, CampaignSpecError, RunTask, load_spec, parse_spec, plan
from .runner import run_campaign
from .table import collect
from .workspace import campaign_status

__all__ = [
    "CampaignSpec",
    "CampaignSpecError",
    "RunTask",
    "campaign_status",
    "collect",
    "load_spec",
    "parse_spec",
    "plan",
    "run_campaign",
]
