# One control cycle of the rtmaster controller, all joints in bus order (names: see /joint_states
# or the `rtmaster` metadata record). Angles are link side; every array has one entry per joint.
# The encoder-measured angle is /joint_states.position (float64, exact) and position_counts here.
# Floats are float32: each value's own resolution is far coarser than float32's (a torque is an
# integer number of drive.torque_resolution_nm increments and is recovered exactly from it; the
# rest are trajectory, encoder-derived or controller values), so the log stores what it holds at
# half the size of float64 (docs/logging.md, "What each field is stored as"). rtmaster_msgs 0.2.0.
std_msgs/Header header
uint64 cycle
float64 time_s
string controller
float32[] q_des_rad
float32[] qd_des_rad_s
float32[] qdd_des_rad_s2
float32[] qd_meas_rad_s
float32[] qdd_meas_rad_s2
float32[] error_rad
float32[] error_rate_rad_s
float32[] torque_cmd_nm
float32[] torque_actual_nm
float32[] sliding
float32[] gain_kgm2
float32[] tde_nm
int32[] position_counts
uint16[] statusword
uint16[] al_status_code
uint8[] al_state
uint8[] reply_ok
uint16[] consecutive_misses
