"""The names in a sweep's results folder, and the statuses its rows hold: what the sweep
writes (:mod:`ftcarm.analysis.sweep_store`, :mod:`ftcarm.analysis.sweep_report`) and what reads it
(:mod:`ftcarm.outputs.webreport_sweep`) agree on through this module."""

from __future__ import annotations

from ftcarm.outdir import MANIFEST

__all__ = ["MANIFEST", "RESULTS", "STATUSES", "SUMMARY"]

RESULTS = "results.parquet"
SUMMARY = "summary.md"
STATUSES = ("ok", "diverged", "non-finite state")
