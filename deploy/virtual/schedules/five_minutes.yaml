# Every fault kind but runtime_kill (its own run: kill.yaml) over 5.5 minutes of driving, on the 285 m
# block (~6.5 min with the stops): wheelnav deploy --virtual --profile hostile --scenario
# deploy/virtual/scenarios/block-285m.yaml --faults deploy/virtual/schedules/five_minutes.yaml.
# 25-45 s apart: each fault meets a chair that drives again after the previous stop.
faults:
  - {kind: laser_frozen, at_s: 20.0, duration_s: 3.0, params: {mode: repeat}}
  - {kind: gps_jump, at_s: 45.0, duration_s: 8.0, params: {offset_m: 30.0, bearing_deg: 90.0}}
  - {kind: garbage, at_s: 75.0, duration_s: 3.0, params: {device: drive}}
  - {kind: port_pulled, at_s: 100.0, duration_s: 4.0, params: {device: gps}}
  - {kind: joystick_stuck, at_s: 130.0, duration_s: 3.0, params: {forward: 1.0, turn: 0.0}}
  - {kind: port_pulled, at_s: 160.0, duration_s: 3.0, params: {device: laser}}
  - {kind: gps_outage, at_s: 190.0, duration_s: 15.0, params: {mode: nofix}}
  - {kind: laser_frozen, at_s: 235.0, duration_s: 2.0, params: {mode: silent}}
  - {kind: port_pulled, at_s: 260.0, duration_s: 2.0, params: {device: drive}}
  - {kind: garbage, at_s: 290.0, duration_s: 3.0, params: {device: all}}
  - {kind: gps_outage, at_s: 320.0, duration_s: 10.0, params: {mode: silent}}
