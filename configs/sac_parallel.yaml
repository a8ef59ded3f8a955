# SAC on the parallel (curb) scenario, trained with the Reeds-Shepp finish in the loop and the
# 128-ray safety shield (docs/results.md §12).
base: sac.yaml
total_steps: 3162112            # the env steps the shipped policies/sac_parallel reached (20 min)
deploy_env: [shield_map=true, finish_detour=1.0]   # deployed: the shield reads the lot's map, the finish may detour (results §12, §13)
env:
  scenario: parallel
  finish: reeds_shepp           # a checked Reeds-Shepp path drives the car in once one is clear
  grid_size: 8                  # the occupancy-grid camera: 8 x 8 cells of 1.5 m around the car
  grid_cell: 1.5
  lidar_rays: 128               # cast 128 rays, observe them as 32 sector minima
  lidar_reduce: min
  shield: true                  # LiDAR safety shield over all 128 rays, 6 cm margin
  shield_rays: 128
  shield_margin: 0.06
  shield_substitute: nearest    # a blocked action becomes the nearest clear one, not a brake
  reward:
    shield: 0.1                 # charged per shielded decision
