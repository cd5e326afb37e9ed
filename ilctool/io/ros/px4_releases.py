"""px4_msgs definitions as the px4_ros_com bridge records them (v1.15 and current main).

What a bag of a PX4 release declares, for writing such bags (the PX4-over-ROS 2 tests,
``benchmarks/bench_readers.py --px4``). Declarations
(types, names, order, constants) follow the upstream messages; comments are short ones of ours.
"""

from __future__ import annotations

VLP = "px4_msgs/msg/VehicleLocalPosition"
TSP = "px4_msgs/msg/TrajectorySetpoint"

_VLP_V115 = """\
# local position estimate, NED

uint64 timestamp\t\t\t# us
uint64 timestamp_sample                 # us

bool xy_valid\t\t\t\t# flags
bool z_valid
bool v_xy_valid
bool v_z_valid

# position, NED, m
float32 x
float32 y
float32 z

float32[2] delta_xy
uint8 xy_reset_counter
float32 delta_z
uint8 z_reset_counter

# velocity, NED, m/s
float32 vx \t\t\t\t# north
float32 vy
float32 vz
float32 z_deriv

float32[2] delta_vxy
uint8 vxy_reset_counter
float32 delta_vz
uint8 vz_reset_counter

float32 ax        # m/s^2
float32 ay
float32 az

float32 heading\t\t\t\t# rad, NED
float32 heading_var
float32 unaided_heading
float32 delta_heading
uint8 heading_reset_counter
bool heading_good_for_control

float32 tilt_var

bool xy_global
bool z_global
uint64 ref_timestamp
float64 ref_lat
float64 ref_lon
float32 ref_alt

float32 dist_bottom
bool dist_bottom_valid
uint8 dist_bottom_sensor_bitfield
uint8 DIST_BOTTOM_SENSOR_NONE = 0
uint8 DIST_BOTTOM_SENSOR_RANGE = 1\t# bit 0
uint8 DIST_BOTTOM_SENSOR_FLOW = 2\t# bit 1

float32 eph
float32 epv
float32 evh
float32 evv

bool dead_reckoning

float32 vxy_max
float32 vz_max
float32 hagl_min
float32 hagl_max

# TOPICS vehicle_local_position vehicle_local_position_groundtruth external_ins_local_position
# TOPICS estimator_local_position
"""

_VLP_MAIN = """\
# local position estimate, NED
uint32 MESSAGE_VERSION = 2

uint64 timestamp\t\t\t# us
uint64 timestamp_sample                 # us

bool xy_valid
bool z_valid
bool v_xy_valid
bool v_z_valid

float32 x\t\t\t\t# north, m
float32 y\t\t\t\t# east, m
float32 z\t\t\t\t# down, m

float32[2] delta_xy
uint8 xy_reset_counter
float32 delta_z
uint8 z_reset_counter

float32 vx
float32 vy
float32 vz
float32 z_deriv

float32[2] delta_vxy
uint8 vxy_reset_counter
float32 delta_vz
uint8 vz_reset_counter

float32 ax
float32 ay
float32 az

float32 heading
float32 heading_var
float32 unaided_heading
float32 delta_heading
uint8 heading_reset_counter
bool heading_good_for_control

float32 tilt_var

bool xy_global
bool z_global
uint64 ref_timestamp
float64 ref_lat
float64 ref_lon
float32 ref_alt

bool dist_bottom_valid
float32 dist_bottom_var

float32 delta_alt
float32 delta_terrain
uint8 lat_lon_reset_counter
uint8 alt_reset_counter
uint8 terrain_reset_counter

float32 delta_dist_bottom
uint8 dist_bottom_reset_counter

uint8 dist_bottom_sensor_bitfield
uint8 DIST_BOTTOM_SENSOR_NONE = 0
uint8 DIST_BOTTOM_SENSOR_RANGE = 1
uint8 DIST_BOTTOM_SENSOR_FLOW = 2

float32 eph
float32 epv
float32 evh
float32 evv

bool dead_reckoning

float32 vxy_max
float32 vz_max
float32 hagl_min
float32 hagl_max

# TOPICS vehicle_local_position vehicle_local_position_groundtruth external_ins_local_position
# TOPICS estimator_local_position
"""

_TSP_V115 = """\
# position setpoint, NED; NaN: not controlled

uint64 timestamp # us

float32[3] position # m
float32[3] velocity # m/s
float32[3] acceleration # m/s^2
float32[3] jerk # m/s^3

float32 yaw # rad
float32 yawspeed # rad/s
"""

_TSP_MAIN = """\
# position setpoint, NED; NaN: not controlled

uint32 MESSAGE_VERSION = 0

uint64 timestamp # us

float32[3] position # m
float32[3] velocity # m/s
float32[3] acceleration # m/s^2
float32[3] jerk # m/s^3

float32 yaw # rad
float32 yawspeed # rad/s
"""

#: release -> (VehicleLocalPosition text, its topic, TrajectorySetpoint text, its topic)
RELEASES = {
    "v1.15": (_VLP_V115, "/fmu/out/vehicle_local_position", _TSP_V115,
              "/fmu/in/trajectory_setpoint"),
    "main": (_VLP_MAIN, "/fmu/out/vehicle_local_position_v2", _TSP_MAIN,
             "/fmu/in/trajectory_setpoint"),
}
