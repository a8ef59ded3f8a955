# What every algorithm's recipe shares (configs/sac.yaml and configs/dqn.yaml start here), so the
# paper's comparison of SAC, DQN and DDQN trains them alike: same lots, sensors, demonstrations,
# curriculum, network size, batch, buffer and replay ratio. Measurements: docs/results.md.
seed: 0
num_envs: 32
hidden: [128, 128, 128]         # 3 x 128 instead of the paper's 3 x 256: 7x cheaper gradient steps
gamma: 0.99
batch_size: 128
buffer_size: 300000
obs_dtype: float16              # halves the buffer; observations are O(1) numbers
learning_starts: 2000           # random steps only seed the buffer: the pretrained agent acts from the start
updates_per_step: 4             # 4 gradient steps per 32 decisions
action_repeat: 2                # one decision every 2 env steps (0.2 s), the action held for both
grad_clip: 10.0
log_every: 16384
eval_every: 131072
eval_episodes: 64
checkpoint_every: 262144
keep_checkpoints: 2
env:
  n_rays: 32                    # 32 LiDAR rays and no occupancy grid: a 42-number observation
  grid_size: 1
demos:
  # Hybrid A* demonstrations of 1000 training lots: pretraining, a quarter of every batch with an
  # imitation term (weight 1 -> 0.1 over 500k env steps), curriculum starts along them.
  enabled: true
  n_lots: 1000
  seed: 1
  pretrain_steps: 5000
  batch_share: 0.25
  bc_weight: 1.0
  bc_weight_end: 0.1
  bc_decay_steps: 500000
  starts: true
curriculum:
  enabled: true                 # reverse curriculum of starts (plain SAC parked 0 %: docs/results.md)
  walk_min: 0.5
  walk_max: 14.0
  level_step: 0.0005
  up_threshold: 0.6
  down_threshold: 0.3
  p_generator_min: 0.1
  p_generator_max: 0.5
