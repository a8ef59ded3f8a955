# DQN on the perpendicular scenario: the baseline of the paper's comparison (SAC vs DQN vs DDQN).
# Everything but the algorithm keys mirrors configs/sac_perpendicular.yaml (same env, curriculum, budget,
# network size, batch, buffer, replay ratio) so the comparison is fair; departures are marked DEPARTURE.
algo: dqn
seed: 0
# The paper's budget (3e6 env steps) does not fit the 30-minute budget here; the run is sized by
# wall time instead (about 25 min including compile on a loaded 2-core machine).
total_steps: 1600000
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
learning_starts: 10000
updates_per_step: 4             # 4 gradient steps per 32 env steps (replay ratio 1/8)
grad_clip: 10.0
log_every: 16384
eval_every: 131072
eval_episodes: 64
checkpoint_every: 262144
keep_checkpoints: 2
env:
  scenario: perpendicular
  # 32 LiDAR rays and no occupancy grid (grid_size 1): the observation shrinks from 329 to 42
  # numbers; the rays already see every box, and the first layer was a third of the compute.
  n_rays: 32
  grid_size: 1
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
  # DQN-only keys (jaxpark.agents.DQNConfig). 5 steer x 3 throttle = 15 actions: full/half lock
  # both ways and straight; throttle is an acceleration, so -1 brakes then reverses, 0 holds the
  # speed, +1 accelerates (the speed stays on a 0.2 m/s lattice, so a standstill is exact).
  double: false
  steer_bins: [-1.0, -0.5, 0.0, 0.5, 1.0]
  throttle_bins: [-1.0, 0.0, 1.0]
  lr: 0.0003
  eps_start: 1.0
  eps_end: 0.05
  eps_decay_steps: 250000       # env steps after learning_starts (~15 % of the budget)
  eps_schedule: linear
  target_update: hard           # copy every target_period gradient steps (8000 env steps here)
  target_period: 1000
  loss: huber
  huber_delta: 1.0
