# Double DQN on the perpendicular scenario.
base: ddqn.yaml
total_steps: 10010624           # the env steps the shipped policies/ddqn_perpendicular reached
env:
  scenario: perpendicular
  shield: true                  # LiDAR safety shield over a 128-ray scan, 6 cm margin
  shield_rays: 128
  shield_margin: 0.06
  reward:
    shield: 0.1
