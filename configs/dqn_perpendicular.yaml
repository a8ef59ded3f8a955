# DQN on the perpendicular scenario.
base: dqn.yaml
seed: 1                         # the shipped policy is seed 1's run
total_steps: 12124160           # the env steps the shipped policies/dqn_perpendicular reached
env:
  scenario: perpendicular
  shield: true                  # LiDAR safety shield over a 128-ray scan, 6 cm margin
  shield_rays: 128
  shield_margin: 0.06
  reward:
    shield: 0.1
