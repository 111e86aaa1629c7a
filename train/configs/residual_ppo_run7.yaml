# wheelnav train: run 7's recipe (shipped 2026-12-23 until run 8, policies/pretrained/MODEL_CARD.md): run 6's recipe
# (residual_ppo_run6.yaml) with the turn cap as well: the residual turns the chair between the user's yaw rate and
# the stack's, never beyond either (policies.residual.ResidualConf.cap_turn). Run 6's recipe: residual PPO on
# SharedControl-v0 (train/train.py TrainConf; unknown keys are rejected). The base is `imitate`: the
# contract's action nearest to the classical stack's command, so the untrained policy is the stack even
# with the shield off; the residual has the chair's own authority (dv 1.0 m/s, domega 1.5 rad/s), a trust
# region toward the base (w_delta), PPO-Lagrangian with lambda <= 10, exploration std 0.05, and the speed
# cap: the residual may slow or steer the chair, never drive it faster than the stack's command
# (policies.residual.ResidualConf.cap_speed).
total_steps: 300000
n_envs: 2
seed: 0
shield: true
residual_base: imitate
cap_speed: true
cap_turn: true
w_delta: 1.0   # trust region toward the base (policies.residual.ResidualActionWrapper)
env:
  shared:
    contract: {dv_max_m_s: 1.0, domega_max_rad_s: 1.5}
  reward:
    w_residual: 0.0   # the base's own residual is the stack's braking; the stick term charges departures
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
  log_std_init: -3.0   # std 0.05 of the bounds: 0.05 m/s, 0.075 rad/s
  critic_warmup_steps: 20000
lagrange:
  enabled: true
  cost_limit: 0.05
  init: 5.0
  lr: 5.0
  max: 10.0
validation:
  every_steps: 0   # 4 episodes cannot tell models apart; the checkpoints are evaluated paired with the base
  episodes: 4
  scenarios: [city, thesis-square]
  users: heldout
  max_steps: null   # null: each episode runs to its end (the env's time limit truncates it)
  seed: 10000
  select_by: safety  # fewest falls + collisions, then success, then return
checkpoint_every_steps: 40000
progress_bar: true
