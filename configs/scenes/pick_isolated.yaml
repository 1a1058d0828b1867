# berry_env/PickIsolated-v0: one ripe berry alone (paper Table II setting).
# Units are in the key names; every [low, high] is sampled uniformly unless noted.
clusters: [1, 1]                  # clusters along the row (Harvest: several)
cluster_spacing_mm: [120, 150]    # distance between neighbouring clusters' targets
neighbours: [0, 0]                # berries besides the target (integers, inclusive)
neighbour_distance_mm: [30, 60]   # horizontal distance of a neighbour's axis from the target's
neighbour_height_mm: [-20, 20]    # vertical offset of a neighbour's calyx from the target's
unripe_fraction: 0.5              # share of neighbours that are unripe (green/white, smaller)
leaves: [0, 0]                    # leaflets near the target
leaf_size_mm: [40, 70]            # leaflet length (width 0.8 x length)
leaf_distance_mm: [25, 60]        # horizontal distance of a leaf centre from the target's axis
leaf_height_mm: [-60, 0]          # height of a leaf centre relative to the target's shoulder
# ripe shoulder diameter: normal(mean, std) truncated to the range; EU market calibres
# start at 18-25 mm depending on class, large berries reach 45 mm.
ripe_diameter_mm: [22, 45]
ripe_diameter_mean_mm: 31
ripe_diameter_std_mm: 5
unripe_diameter_mm: [14, 28]
stem_length_mm: [50, 110]         # peduncle, truss to calyx
stem_diameter_mm: [1.7, 2.5]      # paper, Sec. V: 1.7-2.5 mm
berry_tilt_deg: [0, 15]           # fruit axis inclined to its stem ("inclined berries", Fig. 12)
target_offset_mm: [0, 0]          # extra horizontal offset of the start axis from the detection
start_below_mm: [40, 60]          # gap from the target's tip down to the closed finger tips at the start
sunlight: [0.0, 0.6]              # mean ambient level, fraction of full sun (sampled per episode)
sunlight_std: 0.1                 # std of its slow variation (Ornstein-Uhlenbeck)
sunlight_time_constant_s: 2.0
# camera detection (RGB-D): error std = sigma + occlusion_sigma * hidden fraction, per axis
detection_sigma_mm: 2.0           # ours: D435-class depth noise at 0.3-0.4 m plus mask centroid error
detection_occlusion_sigma_mm: 12.0
diameter_sigma_mm: 1.0
diameter_occlusion_sigma_mm: 5.0
container_capacity: 10            # paper, Sec. II: 7-12 berries depending on size
bruise_force_n: 2.5               # see berry_env.sim.specs.DamageSpec
drop_height_mm: 200               # see berry_env.sim.specs.DamageSpec
stem_spec_mm: [5, 15]             # a shippable stem; see berry_env.sim.specs.StemSpec
