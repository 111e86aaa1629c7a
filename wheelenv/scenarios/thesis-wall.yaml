# Test 6 (§3.8.6, §C.4.7): a real sidewalk along a building: the street curb on the right (Den1), a
# wall on the left (no Den2: §C.4.6 scenario 2); the chair keeps a fixed distance from the wall. The
# wall also shades the GPS. Length 40 m (the thesis gives none).
name: thesis-wall
description: 40 m straight sidewalk, street curb on the right, building wall on the left
thesis: "§3.8.6, test 6 (Fig 3.38-3.41), §C.4.7 (Fig C.9)"
route:
  source: straight
  length_m: 40.0
  bearing_deg: 300.0
side: center
world:
  sidewalk: {width_m: 1.8, curb_drop_m: 0.12, right_edge: drop, left_edge: wall, wall_gap_m: 0.0}
  obstacles:
    - {kind: pole, s_m: 22.0, lateral_m: -0.75}
gps_preset: gps18-waas
user: cooperative
goal: end
time_limit_s: 120.0
controller:
  wall_follow: true            # test 6: align with the wall where the detector reports one (§C.4.7)
