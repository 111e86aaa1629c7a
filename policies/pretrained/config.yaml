total_steps: 300000
n_envs: 2
seed: 0
shield: true
residual_base: imitate
cap_speed: true
cap_turn: true
w_delta: 0.2
env:
  shared:
    contract:
      dv_max_m_s: 1.0
      domega_max_rad_s: 1.5
  reward:
    w_near_hole: 0.1
    near_hole_m: 0.3
    w_residual: 0.0
randomisation:
  scenarios:
    city-dense: 0.3
    city: 0.4
    thesis-square: 0.075
    thesis-line: 0.075
    thesis-corridor: 0.075
    thesis-wall: 0.075
  gps_presets:
    gps18-waas: 0.5
    urban: 0.25
    gps18-nowaas: 0.15
    rtk: 0.1
  user_pool: train
  mass_kg:
  - 100.0
  - 140.0
  wheel_torque_nm:
  - 34.0
  - 46.0
  wheel_friction:
  - 0.7
  - 1.0
  castor_friction:
  - 0.03
  - 0.08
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
  net_arch:
  - 64
  - 64
  log_std_init: -3.0
  critic_warmup_steps: 20000
lagrange:
  enabled: true
  cost_limit: 0.05
  init: 5.0
  lr: 5.0
  max: 10.0
validation:
  every_steps: 0
  episodes: 4
  scenarios:
  - city
  - thesis-square
  users: heldout
  max_steps: null
  seed: 10000
  select_by: safety
checkpoint_every_steps: 40000
progress_bar: true
init_from: null
