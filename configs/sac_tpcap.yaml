# SAC on TPCAP-like lots of polygons (issue 23): the TPCAP car in 28 x 28 m lots with a bay or a
# curb gap among parked-car quadrilaterals, kerbs and islands (jaxpark/scenarios.py, "tpcap").
base: sac.yaml
total_steps: 6560640            # the env steps the shipped policies/sac_tpcap reached (19.5 min on one core, stopped by Ctrl-C)
eval_every: 262144              # an evaluation costs ~3 s here: half as often as common.yaml
checkpoint_every: 1048576
action_repeat: 3                # one decision every 0.3 s (as sac_mixed)
n_step: 3                       # 3-step replay targets
sac:
  policy_avg: 0.0001            # evaluate and ship a Polyak average of the actor
env:
  scenario: tpcap
  car: tpcap
  lot_width: 28.0
  lot_height: 28.0
  reward:
    progress: 0.0               # progress along the Reeds-Shepp distance, not the straight line
    rs_progress: 1.0
