# Hybrid A* with Reeds-Shepp shots (jaxpark.planners.hybrid_astar.HybridAStarConfig, in .config).
# Load with jaxpark.planners.hybrid_astar.load_hybrid_astar_config("configs/hybrid_astar.yaml"),
# or `python -m jaxpark.plan --method hybrid_astar --config configs/hybrid_astar.yaml --set key=value`.
# Lengths in metres, times in seconds. These values equal the dataclass defaults.

# --- Search grid: each cell (x, y, yaw) keeps the first, cheapest continuous pose reaching it.
xy_resolution: 0.5        # m, cell size in x and y
yaw_bins: 72              # heading cells over 360 degrees (72: 5 degrees)

# --- Motion primitives: constant-curvature arcs, forwards and in reverse.
steer_samples: 5          # steering angles per direction, evenly from full left to full right lock
curvature_scale: 1.0       # plan within this share of the curvature limit (demonstrations use 0.9: tracking headroom)
step_length: 0.0          # m, arc length of a primitive; 0 = one grid cell diagonal
min_step_length: 0.2      # m, a primitive that collides further on is cut back to its last free
                          #    sample if at least this long (creeping out of tight spots; 0 = off)

# --- Costs, in metres of driving (g = sum of these along the path).
reverse_cost: 1.5         # multiplies the length driven in reverse
gear_switch_cost: 2.0     # added at each change between forward and reverse
steer_cost: 0.1           # added per metre driven at full lock (scaled by |steer| / max_steer)
steer_change_cost: 0.2    # added per full-lock change of steering between consecutive primitives
heuristic_weight: 4.0     # f = g + weight * h; 1 = classical A*, larger = greedier and faster
                          #    (4 since 2026-12-16: every TPCAP case within 1 s; 1.5 needed 9 s on Case19)

# --- Heuristic h = max(obstacle-free Reeds-Shepp length, 2-D grid Dijkstra through the obstacles).
grid_resolution: 0.5      # m, cell size of the 2-D Dijkstra for the footprint centre
rs_table_resolution: 0.25 # m, x/y step of the Reeds-Shepp length table (built once per process)
rs_table_extent: 10.0     # m, the table covers |x|, |y| <= extent around the target
rs_far_resolution: 1.0    # m, x/y step of a coarser table beyond it, as far as the lot's diagonal
                          #    (so far off the heading still counts); 0 = Euclid beyond rs_table_extent

# --- Collisions: exact oriented-box separating-axis tests (same math as jaxpark.geometry).
margin: 0.05              # m, footprint inflation on every side
collision_step: 0.05      # m, most arc length between checked poses; the sweep between two
                          #    checked poses stays inside the inflated footprints when
                          #    margin >= collision_step / 2 * (1 + max_curvature * corner radius)

# --- Analytic Reeds-Shepp shots to the goal (and, with two trees, to the other tree's nodes).
shot_every: 5             # try a shot at most every N expansions ...
shot_distance: 15.0       # m, ... from nodes whose Reeds-Shepp heuristic is below this
shot_near: 2.0            # m, a node at heuristic h shoots every max(1, h / shot_near) expansions
shot_candidates: 6        # Reeds-Shepp words per shot checked for collisions, shortest first
shot_targets: 2           # with two trees: nodes of the other tree a shot aims at (best first)
shot_backoff: 50          # a tree's shot interval grows by its base value per this many failed
                          #    shots (cluttered lots: fewer futile shots); 0 = never
direction: both           # forward (start -> goal), backward (goal -> start: unparking) or both
                          #    (two trees, interleaved, joined by shots)
refine_levels: 2          # a tree whose open list runs dry (cells too coarse for a tight spot)
                          #    restarts on a grid twice as fine, at most this many times

# --- Tight spots (a car in a narrow slot): a node from which no primitive gets as far as
#     `tight_reach` of its length with `margin` is expanded again with `tight_margin` (poses
#     checked finely enough for that margin to cover the sweep); there cut primitives down to
#     `tight_min_step_length` are kept and the children are told apart on cells of `tight_cell`
#     and `tight_yaw_bins`.
tight_margin: 0.02        # m, footprint inflation in tight spots (<= margin; 0 = no tight mode)
tight_reach: 0.75         # share of a primitive's length that some primitive must get as far as
                          #    for a node not to be tight
tight_min_step_length: 0.05  # m, shortest cut primitive kept in a tight spot
tight_cell: 0.025         # m, x/y cell of the children of tight nodes
tight_yaw_bins: 1440      # their heading cells over 360 degrees (1440: 0.25 degree)

# --- Limits of one search.
time_limit_s: 1.0         # s, budget of one search; the best partial path is returned when it runs out;
                          #    0 = no clock: only max_expansions stops the search, so a plan does not
                          #    depend on the machine (node_budget_config(); demonstrations)
time_limit_clock: cpu     # cpu: this process's CPU time (the same budget on a busy shared machine);
                          #    wall: elapsed real time
max_expansions: 20000     # node expansions over both trees

# --- Moving obstacles: planned around as static boxes where they stand at t = 0; then the start
#     is delayed, 0.5 s at a time, until the pedestrians predicted along the path (the simulator's
#     law, yielding to the car) meet it nowhere (jaxpark.planners.hybrid_astar.waiting).
wait_for_moving_s: 10.0   # s, the longest wait; 0 = never wait

# --- Speed profile of the returned trajectory (DESIGN.md section 2).
dt: 0.1                   # s, sample period
max_speed: 2.5            # m/s
max_accel: 2.0            # m/s^2; each gear run starts and ends at rest
