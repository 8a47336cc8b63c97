"""Run folders, metrics, figures and reports: everything made from data after a run."""
# floor_plot: figure of a floor map (height, downhill arrows, floor area), as `flatfloor floor show` draws it.
