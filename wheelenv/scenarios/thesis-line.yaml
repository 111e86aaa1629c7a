# Test 4 (§3.8.4): a 45.14 m straight line driven out and back to the start (the robot "came back to
# the start with 50 cm"). Driven on open ground (the parking lot of the campus), so no curbs: the
# §C.4.6 scenario 4 (neither Den1 nor Den2) on a wide strip, room to turn round at the far end.
name: thesis-line
description: 45.14 m straight line out and back on open level ground (no curbs)
thesis: "§3.8.4, test 4 (Fig 3.24-3.32)"
route:
  source: gpx
  gpx: thesis_line.gpx
  out_and_back: true
side: center
world:
  sidewalk: {width_m: 3.0, curb_drop_m: 0.10, left_edge: flush, right_edge: flush, verge_width_m: 5.0,
             end_apron_m: 5.0}   # open ground past both ends: the lot goes on beyond the start point
gps_preset: gps18-waas
user: cooperative
goal: end
time_limit_s: 240.0
controller:
  nav: {point_radius_m: 1.5}   # test 4's R = 1.5 m (§3.8.4)
