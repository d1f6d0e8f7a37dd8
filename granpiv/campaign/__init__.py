"""Campaigns: many videos analysed alike, here or on a Dask cluster, and their ensembles.

- :mod:`granpiv.campaign.manifest`: the TOML manifest and the short form's videos -> jobs;
- :mod:`granpiv.campaign.runner`: :func:`run_campaign` (serially, ``--jobs N`` processes or
  ``dask.distributed``) and the one-video task :func:`run_job`;
- :mod:`granpiv.campaign.summary`: ``summary.csv``, ``summary.json``, ``index.html``;
- :mod:`granpiv.campaign.ensemble`: ``granpiv ensemble``'s file from result files (the
  averaging itself is :mod:`granpiv.analysis.ensemble`).

This layer sits above :mod:`granpiv.pipeline` (it calls ``analyze_video`` per video) and
:mod:`granpiv.figures` (each video's plots), below the CLI.
"""

from granpiv.campaign.manifest import Job, jobs_from_paths, read_manifest
from granpiv.campaign.runner import COLUMNS, run_campaign, run_job

__all__ = ["COLUMNS", "Job", "jobs_from_paths", "read_manifest", "run_campaign", "run_job"]
