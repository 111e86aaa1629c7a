# Tests 2-3 (§3.8.2-3.8.3): the closed square of perimeter 122.3 m around a residence near the École
# Polytechnique, driven clockwise. The route is the desired path itself (surveyed points), so it is the
# sidewalk centreline. Outside (left) the street behind a curb; inside (right) the residence's lawn,
# level with the sidewalk, with trees on it that shade the GPS (§3.8.1: "le trottoir est caché par des
# arbres"). Test 2 is manual (the user's joystick), test 3 NavPointToPoint: same world.
name: thesis-square
description: closed 122.3 m square round a residence; street curb on the left, lawn with trees on the right
thesis: "§3.8.2-3.8.3, tests 2 and 3 (Fig 3.17-3.23)"
route:
  source: gpx
  gpx: thesis_square.gpx
side: center
world:
  sidewalk: {width_m: 1.8, curb_drop_m: 0.12, left_edge: drop, right_edge: flush, verge_width_m: 6.0}
  obstacles:
    - {kind: tree, s_m: 12.0, lateral_m: -3.0}
    - {kind: tree, s_m: 45.0, lateral_m: -3.5}
    - {kind: tree, s_m: 75.0, lateral_m: -3.0}
    - {kind: tree, s_m: 105.0, lateral_m: -3.5}
gps_preset: gps18-waas
user: cooperative
goal: end
time_limit_s: 300.0
controller:
  nav: {point_radius_m: 1.0}   # test 3's R (§3.8.3, §C.4.2)
