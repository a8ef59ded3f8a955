# SAC on the perpendicular scenario (the default of `python -m jaxpark.train`).
# Paper, Table I: batch 128, gamma 0.99, tau 0.05, 3 x 256 ReLU, 3000 episodes x 1000 steps.
# Departures, each measured on this shared 2-core machine (see benchmarks/sac_methods.py and
# the report of issue #4):
algo: sac
seed: 0
# The paper's budget (3e6 env steps) does not fit the 30-minute budget here; the run stops at
# whichever comes first, total_steps or time_limit_s (below). Measured 2026-12-14 with load
# average 6-12 on the 2 cores: 590k env steps in 22 min (the first 131k, compile included, took
# 13.5 min; later ~1000 env steps/s, i.e. ~125 gradient steps/s).
total_steps: 1600000
num_envs: 32
# 3 x 128 instead of 3 x 256: one gradient step costs 2.8 ms instead of 20 ms here (7x), and
# gradient steps are the bottleneck of a 30-minute run.
hidden: [128, 128, 128]
actor_lr: 0.0003
critic_lr: 0.0003
alpha_lr: 0.0003
init_alpha: 0.1
target_entropy: null            # -|A| = -2
gamma: 0.99
tau: 0.05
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
# Wall-clock cap (compile included) so a run fits the 30-minute budget on this shared machine.
time_limit_s: 1320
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
