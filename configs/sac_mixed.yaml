# SAC on the mixed scenario (bays and curbs, pillars, sometimes pedestrians), trained with the
# Reeds-Shepp finish in the loop and the paper's two sensors (docs/results.md §12).
base: sac.yaml
total_steps: 2758080            # the env steps the shipped policies/sac_mixed reached (18.5 min)
deploy_env: [shield_map=true, finish_detour=1.0, shield_recover=4, guide=2]   # deployed: the shield reads the lot's
                                # map, the finish may detour, a car held by the shield 4 decisions backs off, and
                                # from its second back-off on follows the lattice guide for a while (results §12, §19)
action_repeat: 3                # one decision every 0.3 s
n_step: 3                       # 3-step replay targets
sac:
  policy_avg: 0.0001            # evaluate and ship a Polyak average of the actor
env:
  scenario: mixed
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
    progress: 0.0               # progress along the Reeds-Shepp distance, not the straight line
    rs_progress: 1.0
