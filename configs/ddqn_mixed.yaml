# Double DQN on the mixed scenario.
base: ddqn.yaml
total_steps: 7077888            # the env steps the shipped policies/ddqn_mixed reached
env:
  scenario: mixed
  shield: true                  # LiDAR safety shield over a 128-ray scan, 6 cm margin
  shield_rays: 128
  shield_margin: 0.06
  lidar_reduce: min             # the policy sees the shield's scan as 32 sector minima
  reward:
    shield: 0.1
