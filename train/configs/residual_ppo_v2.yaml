# wheelnav train: issue 34's second attempt at the learned residual (docs/training.md, "The second attempt").
# Run it as
#   python -m wheelnav train --config train/configs/residual_ppo_v2.yaml --seeds 0,1,2,3,4 --out runs/v2
# Run 8's recipe (residual_ppo.yaml: base imitate, both caps, w_delta 0.2, the near-hole term, 30 %
# city-dense) with what that run lacked:
# - the train pool's users who look at the world, with the perception and judgement impairments (issue 30);
# - failure starts: 30 % of the episodes start 3 s before one of the stack's own first falls or collisions,
#   found on 400 training episodes of the untrained residual (= the stack, base imitate, shield on) from
#   reset seed 20000 (train/failure_starts.py; collected once, in n_envs processes, into
#   <out>/failure_starts.json);
# - a PID Lagrangian (Stooke et al. 2020) on the episode cost instead of the plain multiplier: run 8's λ
#   moved by lr x (cost - budget) only, an integral controller, and ended at 3.25 after 3 events in 142
#   episodes; kp damps the overshoot once failure starts make the cost frequent, kd reacts to a rise;
# - the critic warm-up as rsa does it (deterministic base rollouts, actor frozen) over 100 k steps (5 % of
#   the run), with λ held at its initial value meanwhile;
# - 2 x 10^6 steps (6.6 times run 8's): one seed in about 2 h at this machine's 300-360 env steps/s
#   (issue 34's budget; 10^7 steps would take 8-9 h a seed here), checkpoints every 100 k (a run
#   stopped between checkpoints loses at most 100 k steps).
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
  episodes: 400   # training episodes of the stack searched for events (seeds 20000-20399)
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
