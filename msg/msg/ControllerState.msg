# One control cycle of the rtmaster controller, all joints in bus order (names: see /joint_states
# or the `rtmaster` metadata record). Angles are link side; every array has one entry per joint.
std_msgs/Header header
uint64 cycle
float64 time_s
string controller
float64[] q_des_rad
float64[] qd_des_rad_s
float64[] qdd_des_rad_s2
float64[] q_meas_rad
float64[] qd_meas_rad_s
float64[] qdd_meas_rad_s2
float64[] error_rad
float64[] error_rate_rad_s
float64[] torque_cmd_nm
float64[] torque_actual_nm
float64[] sliding
float64[] gain_kgm2
float64[] tde_nm
int32[] position_counts
uint16[] statusword
uint16[] al_status_code
uint8[] al_state
uint8[] reply_ok
uint16[] consecutive_misses
