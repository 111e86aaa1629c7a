# The thesis square's sidewalk (wheelenv/scenarios/thesis-square.yaml: curb on the left, lawn with
# trees on the right, the same GPS) round a larger block: 90 m x 60 m driven clockwise, ending 15 m
# short of the start (285 m, no stretch driven twice), so a fault schedule of every kind spreads over
# more than 5 minutes of driving: `wheelnav deploy --virtual --scenario
# deploy/virtual/scenarios/block-285m.yaml --faults deploy/virtual/schedules/five_minutes.yaml`.
name: block-285m
description: 285 m round a 90 m x 60 m block; street curb on the left, lawn with trees on the right
thesis: "§3.8.2 (the square's sidewalk, a larger block)"
route:
  source: gpx
  gpx: block_285m.gpx
side: center
world:
  sidewalk: {width_m: 1.8, curb_drop_m: 0.12, left_edge: drop, right_edge: flush, verge_width_m: 6.0}
  obstacles:
    - {kind: tree, s_m: 12.0, lateral_m: -3.0}
    - {kind: tree, s_m: 45.0, lateral_m: -3.5}
    - {kind: tree, s_m: 105.0, lateral_m: -3.0}
    - {kind: tree, s_m: 170.0, lateral_m: -3.5}
    - {kind: tree, s_m: 240.0, lateral_m: -3.0}
gps_preset: gps18-waas
user: cooperative
goal: end
time_limit_s: 600.0
controller:
  nav: {point_radius_m: 1.0}
