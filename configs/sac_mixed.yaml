# SAC on the mixed scenario (bays and curbs, pillars, sometimes pedestrians).
# Paper, Table I: batch 128, gamma 0.99, tau 0.05, 3 x 256 ReLU, 3000 episodes x 1000 steps.
# Departures, each measured on this shared 2-core machine (see benchmarks/sac_methods.py and
# the report of issue #4):
algo: sac
seed: 0
# The paper's budget (3e6 env steps) does not fit the 30-minute budget here; the run stops at
# whichever comes first, total_steps or time_limit_s (below). Beside another training on the 2
# cores a perpendicular run makes ~2 700 env steps/s (two per decision, ~170 gradient steps/s).
# The shipped policy policies/sac_mixed is this config's final (averaged) policy of a 29-minute
# run with the 2 cores to itself (but for ~7 minutes of evaluations early on): 7768320 env steps
# in 1748 s (~4 400 env steps/s; with the brake shield ~7 000). total_steps makes it
# reproducible by step count.
total_steps: 7768320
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
# DEPARTURE: the policy evaluated and shipped is a Polyak average of the online actor (rate
# 1e-4 per gradient step, ~10 000 steps or ~40 s of training; jaxpark.agents.sac.average_actor).
# The online actor explores and learns as before. Measured, 29-minute runs alone on the 2 cores,
# strict on 1000 fresh lots, averaged against the online actor of the same run
# (OUT/policy_online): seed 0 70.7 % vs 65.5 %, seed 1 70.2 % vs 69.1 %, seed 2 72.7 % vs 64.7 %;
# on the 20 case files 65 / 50 / 55 % vs 60 / 70 / 60 %.
policy_avg: 0.0001
batch_size: 128
buffer_size: 300000
obs_dtype: float16              # halves the buffer; observations are O(1) numbers
# With demonstrations the pretrained actor explores from the start; 2000 random steps only
# seed the buffer (10000 without them).
learning_starts: 2000
# 4 gradient steps per 32 decisions. Measured on mixed (29 minutes alone, n_step 3, 1000 fresh
# lots): 8 make 2 800 env steps/s instead of 6 500 and reach 59.0 % (4.34 M env steps); 2 make
# 10 000 but their 64-lot evaluations trailed (stopped at 20 min).
updates_per_step: 4
# One decision every 2 env steps (0.2 s), each action held for both: the same gradient steps
# cover twice the driving, and an episode is half as many decisions for gamma to bridge.
# Measured on perpendicular, sharing the 2 cores with a second training: 87.3 % strict on 1000
# fresh lots after 15 min (2.13 M env steps) with action_repeat 2; with action_repeat 1, 84 %
# (64-lot evaluation) after 23 min (1.84 M env steps), and 86.0 % after 13.7 min alone.
# DEPARTURE for mixed: one decision every 3 env steps (0.3 s), measured together with the
# Reeds-Shepp shaping and the sector minima below.
action_repeat: 3
# DEPARTURE: 3-step returns (n_step; the replay sums up to 3 rewards of a lot, cut at episode
# ends, and bootstraps with gamma**m). Measured, 29-minute runs with the 2 cores to themselves,
# strict on 1000 fresh lots of the final policies: 64.1 % with 1-step targets (10.79 M env
# steps), 68.5 % with 3-step (10.09 M); their 64-lot evaluations from 4 M env steps on averaged
# 50 % and 57 %. n_step 5: 65.2 % (9.76 M env steps).
n_step: 3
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
  # The LiDAR casts 128 rays and the policy sees them as 32 sector minima (the nearest return
  # within +-5.6 degrees of each observed direction): a 0.3 m cone between two of 32 rays still
  # shows.
  lidar_rays: 128
  lidar_reduce: min
  # The LiDAR safety shield (jaxpark/shield.py): a decision whose sweep (the held action, then a
  # full brake) would run into a LiDAR return is braked instead, and reward.shield = 0.1 is
  # charged for it. Half the failures without it were collisions, most with pillars and cones.
  # Measured (29-minute runs beside a second training, 1000 fresh lots): 38.4 % strict without
  # it (4.44 M env steps), 45.9 % with it (3.33 M) and 49.9 % at its best evaluation (2.88 M).
  shield: true
  # DEPARTURE: the shield checks all 128 rays of the scan with 0.06 m of margin (instead of 32
  # rays, every 4th, with 0.03 m). Measured, 29-minute runs alone on the 2 cores, averaged
  # actors, strict on 1000 fresh lots / on the 20 case files: seed 0 73.1 % / 70 % (70.7 % /
  # 65 % with the 32-ray shield), seed 1 69.7 % / 70 %; fewer collisions (10-12 % against 23-25 %),
  # more timeouts (17-19 % against 4-7 %): the car stands beside a cone the shield will not let
  # it approach, and the brake stops every motion the policy asks for.
  shield_rays: 128
  shield_margin: 0.06
  # DEPARTURE: a blocked action becomes the clear action nearest to it (of a 7 x 4 grid) instead
  # of a brake, so the car steers away from what blocks it. Measured, seed 0, 29 minutes alone:
  # 78.8 % strict on 1000 fresh lots (11.0 % collisions, 10.2 % timeouts) and 70 % of the case
  # files in 7.77 M env steps (the 28 extra sweeps per decision cost 40 % of them), against
  # 73.1 % / 70 % with the brake; the brake-trained policies deployed with it: 81.5 % and 79.7 %.
  # Seed 1 (26 minutes, the test suite sharing the cores for 12): 78.8 % / 70 % (7.33 M).
  shield_substitute: nearest
  reward:
    shield: 0.1
    # Progress is rewarded along the Reeds-Shepp distance to the parked pose (the obstacle-free
    # length a car that drives both ways still has to go) instead of the straight-line distance:
    # from a start anywhere in the lot the straight line points the car at the spot from the
    # wrong side, and the policy dithered in open space several metres away.
    # Measured (29-minute runs beside a second training, strict on 1000 fresh lots at each run's
    # best 64-lot evaluation): 49.7 % with none of the three changes (the previous shipped run);
    # sector minima 48.6 %; sector minima and action_repeat 3 50.1 %; Reeds-Shepp shaping alone
    # 51.4 %; all three 58.2 % (and 50 % of the 20 case files, against 40 %). All three, with
    # the 2 cores to itself (10.8 M env steps): 64.1 % (60 % of the case files); and with
    # n_step 3, 68.5 % (60 %); with the averaged actor (policy_avg), 70.7 % (65 %); with the
    # 128-ray shield, 73.1 % (70 %); and with the nearest substitute, 78.8 % (70 %).
    progress: 0.0
    rs_progress: 1.0
demos:
  # Hybrid A* demonstrations (jaxpark/agents/demos.py), the method that made SAC park: 1000
  # training lots planned (~20 s) and tracked in the env; 5000 pretraining gradient steps on
  # them; a quarter of every batch from them with a behaviour-cloning term on the actor (weight
  # 1 -> 0.1 over 500k env steps); curriculum starts along them. Measured on perpendicular, 10
  # min each: the reverse curriculum alone 2-6 % strict on generator starts, with demonstrations
  # 56-67 % (64-lot evaluations; see the README).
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
  # Reverse curriculum of starts (DESIGN §10: plain SAC found 0 % strict in 10 min). With
  # demos.starts the starts are demonstration states U * level of the way back from the spot.
  enabled: true
  walk_min: 0.5
  walk_max: 14.0
  level_step: 0.0005
  up_threshold: 0.6
  down_threshold: 0.3
  p_generator_min: 0.1
  p_generator_max: 0.5
