"""Robustness campaigns: distributions over scenario fields, flown in parallel, resumably."""

from quadtrack.campaign.runner import CampaignResult, fly_campaigns, replay, run_campaign
from quadtrack.campaign.spec import CampaignSpec, ParameterSpec, load_campaign_spec
from quadtrack.campaign.store import load_results

__all__ = [
    "CampaignResult",
    "CampaignSpec",
    "ParameterSpec",
    "fly_campaigns",
    "load_campaign_spec",
    "load_results",
    "replay",
    "run_campaign",
]
