# SAC (the paper's Table I: batch 128, gamma 0.99, tau 0.05) on the shared recipe; the
# per-scenario files (sac_perpendicular.yaml, ...) start here.
base: common.yaml
algo: sac
sac:
  actor_lr: 0.0003
  critic_lr: 0.0003
  alpha_lr: 0.0003
  init_alpha: 0.1
  target_entropy: null          # -|A| = -2
  tau: 0.05
