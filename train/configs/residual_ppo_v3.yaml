# wheelnav train: issue 34's third recipe (docs/training.md, "The second attempt"; docs/experiments.md,
# 2026-12-25 afternoon). Run it as
#   python -m wheelnav train --config train/configs/residual_ppo_v3.yaml --starts-only --out runs/v3
#   python -m wheelnav train --config train/configs/residual_ppo_v3.yaml --seeds 0,1,2,3,4 --out runs/v3
# residual_ppo_v2.yaml (seed 0 trained 2 M steps: a tie with the stack on city-dense) with one change:
# the failure starts come from 2,000 training episodes of the stack (seeds 20000-21999) instead of 400.
# v2's 400 gave 6 starts, each replayed some hundred times in a run; every one of them can be avoided
# inside the residual's action space (handing the blend to the navigator avoids 5 of 5 from 6 s, 4 of 5
# from 3 s), and seed 0 learned 2 of them. 2,000 episodes should give about 30 situations to learn
# from instead of 6. The search is resumable (<out>/failure_starts.json.partial; 4-7 h here).
# Everything else as v2, so that the set's fingerprint (env, randomisation, base) is v2's.
total_steps: 2000000
n_envs: 2
seed: 0
shield: true
residual_base: imitate
cap_speed: true
cap_turn: true
w_delta: 0.2
env:
  shared:
    contract: {dv_max_m_s: 1.0, domega_max_rad_s: 1.5}
  reward:
    w_near_hole: 0.1
    near_hole_m: 0.3
    w_residual: 0.0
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
failure_starts:
  share: 0.3      # of the training episodes
  lead_s: 3.0     # the policy takes over 3 s (30 ticks) before the stack's event
  episodes: 2000  # training episodes of the stack searched for events (seeds 20000-21999)
  seed: 20000
  path: null      # null: <run dir>/failure_starts.json (with --seeds: <out>/failure_starts.json, shared)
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
  log_std_init: -3.0
  critic_warmup_steps: 100000
lagrange:
  enabled: true
  method: pid
  cost_limit: 0.05
  init: 5.0
  kp: 2.0     # on the smoothed cost's excess over the budget
  ki: 5.0     # the plain multiplier's lr: the same integral action
  kd: 5.0     # on a rise of the smoothed cost between rollouts
  ema: 0.8    # rollouts hold a few episodes each: smooth the cost for P and D
  max: 20.0
  hold_during_warmup: true
validation:
  every_steps: 0
  episodes: 4
  scenarios: [city, thesis-square]
  users: heldout
  max_steps: null
  seed: 10000
  select_by: safety
checkpoint_every_steps: 100000
progress_bar: true
