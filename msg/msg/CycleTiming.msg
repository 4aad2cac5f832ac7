# Timing and bus health of one rtmaster control cycle. Durations are float32 microseconds so that
# viewers plot them directly (exact to the nanosecond below 16.7 ms); totals are uint32
# (saturating) for the same reason. rtmaster_msgs 0.2.0.
uint8 WKC_ZERO=0
uint8 WKC_INCOMPLETE=1
uint8 WKC_COMPLETE=2
std_msgs/Header header
uint64 cycle
float64 time_s
float32 wake_latency_us
float32 compute_us
float32 round_trip_us
uint16 wkc_answered
uint16 wkc_expected
uint8 wkc_verdict
uint32 missed_deadlines_total
uint32 log_drops_total
