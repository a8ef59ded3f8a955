# DQN on the mixed scenario.
base: dqn.yaml
total_steps: 9306112            # the env steps the shipped policies/dqn_mixed reached
env:
  scenario: mixed
  shield: true                  # LiDAR safety shield (32 rays)
  reward:
    shield: 0.1
