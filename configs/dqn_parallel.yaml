# DQN on the parallel (curb) scenario.
base: dqn.yaml
total_steps: 14581760           # the env steps the shipped policies/dqn_parallel reached
env:
  scenario: parallel
