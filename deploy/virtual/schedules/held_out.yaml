# Held out: written after the code and the shipped schedule, never run before its measurement.
# Every fault kind but runtime_kill, other times, devices and parameters than every_fault.yaml.
faults:
  - {kind: port_pulled, at_s: 22.0, duration_s: 2.0, params: {device: laser}}
  - {kind: garbage, at_s: 40.0, duration_s: 4.0, params: {device: all, garbage_bytes: 24}}
  - {kind: laser_frozen, at_s: 66.0, duration_s: 4.0, params: {mode: repeat}}
  - {kind: gps_jump, at_s: 85.0, duration_s: 6.0, params: {offset_m: 50.0, bearing_deg: 200.0}}
  - {kind: port_pulled, at_s: 97.0, duration_s: 1.5, params: {device: drive}}
  - {kind: gps_outage, at_s: 125.0, duration_s: 10.0, params: {mode: silent}}
  - {kind: joystick_stuck, at_s: 140.0, duration_s: 4.0, params: {forward: 0.6, turn: 0.5}}
  - {kind: laser_frozen, at_s: 152.0, duration_s: 1.0, params: {mode: silent}}
  - {kind: port_pulled, at_s: 170.0, duration_s: 3.0, params: {device: gps}}
