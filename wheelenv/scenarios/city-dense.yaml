# Training only: the city generator (wheelenv.scenarios.generate_city) with about three times the
# hazards per metre on short walks and narrower sidewalks, so that a training episode meets an obstacle,
# a tree or a hole every ~10 m instead of every ~30 m (with impaired users, city episodes give about one
# fall or collision per km: too rare a signal for PPO). Evaluations run on `city`, never on this.
name: city-dense
description: short, hazard-dense city walks (training only)
thesis: "§C.4.4 (near obstacles), §C.4.6 (the four Den scenarios)"
route:
  source: city
gps_preset: gps18-waas
user: train
goal: sample
city:
  loop_prob: 0.0
  block_m: [30.0, 60.0]
  max_legs: 1
  max_blocks_per_leg: 2
  width_m: [1.2, 2.2]
  curb_drop_m: [0.08, 0.15]
  den_probs: [0.4, 0.25, 0.25, 0.1]
  wall_prob: 0.4
  obstacles_per_100m: 8.0
  trees_per_100m: 4.0
  holes_per_100m: 2.0
