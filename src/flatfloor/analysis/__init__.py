"""Run folders, metrics, figures and reports: everything made from data after a run."""
