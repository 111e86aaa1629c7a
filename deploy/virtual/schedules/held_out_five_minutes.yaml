# Held out: written and committed before its first run, never run before its measurement, the code
# not changed against it. Every fault kind but runtime_kill over 5.6 minutes on the 285 m block, other
# times, order, devices and parameters than five_minutes.yaml (a stuck stick in reverse, all streams
# garbled with long bursts, a 50 m jump, a silent GPS).
faults:
  - {kind: port_pulled, at_s: 28.0, duration_s: 2.0, params: {device: laser}}
  - {kind: garbage, at_s: 52.0, duration_s: 4.0, params: {device: all, garbage_bytes: 24}}
  - {kind: joystick_stuck, at_s: 80.0, duration_s: 4.0, params: {forward: 0.6, turn: 0.5}}
  - {kind: gps_outage, at_s: 105.0, duration_s: 12.0, params: {mode: silent}}
  - {kind: laser_frozen, at_s: 140.0, duration_s: 4.0, params: {mode: repeat}}
  - {kind: gps_jump, at_s: 170.0, duration_s: 6.0, params: {offset_m: 50.0, bearing_deg: 200.0}}
  - {kind: port_pulled, at_s: 200.0, duration_s: 1.5, params: {device: drive}}
  - {kind: laser_frozen, at_s: 228.0, duration_s: 1.0, params: {mode: silent}}
  - {kind: port_pulled, at_s: 255.0, duration_s: 3.0, params: {device: gps}}
  - {kind: garbage, at_s: 285.0, duration_s: 2.0, params: {device: drive, garbage_bytes: 4}}
  - {kind: joystick_stuck, at_s: 310.0, duration_s: 2.5, params: {forward: -0.5, turn: 0.0}}
  - {kind: gps_outage, at_s: 330.0, duration_s: 8.0, params: {mode: nofix}}
