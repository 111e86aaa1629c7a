# Every fault kind but runtime_kill (its own run: wheelnav deploy --virtual --faults with a runtime_kill)
# once, spread over the thesis square's drive (~3 min with the stops), each meeting a moving chair.
faults:
  - {kind: laser_frozen, at_s: 15.0, duration_s: 3.0, params: {mode: repeat}}
  - {kind: gps_jump, at_s: 35.0, duration_s: 8.0, params: {offset_m: 30.0, bearing_deg: 90.0}}
  - {kind: garbage, at_s: 64.0, duration_s: 3.0, params: {device: drive}}
  - {kind: port_pulled, at_s: 72.0, duration_s: 4.0, params: {device: gps}}
  - {kind: joystick_stuck, at_s: 90.0, duration_s: 3.0, params: {forward: 1.0, turn: 0.0}}
  - {kind: port_pulled, at_s: 118.0, duration_s: 3.0, params: {device: laser}}
  - {kind: gps_outage, at_s: 122.0, duration_s: 15.0, params: {mode: nofix}}
  - {kind: laser_frozen, at_s: 145.0, duration_s: 2.0, params: {mode: silent}}
  - {kind: port_pulled, at_s: 160.0, duration_s: 2.0, params: {device: drive}}
