"""Campaigns: a mission, the thesis suite or a generated family of layouts flown over many
seeds and config overrides, with pass rates and distributions (``mocapnav campaign``).

    from mocapnav.campaign import Campaign, run_campaign, parse_seeds
    result = run_campaign(Campaign(Path("out"), mission=Path("missions/crowded.yaml"),
                                   seeds=parse_seeds("0-63")), jobs=2)
    result.doc["criteria"]
"""

from mocapnav.campaign.campaign import Campaign, CampaignResult, Plan, plan, run_campaign
from mocapnav.campaign.families import generate
from mocapnav.campaign.layouts import LayoutOptions
from mocapnav.campaign.overrides import OverrideSet, parse_sets
from mocapnav.campaign.ranges import format_seeds, parse_range, parse_seeds
from mocapnav.campaign.runner import RunSpec, run_one

__all__ = ["Campaign", "CampaignResult", "LayoutOptions", "OverrideSet", "Plan", "RunSpec",
           "format_seeds", "generate", "parse_range", "parse_seeds", "parse_sets", "plan",
           "run_campaign", "run_one"]
