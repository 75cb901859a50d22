"""Campaigns: Monte-Carlo robustness and design sweeps, on this machine or on a Dask cluster.

:func:`load_config` validates a campaign.yaml (:mod:`synth.campaign.config`),
:func:`run_campaign` runs or resumes it into a folder's SQLite store
(:mod:`synth.campaign.run`), and :func:`write_report` writes summary.json and the figures
from that store alone (:mod:`synth.campaign.report`).
"""

from __future__ import annotations

from synth.campaign.config import CampaignConfig, load_config, parse_config
from synth.campaign.report import summarize, wilson, write_report
from synth.campaign.run import CampaignRun, run_campaign

__all__ = ["CampaignConfig", "CampaignRun", "load_config", "parse_config", "run_campaign", "summarize",
           "wilson", "write_report"]
