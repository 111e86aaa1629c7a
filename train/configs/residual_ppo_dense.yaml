# wheelnav train: residual PPO, the hazard-dense recipe (issue 6, run 2026-12-12 "v3"; see
# policies/pretrained/MODEL_CARD.md). Differences from residual_ppo.yaml: half the episodes on
# `city-dense` (3x obstacles, trees and holes per metre, short walks, sidewalks 1.2-2.2 m), a dense
# near-miss reward term (true chair-obstacle clearance < 0.15 m), the Lagrangian cost on falls and
# collisions only (cost_margin 0) with a feasible budget (0.1 per episode, λ ≤ 20), the curb-margin
# penalty capped (a chair that left the sidewalk down a curb cut swamped the value targets), and the
# validation model selected on falls + collisions (8 held-out city episodes every 100 k steps).
# 450 k steps, 54 min on this 2-core machine (139 env steps/s, shared with evaluations).
total_steps: 450000
n_envs: 2
seed: 0
shield: true
residual_base: classical
env:
  env: {reward: {cost_margin: 0.0, margin_penalty_max: 1.5}}
  reward: {w_near_miss: 0.05, near_miss_m: 0.15}
randomisation:
  scenarios: {city-dense: 0.5, city: 0.2, thesis-square: 0.075, thesis-line: 0.075, thesis-corridor: 0.075, thesis-wall: 0.075}
  gps_presets: {gps18-waas: 0.5, urban: 0.25, gps18-nowaas: 0.15, rtk: 0.1}
  user_pool: train
  mass_kg: [100.0, 140.0]
  wheel_torque_nm: [34.0, 46.0]
  wheel_friction: [0.7, 1.0]
  castor_friction: [0.03, 0.08]
  start_lateral_m: 0.2
  start_heading_rad: 0.15
ppo:
  learning_rate: 0.0003
  n_steps: 1024
  batch_size: 256
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  target_kl: 0.03
  net_arch: [64, 64]
  log_std_init: -1.2
lagrange:
  enabled: true
  cost_limit: 0.1
  init: 5.0
  lr: 5.0
  max: 20.0
validation:
  every_steps: 100000
  episodes: 8
  scenarios: [city]
  users: heldout
  max_steps: null
  seed: 10000
  select_by: safety
checkpoint_every_steps: 100000
progress_bar: true
