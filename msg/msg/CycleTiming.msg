# Timing and bus health of one rtmaster control cycle. Durations are float64 microseconds so that
# viewers plot them directly; totals are uint32 (saturating) for the same reason.
uint8 WKC_ZERO=0
uint8 WKC_INCOMPLETE=1
uint8 WKC_COMPLETE=2
std_msgs/Header header
uint64 cycle
float64 time_s
float64 wake_latency_us
float64 compute_us
float64 round_trip_us
uint16 wkc_answered
uint16 wkc_expected
uint8 wkc_verdict
uint32 missed_deadlines_total
uint32 log_drops_total
