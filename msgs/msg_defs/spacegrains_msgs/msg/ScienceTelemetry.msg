# Science telemetry computed on board from the grain states, published on
# <ns>/science at 10 Hz.

# Values of the regime field: the four regimes I-IV of PHYSICS.md section 4.2,
# coded 1-4 as their Roman numerals; 0 means the regime was not computed.
# Not computed (no classification available yet).
uint8 REGIME_UNKNOWN = 0
# I: granular gas, z positions uniform.
uint8 REGIME_GAS = 1
# II: partial cluster, pressed against a lateral wall, not filling the xy-plane.
uint8 REGIME_PARTIAL_CLUSTER = 2
# III: complete cluster spanning the whole xy-plane.
uint8 REGIME_COMPLETE_CLUSTER = 3
# IV: bouncing aggregate, the grains move as one body against the walls.
uint8 REGIME_BOUNCING_AGGREGATE = 4

# header.stamp: simulated time of the grain snapshot; header.frame_id: "cell".
std_msgs/Header header

# Kolmogorov-Smirnov uniformity tests of the grain positions (PHYSICS.md
# section 4.2), binned in k = 313 classes (calibrated on set S, PHYSICS.md A9).
# Dimensionless; NaN when not computed.
# ks_statistic_z: T_z = D * sqrt(k/2), D the largest gap between the empirical
# CDF of the grain z positions and the uniform CDF over the constraint-free zone
# (between the pistons' innermost positions). T_z > ks_threshold: the z
# positions are not uniform (a cluster).
float64 ks_statistic_z
# ks_statistic_xy: T_xy, the two-sample KS statistic (same D * sqrt(k/2)
# scaling) between the distributions of the grains' x and y positions.
# T_xy > ks_threshold: strong xy heterogeneity (a partial cluster).
float64 ks_statistic_xy

# K_alpha at alpha = 0.01 (asymptotic Kolmogorov value, about 1.628), the
# critical value T_z and T_xy are compared with.
float64 ks_threshold

# Regime of the granular medium (PHYSICS.md section 4.2): one of the REGIME_*
# values above, and its name ("unknown", "gas", "partial_cluster",
# "complete_cluster" or "bouncing_aggregate").
uint8 regime
string regime_name

# Granular temperature T = 1/2 m <|v|>^2 (PHYSICS.md section 4.8, thesis
# eq 1.4): half the mean grain mass times the square of the mean grain speed [J].
float64 granular_temperature_j

# Position of the cluster centre along z [m] and its thickness along z [m]
# (both 0 when there is no cluster).
float64 cluster_z_m
float64 cluster_thickness_m

# Number of grains in each compartment along z, from bottom to top.
uint32[] compartment_counts

# Volume fraction occupied by the grains in the cell (dimensionless).
float64 packing_fraction
