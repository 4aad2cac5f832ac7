//! A write error stops logging with an alarm and a flag, never stalls the producer, and
//! `finish()` reports it. The error is forced by making the next rotation's file impossible to
//! create (the session folder replaced by a plain file), which needs no privileges.

use rtmaster::logger::{self, RunInfo, selftest::synthetic_record};
use rtmaster_shared::config::Config;
use rtmaster_system_tests::temp_dir;
use std::time::{Duration, Instant};

#[test]
fn write_error_raises_the_alarm_and_producer_keeps_pushing() {
    let mut cfg = Config::default_config();
    cfg.log.rotate_interval_s = 1;
    cfg.log.queue_capacity_cycles = 2_000;
    let dir = temp_dir("failure");
    let info = RunInfo::from_config(&cfg, "fail", "lockstep", "test");
    let (producer, handle) = logger::start(&cfg, &dir, info).unwrap();
    let session = dir.join("fail");
    std::fs::remove_dir_all(&session).unwrap();
    std::fs::write(&session, b"not a folder").unwrap();

    let period = cfg.cycle.period_ns;
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut k = 0;
    while !handle.failed() {
        producer.push_cycle(&synthetic_record(k, period, 6));
        k += 1;
        if k % 100 == 0 {
            std::thread::sleep(Duration::from_millis(2));
        }
        assert!(
            Instant::now() < deadline,
            "rotation into a file path never failed"
        );
    }
    assert!(
        k > 1_000,
        "failed before the first rotation was due (k = {k})"
    );
    let error = handle.error().expect("error text");
    assert!(error.contains("fail_1.mcap"), "{error}");

    // Logging has stopped: the queue fills and every further push is a counted drop, at once.
    let before = producer.cycle_drops_total();
    let t0 = Instant::now();
    for j in 0..5_000 {
        producer.push_cycle(&synthetic_record(k + j, period, 6));
    }
    assert!(t0.elapsed() < Duration::from_secs(2));
    assert!(producer.cycle_drops_total() - before >= 3_000);
    // A caller that waits for room (sim) is not stuck either: it gets a drop once logging stopped.
    assert!(!producer.push_cycle_waiting(&synthetic_record(k + 5_000, period, 6)));
    let result = handle.finish();
    assert_eq!(result.unwrap_err(), error);
    std::fs::remove_dir_all(&dir).ok();
}
