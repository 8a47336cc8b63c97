# A straight line between two zero-velocity states across the slope between the
# local maximum near (1.75, 1.5) and the minimum near (0.5, 1.5) (the paper's first
# hardware run), as a waypoint file: `flatfloor run examples/line.yaml --out DIR`.
waypoints:
  - {t: 0.0,  x: 0.5,  y: 1.5, theta: 0.0}
  - {t: 40.0, x: 1.75, y: 1.5, theta: 0.0}
planner:
  knots_per_segment: 21
  R: 1.0
