# wheelnav train --config train/configs/residual_ppo_run1.yaml --total-steps 150000: run 1, the model
# shipped until 2026-12-22 (policies/pretrained/MODEL_CARD.md, "Run 1"). Residual PPO on SharedControl-v0
# (train/train.py TrainConf; unknown keys are rejected): the network outputs a correction to the bare
# classical arbitration (policies/residual.py, zero-initialised last layer: the untrained policy is the
# thesis' stack with the shield on, the arbitration without its reflexes with the shield off).
total_steps: 240000
n_envs: 2
seed: 0
shield: true
residual_base: classical
env: {}            # a SharedControlConf mapping (env / shared / reward); defaults = wheelenv.shared_control
randomisation:
  scenarios: {city: 0.6, thesis-square: 0.1, thesis-line: 0.1, thesis-corridor: 0.1, thesis-wall: 0.1}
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
  cost_limit: 0.05
  init: 5.0
  lr: 5.0
  max: 50.0
validation:
  every_steps: 40000
  episodes: 4
  scenarios: [city, thesis-square]
  users: heldout
  max_steps: null   # null: each episode runs to its end (the env's time limit truncates it)
  seed: 10000
checkpoint_every_steps: 40000
progress_bar: true
