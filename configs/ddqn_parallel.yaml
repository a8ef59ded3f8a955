# Double DQN on the parallel (curb) scenario.
base: ddqn.yaml
total_steps: 13434880           # the env steps the shipped policies/ddqn_parallel reached
env:
  scenario: parallel
