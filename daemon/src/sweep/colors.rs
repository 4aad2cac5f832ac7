//! Colour maps and axis labels shared by the sweep's figures.

use plotters::style::RGBColor;

/// Viridis at nine stops (perceptually uniform, readable in grey): low values dark.
const VIRIDIS: [(u8, u8, u8); 9] = [
    (68, 1, 84),
    (71, 44, 122),
    (59, 81, 139),
    (44, 113, 142),
    (33, 144, 141),
    (39, 173, 129),
    (92, 200, 99),
    (170, 220, 50),
    (253, 231, 37),
];

/// Blue (ST-TDC better) – white (equal) – red (TDC better), for the TDC/ST-TDC ratio.
const DIVERGING: [(u8, u8, u8); 7] = [
    (178, 24, 43),
    (239, 138, 98),
    (253, 219, 199),
    (247, 247, 247),
    (209, 229, 240),
    (103, 169, 207),
    (33, 102, 172),
];

fn lerp(stops: &[(u8, u8, u8)], t: f64) -> RGBColor {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (stops.len() - 1) as f64;
    let i = (x.floor() as usize).min(stops.len() - 2);
    let f = x - i as f64;
    let (a, b) = (stops[i], stops[i + 1]);
    let mix = |p: u8, q: u8| (p as f64 + (q as f64 - p as f64) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

pub fn viridis(t: f64) -> RGBColor {
    lerp(&VIRIDIS, t)
}

/// t = 0 red, 0.5 white, 1 blue.
pub fn diverging(t: f64) -> RGBColor {
    lerp(&DIVERGING, t)
}

/// Cells where the run diverged.
pub const DIVERGED: RGBColor = RGBColor(120, 120, 120);

/// The unit a key's name carries (`_us` → µs, …), for axis labels.
pub fn unit(key: &str, scale: bool) -> &'static str {
    if scale {
        return "× base";
    }
    if key == "scenario.gravity_scale" {
        return "× robot.gravity_mps2";
    }
    if key.ends_with("_scale") {
        return "× nominal";
    }
    const SUFFIXES: [(&str, &str); 16] = [
        ("_nms_per_rad", "N·m·s/rad"),
        ("_per_s", "1/s"),
        ("_rad_s", "rad/s"),
        ("_kgm2", "kg·m²"),
        ("_mps2", "m/s²"),
        ("_us", "µs"),
        ("_ns", "ns"),
        ("_ms", "ms"),
        ("_hz", "Hz"),
        ("_nm", "N·m"),
        ("_kg", "kg"),
        ("_deg", "deg"),
        ("_bits", "bits"),
        ("_m", "m"),
        ("_s", "s"),
        ("_ratio", "ratio"),
    ];
    SUFFIXES
        .iter()
        .find(|(s, _)| key.ends_with(s))
        .map_or("", |(_, u)| u)
}

/// `key [unit]` (or just the key when it carries none).
pub fn axis_label(key: &str, scale: bool) -> String {
    let shown = if scale {
        format!("{key}*")
    } else {
        key.to_string()
    };
    match unit(key, scale) {
        "" => shown,
        u => format!("{shown} [{u}]"),
    }
}

/// A compact number for tick and colour-bar labels.
pub fn short(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-3..1e5).contains(&a) {
        format!("{v:.1e}")
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else {
        let digits = if a >= 10.0 { 1 } else { 3 };
        let s = format!("{v:.digits$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    }
}

/// The label of log10 position `v` if 10^v is within 1 % of 1, 2 or 5 × 10^k, else none: with many
/// candidate ticks, a log axis gets round labels only.
pub fn log_tick_label(v: f64) -> String {
    let x = 10f64.powf(v);
    let decade = 10f64.powf(v.floor());
    for m in [1.0, 2.0, 5.0, 10.0] {
        let nice = m * decade;
        if (x / nice - 1.0).abs() < 0.01 {
            return short(nice);
        }
    }
    String::new()
}
