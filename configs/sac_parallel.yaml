# SAC on the parallel (curb) scenario.
base: sac.yaml
total_steps: 5111808            # the env steps the shipped policies/sac_parallel reached
env:
  scenario: parallel
