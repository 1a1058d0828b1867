# The paper's controller (baselines/paper_controller.py): gains, speeds and thresholds.
opening_margin_mm: 6.0        # fingers open to detected shoulder radius + this (inverse kinematics)
centre_tolerance_mm: 1.0      # before the search, centre under the detection to within this
search_speed_m_s: 0.03        # slow lift while the IR sensors search (paper: "slow speed lifted up")
swallow_fraction: 0.9         # swallowed once the IR section is at least this fraction of D_max
search_limit_mm: 10.0         # give up the search when the joint plane comes this close under the detected shoulder
kp_per_s: 1.5                 # PID on error_x, error_y (Eq. 10): velocity [m/s] per metre of error
ki_per_s2: 0.0
kd: 0.0                       # [s]
target_x_mm: 0.0              # target_x, target_y of Eq. 10: the cutting position offset (Table II)
target_y_mm: 0.0
threshold_mm: 1.5             # alignment done below this error (paper: 1.5 mm in picking)
align_timeout_s: 5.0          # cut anyway after this long aligning
stem_length_mm: 10.0          # l_stem of Eq. 13 (paper's stem length experiment: 10 mm)
z_gain_per_s: 4.0             # P gain of the offset_z move
z_tolerance_mm: 0.5
# the controller on the camera stream (policy baseline-camera, obs_mode="camera"): it centres on a
# fused estimate of the target's detections; a detection's weight is (1 - its hidden fraction)^power
camera_weight_power: 2.0
camera_forgetting: 0.0        # share of the older detections' weight dropped at each new one: 0 = all alike, 1 = the latest only
# D_max of the stem move (Eq. 12-13): first_look (the camera's detection the episode starts from, the
# paper's) or bottom_view (the container camera's latest detection, Fig. 11(b); obs_mode="cameras")
stem_d_max: first_look
# while both camera streams' latest reports are older than this [s] (obs_mode="cameras"; 0 = never),
# descend at the oracle's back-off speed (0.05 m/s) until one sees the berry again, as oracle-cameras does
back_off_when_lost_s: 0.0
