# Double DQN on the mixed scenario: the baseline of the paper's comparison (SAC vs DQN vs DDQN).
# Everything but the algorithm keys mirrors configs/sac_mixed.yaml (same env, curriculum, budget,
# network size, batch, buffer, replay ratio) so the comparison is fair; departures are marked DEPARTURE.
algo: ddqn
seed: 0
# The paper's budget (3e6 env steps) does not fit the 30-minute budget here; the run stops at
# whichever comes first, total_steps or time_limit_s (below).
# The shipped policy policies/ddqn_mixed is this config's run up to its best 64-lot evaluation:
# 7077888 env steps in 1191 s here (the 29-minute run went on to 9.86 M env steps; another
# training shared the 2 cores); total_steps makes it reproducible by step count.
total_steps: 7077888
num_envs: 32
# 3 x 128 instead of 3 x 256: one gradient step costs 2.8 ms instead of 20 ms here (7x), and
# gradient steps are the bottleneck of a 30-minute run.
hidden: [128, 128, 128]
actor_lr: 0.0003                # unused by DQN
critic_lr: 0.0003               # unused: the Q net's rate is dqn.lr (same value)
alpha_lr: 0.0003                # unused by DQN
init_alpha: 0.1                 # unused by DQN
target_entropy: null            # unused by DQN
gamma: 0.99
tau: 0.05                       # only with dqn.target_update: polyak
batch_size: 128
buffer_size: 300000
obs_dtype: float16              # halves the buffer; observations are O(1) numbers
# With demonstrations the pretrained Q net acts from the start; 2000 random steps seed the buffer.
learning_starts: 2000
updates_per_step: 4             # 4 gradient steps per 32 decisions
# One decision every 2 env steps (0.2 s), as in the SAC configs. Measured on perpendicular:
# DQN 75.6 % (6.29 M env steps, 14.5 min) and DDQN 71.7 % (8.50 M, 29 min) strict on 1000 fresh
# lots with action_repeat 2, against 42.6 % and 23.2 % after 15 min with action_repeat 1 (all
# runs beside a second training).
action_repeat: 2
grad_clip: 10.0
log_every: 16384
eval_every: 131072
eval_episodes: 64
checkpoint_every: 262144
keep_checkpoints: 2
# Wall-clock cap (demonstration planning and compile included): 29 min, inside the 30-minute budget.
time_limit_s: 1740
env:
  scenario: mixed
  # 32 LiDAR rays and no occupancy grid (grid_size 1): the observation shrinks from 329 to 42
  # numbers; the rays already see every box, and the first layer was a third of the compute.
  n_rays: 32
  grid_size: 1
  # The LiDAR safety shield (jaxpark/shield.py): a decision whose sweep (the held action, then a
  # full brake) would run into a LiDAR return is braked instead, and reward.shield = 0.1 is
  # charged for it. Half the failures without it were collisions, most with pillars and cones.
  # Measured (runs beside a second training, 1000 fresh lots): DDQN 32.6 % strict without it
  # (8.63 M env steps, 20 min), 41.8 % with it (9.78 M, 29 min).
  shield: true
  # DEPARTURE from configs/sac_mixed.yaml: the shield checks a 128-ray scan with 0.06 m of margin
  # (the DQN / DDQN perpendicular setting), and the policy sees that scan as 32 sector minima
  # (lidar_reduce: min): the nearest return within +-5.6 degrees of each observed ray, so 0.3 m
  # cones between the 32 directions show up (EnvConfig.lidar_reduce). Measured (29-minute runs
  # beside a second training, 1000 fresh lots / the 20 case files): 41.6 % / 35 % with the
  # 32-ray shield and the 32 subsampled rays; 34.4 % with the 128-ray shield alone (45 % timeouts);
  # 50.9 % / 40 % with the 128-ray shield and the sector minima (18.5 % collisions, 30 % timeouts).
  shield_rays: 128
  shield_margin: 0.06
  lidar_reduce: min
  reward:
    shield: 0.1
demos:
  # Hybrid A* demonstrations, as for SAC (see configs/sac_perpendicular.yaml): 1000 lots planned
  # and tracked with actions snapped to the grid below, 5000 pretraining steps, a quarter of
  # every batch from them with DQfD's large-margin loss (margin 0.8, weight 1 -> 0.1 over 500k
  # env steps), curriculum starts along them.
  enabled: true
  n_lots: 1000
  seed: 1
  pretrain_steps: 5000
  batch_share: 0.25
  bc_weight: 1.0
  bc_weight_end: 0.1
  bc_decay_steps: 500000
  margin: 0.8
  starts: true
curriculum:
  # Reverse curriculum of starts (DESIGN §10: plain SAC found 0 % strict in 10 min).
  enabled: true
  walk_min: 0.5
  walk_max: 14.0
  level_step: 0.0005
  up_threshold: 0.6
  down_threshold: 0.3
  p_generator_min: 0.1
  p_generator_max: 0.5
dqn:
  # DQN-only keys (jaxpark.agents.DQNConfig). 7 steer x 5 throttle = 35 actions: DEPARTURE from
  # the 5 x 3 default, measured: the tracker parked only 23 of 60 Hybrid A* plans with its
  # actions snapped to 5 x 3, and 60 of 60 with 7 x 5. Throttle is an acceleration, so -1 brakes
  # then reverses, 0 holds the speed, +1 accelerates (the speed stays on a 0.1 m/s lattice, so
  # a standstill is exact).
  double: true                  # algo ddqn forces it on anyway
  steer_bins: [-1.0, -0.667, -0.333, 0.0, 0.333, 0.667, 1.0]
  throttle_bins: [-1.0, -0.5, 0.0, 0.5, 1.0]
  lr: 0.0003
  # epsilon starts low: the pretrained Q net already parks some lots, and random actions in a
  # 20 cm tolerance undo that (the paper's DQN starts at 1.0 without demonstrations).
  eps_start: 0.2
  eps_end: 0.02
  eps_decay_steps: 300000       # env steps after learning_starts
  eps_schedule: linear
  target_update: hard           # copy every target_period gradient steps (16000 env steps here)
  target_period: 1000
  loss: huber
  huber_delta: 1.0
