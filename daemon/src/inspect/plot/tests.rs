use super::*;
use crate::inspect::load::LogInfo;
use crate::plot::{COLORS, FIGURE_WIDTH_PX, LEGEND_WIDTH_PX, marker_color, png_check};
use rtmaster_shared::cdr::decode::{CycleTimingMsg, JointStateMsg, LogMsg};
use rtmaster_shared::config::DEFAULT_TOML;

const PERIOD_NS: u64 = 1_000_000;

fn event(cycle: u64, kind: &str, msg: &str) -> LogMsg {
    LogMsg {
        stamp_ns: cycle * PERIOD_NS,
        function: kind.into(),
        msg: msg.into(),
        line: cycle as u32,
        ..LogMsg::default()
    }
}

/// 100 start-up cycles, 2000 control cycles from `RunStarted` at 100, then 10 shutdown cycles
/// with the controller's fields zeroed, as the daemon logs them; a joint lost at cycle 800.
fn daemon_like_log() -> Log {
    let mut log = Log {
        info: LogInfo {
            period_ns: PERIOD_NS,
            joint_names: vec!["r_hip_pitch".into(), "r_knee_pitch".into()],
            config_toml: Some(DEFAULT_TOML.into()),
            ..LogInfo::default()
        },
        ..Log::default()
    };
    log.info
        .metadata
        .insert("controller".into(), "st-tdc".into());
    for k in 0..2110u64 {
        let control = (100..2100).contains(&k);
        let t = (k as f64 - 100.0) * 1e-3;
        let v = |scale: f64| {
            if control {
                vec![scale * (1.0 + t.sin()); 2]
            } else {
                vec![0.0; 2]
            }
        };
        log.controller.push(ControllerStateMsg {
            stamp_ns: k * PERIOD_NS,
            cycle: k,
            q_des_rad: v(0.1),
            error_rad: v(1e-5),
            torque_cmd_nm: v(0.5),
            torque_actual_nm: vec![if k < 2105 { 0.4 } else { 0.0 }; 2],
            gain_kgm2: v(0.02),
            sliding: v(0.01),
            ..ControllerStateMsg::default()
        });
        log.joint_states.push(JointStateMsg {
            stamp_ns: k * PERIOD_NS,
            position: v(0.099),
            ..JointStateMsg::default()
        });
        log.timing.push(CycleTimingMsg {
            stamp_ns: k * PERIOD_NS,
            cycle: k,
            wake_latency_us: if k == 1500 {
                850.0
            } else {
                20.0 + (k % 7) as f64
            },
            ..CycleTimingMsg::default()
        });
    }
    log.rosout = vec![
        event(100, "RunStarted", "run started, period 1000000 ns"),
        event(
            800,
            "JointLost",
            "r_knee_pitch: lost after 3 missed replies",
        ),
        event(2099, "RunFinished", "run finished after 2000 cycles"),
    ];
    log
}

#[test]
fn markers_name_the_joint_an_event_is_about() {
    let m = markers(&daemon_like_log());
    assert_eq!(m.len(), 3);
    assert_eq!((m[1].kind.as_str(), m[1].time_s), ("JointLost", 0.8));
    assert_eq!(m[1].joint.as_deref(), Some("r_knee_pitch"));
    assert_eq!(m[0].joint, None, "\"run started, …\" is about no joint");
}

#[test]
fn controller_traces_cover_the_control_cycles_only() {
    let log = daemon_like_log();
    let r = control_range(&log);
    assert_eq!((r.start, r.end), (100, 2100));
    assert!(
        log.controller[r.end - 1].gain_kgm2[0] > 0.0,
        "no zero gain at the end"
    );
    // Without `RunStarted` (a `sim` log starts control at cycle 0) the zero tail still goes.
    let mut sim = daemon_like_log();
    sim.rosout.clear();
    sim.controller.drain(..100);
    assert_eq!(control_range(&sim), 0..2000);
}

#[test]
fn joint_figure_shows_two_traces_per_panel_and_the_events() {
    let log = daemon_like_log();
    let dir = std::env::temp_dir().join(format!("rtmaster-inspect-plot-{}", std::process::id()));
    let written = plot(&log, &dir).unwrap();
    assert_eq!(
        written
            .iter()
            .map(|p| p.file_name().unwrap().to_str().unwrap())
            .collect::<Vec<_>>(),
        [
            "joint_r_hip_pitch.png",
            "joint_r_knee_pitch.png",
            "latency_histogram.png"
        ]
    );
    let png = png_check::read(&written[0]).unwrap();
    let plot_x1 = FIGURE_WIDTH_PX - LEGEND_WIDTH_PX;
    let rgb = |c: plotters::style::RGBColor| (c.0, c.1, c.2);
    // q_d with q, command with actual torque: a second (red) trace in the figure.
    assert!(png.count_in_columns(rgb(COLORS[0]), 0, plot_x1) > 2000);
    assert!(png.count_in_columns(rgb(COLORS[1]), 0, plot_x1) > 1000);
    for kind in ["RunStarted", "JointLost"] {
        let c = rgb(marker_color(kind));
        assert!(png.count_in_columns(c, 0, plot_x1) > 200, "{kind} markers");
        assert!(
            png.count_in_columns(c, plot_x1, png.width) > 20,
            "{kind} in the legend"
        );
    }
    assert!(
        png.distinct_colours(200) >= 6,
        "{}",
        png.distinct_colours(200)
    );
    let hist = png_check::read(&written[2]).unwrap();
    // The deadline line (red) and the bars (blue).
    assert!(hist.count_in_columns((200, 0, 0), 0, plot_x1) > 100);
    assert!(hist.count_in_columns(rgb(COLORS[0]), 0, plot_x1) > 1000);
    std::fs::remove_dir_all(&dir).ok();
}
