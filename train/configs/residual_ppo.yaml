# wheelnav train: the shipped model's recipe (run 8, policies/pretrained/MODEL_CARD.md): run 7's recipe
# (residual_ppo_run7.yaml: run 6's with the turn cap) given a denser safety signal. Runs 1-7 saw 6-8 falls or
# collisions in 300 k steps, too rare for PPO to learn from, and the trust region (w_delta 1.0) held the
# residual at its base (mean |delta| 0.03). Under the speed and turn caps the residual can only slow the
# chair or blend the user's and the stack's turns, so the trust region guards against little. Changes:
# w_delta 1.0 -> 0.2; a dense near-hole term (a wheel or castor within 0.3 m of a hole, ground truth,
# training only: SharedRewardConf.w_near_hole); 30 % of the episodes on city-dense (3x obstacles, trees
# and holes per metre).
total_steps: 300000
n_envs: 2
seed: 0
shield: true
residual_base: imitate
cap_speed: true
cap_turn: true
w_delta: 0.2   # trust region toward the base (policies.residual.ResidualActionWrapper)
env:
  shared:
    contract: {dv_max_m_s: 1.0, domega_max_rad_s: 1.5}
  reward:
    w_near_hole: 0.1  # per step at a hole's rim, falling linearly to 0 at near_hole_m
    near_hole_m: 0.3
    w_residual: 0.0   # the base's own residual is the stack's braking; the stick term charges departures
randomisation:
  scenarios: {city-dense: 0.3, city: 0.4, thesis-square: 0.075, thesis-line: 0.075, thesis-corridor: 0.075, thesis-wall: 0.075}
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
