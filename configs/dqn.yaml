# DQN, the paper's value-based baseline, on the shared recipe (configs/common.yaml, as SAC).
base: common.yaml
algo: dqn
dqn:
  # 7 steer x 5 throttle = 35 actions (the tracker parks the demonstrations on it; 5 x 3: a third).
  steer_bins: [-1.0, -0.667, -0.333, 0.0, 0.333, 0.667, 1.0]
  throttle_bins: [-1.0, -0.5, 0.0, 0.5, 1.0]
  lr: 0.0003
  eps_start: 0.2                # low: the pretrained Q net already parks, random actions undo it
  eps_end: 0.02
  eps_decay_steps: 300000       # env steps after learning_starts
  target_period: 1000           # gradient steps between target copies (16000 env steps here)
  huber_delta: 1.0
  margin: 0.8                   # DQfD large margin on the demonstration rows
