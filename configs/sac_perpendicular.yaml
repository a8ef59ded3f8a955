# SAC on the perpendicular scenario (the default of `python -m jaxpark.train`).
base: sac.yaml
total_steps: 4800512            # the env steps the shipped policies/sac_perpendicular reached
env:
  scenario: perpendicular
