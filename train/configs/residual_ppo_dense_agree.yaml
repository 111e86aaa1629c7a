# wheelnav train: residual PPO, run 3 (issue 6, 2026-12-12 "v4"): the hazard-dense recipe of
# residual_ppo_dense.yaml (run 2) with three changes. (1) Residual and override penalties 10x / 2x:
# run 2 lost agreement (0.41 vs classical 0.57 on 200 impaired city episodes) to small, steady
# corrections that bought no safety, and agreement counts a step as followed only within 0.1 of full
# stick. (2) A critic warm-up: for the first 40 k steps only the value net learns, so the first policy
# updates see advantages of the classical behaviour, not of a random critic. (3) Validation on 12
# held-out city episodes. Result (policies/pretrained/MODEL_CARD.md, "Run 3"): 401 k steps in 57 min;
# on 200 impaired city episodes agreement 0.56 (classical 0.57, run 2 0.41), falls + collisions 2.29 per
# km (classical 1.97, overlapping intervals), success 0.54 (= classical). Not shipped.
total_steps: 400000
n_envs: 2
seed: 0
shield: true
residual_base: classical
env:
  env: {reward: {cost_margin: 0.0, margin_penalty_max: 1.5}}
  reward: {w_near_miss: 0.05, near_miss_m: 0.15, w_residual: 0.2, w_override: 0.1}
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
  critic_warmup_steps: 40000
lagrange:
  enabled: true
  cost_limit: 0.1
  init: 5.0
  lr: 5.0
  max: 20.0
validation:
  every_steps: 100000
  episodes: 12
  scenarios: [city]
  users: heldout
  max_steps: null
  seed: 10000
  select_by: safety
checkpoint_every_steps: 100000
progress_bar: true
