use super::*;

fn temp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("rtmaster-plot-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Dark pixels of `text` drawn alone at `px`.
fn ink(text: &str, px: f64) -> usize {
    let (w, h) = (200u32, 60u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.draw(&Text::new(text, (10, 10), ("sans-serif", px).into_font()))
            .unwrap();
        root.present().unwrap();
    }
    buf.chunks(3).filter(|p| p[0] < 128).count()
}

#[test]
fn legend_and_axis_fonts_draw_the_whole_j() {
    // A clipped "j" keeps only its hook: far less ink than an "i". A whole one has more (longer
    // stem, a descender).
    for px in [LEGEND_FONT_PX, AXIS_FONT_PX] {
        let (j, i) = (ink("j", px), ink("i", px));
        assert!(
            j >= i,
            "at {px} px \"j\" has {j} dark pixels, \"i\" {i}: clipped"
        );
        assert!(ink("joint", px) > ink("oint", px) + i / 2, "at {px} px");
    }
}

#[test]
fn decimate_keeps_a_one_sample_spike() {
    let mut points: Vec<(f64, f64)> = (0..10_000).map(|k| (k as f64, 0.0)).collect();
    points[4_321].1 = 50.0;
    points[7_000].1 = -3.0;
    let d = decimate(&points, 500);
    assert!(d.len() <= 502, "{}", d.len());
    assert!(d.contains(&(4_321.0, 50.0)));
    assert!(d.contains(&(7_000.0, -3.0)));
    assert!(d.windows(2).all(|w| w[0].0 < w[1].0), "time order");
    assert_eq!(decimate(&points[..10], 500), points[..10].to_vec());
}

#[test]
fn time_panels_draw_series_markers_and_a_legend_beside_the_plot() {
    let dir = temp("panels");
    let path = dir.join("p.png");
    let a: Vec<(f64, f64)> = (0..1000)
        .map(|k| (k as f64 * 1e-3, (k as f64 * 0.01).sin()))
        .collect();
    let b: Vec<(f64, f64)> = (0..1000)
        .map(|k| (k as f64 * 1e-3, (k as f64 * 0.02).cos()))
        .collect();
    let markers = vec![
        Marker {
            time_s: 0.25,
            kind: "JointLost".into(),
            joint: Some("r_knee_pitch".into()),
        },
        Marker {
            time_s: 0.5,
            kind: "JointRecovered".into(),
            joint: None,
        },
        Marker {
            time_s: 5.0,
            kind: "JointLost".into(),
            joint: None,
        }, // outside the data: not drawn
    ];
    time_panels(
        &path,
        "test",
        &[
            (
                "y [m]",
                vec![
                    Series {
                        name: "a",
                        points: &a,
                    },
                    Series {
                        name: "b",
                        points: &b,
                    },
                ],
            ),
            (
                "z [m]",
                vec![Series {
                    name: "a",
                    points: &a,
                }],
            ),
        ],
        &markers,
    )
    .unwrap();
    let png = png_check::read(&path).unwrap();
    assert_eq!(png.width, FIGURE_WIDTH_PX);
    let rgb = |c: RGBColor| (c.0, c.1, c.2);
    let plot_x1 = FIGURE_WIDTH_PX - LEGEND_WIDTH_PX;
    for c in [COLORS[0], COLORS[1]] {
        assert!(
            png.count_in_columns(rgb(c), 0, plot_x1) > 500,
            "trace {c:?} drawn"
        );
        assert!(
            png.count_in_columns(rgb(c), plot_x1, png.width) > 20,
            "{c:?} in the legend"
        );
    }
    for kind in ["JointLost", "JointRecovered"] {
        let c = rgb(marker_color(kind));
        assert!(
            png.count_in_columns(c, 0, plot_x1) > 100,
            "{kind} marker lines"
        );
        assert!(
            png.count_in_columns(c, plot_x1, png.width) > 10,
            "{kind} in the legend"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn log_histogram_shows_a_single_cycle_in_the_tail() {
    let dir = temp("hist");
    let path = dir.join("h.png");
    let mut v: Vec<f64> = (0..100_000).map(|k| 10.0 + (k % 50) as f64).collect();
    v.push(900.0);
    log_histogram(&path, "h", "x [µs]", &v, 200, 1000.0, &[], &[]).unwrap();
    let png = png_check::read(&path).unwrap();
    // The plot spans 0..1000 over roughly the plot area's width: 900 sits in its right tenth.
    let plot_x1 = FIGURE_WIDTH_PX - LEGEND_WIDTH_PX;
    let tail = png.count_in_columns(
        (COLORS[0].0, COLORS[0].1, COLORS[0].2),
        plot_x1 * 8 / 10,
        plot_x1,
    );
    assert!(tail >= 5, "the one cycle at 900 is visible ({tail} pixels)");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn wrapped_joint_names_fit_the_legend_and_count_what_is_left_out() {
    let names = [
        "r_hip_pitch",
        "r_knee_pitch",
        "r_ankle_pitch",
        "l_hip_pitch",
        "l_knee_pitch",
        "l_ankle_pitch",
    ];
    let rows = wrap_names(names.iter().copied(), 26, 2);
    assert_eq!(
        rows,
        ["r_hip_pitch, r_knee_pitch", "r_ankle_pitch, +3 more"]
    );
    assert!(rows.iter().all(|r| r.len() <= 26));
    assert_eq!(
        wrap_names(names[..2].iter().copied(), 26, 2),
        ["r_hip_pitch, r_knee_pitch"]
    );
    assert_eq!(
        wrap_names(names[..3].iter().copied(), 26, 2),
        ["r_hip_pitch, r_knee_pitch", "r_ankle_pitch"]
    );
    assert!(wrap_names(std::iter::empty(), 26, 2).is_empty());
}
