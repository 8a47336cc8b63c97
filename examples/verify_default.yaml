# A small verification campaign of the default preset: the paper's straight line
# (40 s) on the flat floor and on the default map, two modulator thresholds, ten
# seeds each: 40 runs. `flatfloor campaign examples/verify_default.yaml --out DIR`
# (docs/campaigns.md). Bounds: the design's circle figures (docs/tuning.md) with margin.
name: verify_default
scenarios: [line]
floors: [flat, default]
presets: [default]
grid:
  modulator.threshold: [0.7, 0.8]
seeds: 0..9
criteria:
  - "e_xy_p95 <= 0.01"        # 95 % of runs within 1 cm mean error
  - "e_xy_max_max <= 0.03"    # no run ever more than 3 cm off
  - "firings_per_s_max <= 4"
  - "diverged == 0"
