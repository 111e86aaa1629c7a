# Test 5 (§3.8.5, Fig 3.33): the final test on a "sidewalk" of polystyrene plates laid in a straight
# line: a raised narrow path with a drop on both sides (Den1 and Den2, §C.4.6 scenario 1), positive
# obstacles on it (boxes) and a negative one (a gap between plates). The plates' thickness and the
# corridor's length are not given in the thesis: 10 cm (the Den test of §C.2.6) and 20 m, our choice.
name: thesis-corridor
description: 20 m straight raised corridor of plates, drops on both sides, boxes and a gap on it
thesis: "§3.8.5, test 5 (Fig 3.33-3.37)"
route:
  source: straight
  length_m: 20.0
  bearing_deg: 30.0
side: center
world:
  sidewalk: {width_m: 1.5, curb_drop_m: 0.10, left_edge: drop, right_edge: drop}
  obstacles:
    - {kind: box, s_m: 7.0, lateral_m: 0.55, length_m: 0.3, width_m: 0.3, height_m: 0.4}
    - {kind: box, s_m: 13.0, lateral_m: -0.55, length_m: 0.3, width_m: 0.3, height_m: 0.4}
  holes:
    - {s_m: 16.5, lateral_m: 0.45, length_m: 0.4, width_m: 0.5, depth_m: 0.10}
gps_preset: gps18-waas
user: cooperative
goal: end
time_limit_s: 90.0
