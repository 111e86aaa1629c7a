# §3.7.2, the kidnapping test on the test 3 square: 40 s into the round the chair is lifted and set down
# 15 m further along the sidewalk, turned 10° from it (wheelenv.kidnap); the wheels see nothing. The
# controller must notice (GPS persistently rejected), stop, restart from GPS and rejoin the route.
# Tests 2-3 (§3.8.2-3.8.3): the closed square of perimeter 122.3 m around a residence near the École
# Polytechnique, driven clockwise. The route is the desired path itself (surveyed points), so it is the
# sidewalk centreline. Outside (left) the street behind a curb; inside (right) the residence's lawn,
# level with the sidewalk, with trees on it that shade the GPS (§3.8.1: "le trottoir est caché par des
# arbres"). Test 2 is manual (the user's joystick), test 3 NavPointToPoint: same world.
name: kidnap-square
description: the test 3 square with a kidnapping 40 s in (set down 15 m on, turned 10 deg)
thesis: "§3.7.2 kidnapping, on the §3.8.3 square"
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
kidnap: {at_s: 40.0, move_m: 15.0, turn_deg: 10.0}
