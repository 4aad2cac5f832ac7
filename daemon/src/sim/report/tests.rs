use super::*;
use crate::plot::{COLORS, FIGURE_WIDTH_PX, LEGEND_WIDTH_PX, png_check};

#[test]
fn regeneration_keeps_the_hand_written_part_once() {
    let hand = format!("{HAND_WRITTEN_MARKER}\n\n## Real clock\n\nmeasured by hand: 0.1 ms\n");
    let existing = format!("# old generated\n\nold numbers\n\n{hand}");
    let first = keep_hand_written("# new generated\n\nnew numbers\n", Some(&existing));
    assert_eq!(first, format!("# new generated\n\nnew numbers\n\n{hand}"));
    // Regenerating again keeps exactly one copy.
    assert_eq!(
        keep_hand_written("# new generated\n\nnew numbers\n", Some(&first)),
        first
    );
    // No marker (or the marker quoted inside a line): nothing is kept.
    assert_eq!(keep_hand_written("gen\n", Some("old\nhand\n")), "gen\n");
    let quoted = format!("old: `{HAND_WRITTEN_MARKER}` is the marker\nrest\n");
    assert_eq!(keep_hand_written("gen\n", Some(&quoted)), "gen\n");
    assert_eq!(keep_hand_written("gen", None), "gen");
}

#[test]
fn report_figures_are_written_and_show_traces_beside_their_legends() {
    let dir = std::env::temp_dir().join(format!("rtmaster-report-figs-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let md = super::super::report_figures::figures(&Config::default_config(), &dir).unwrap();
    let plot_x1 = FIGURE_WIDTH_PX - LEGEND_WIDTH_PX;
    let rgb = |c: plotters::style::RGBColor| (c.0, c.1, c.2);
    for (i, file) in super::super::report_figures::FILES.iter().enumerate() {
        assert!(
            md.contains(&format!("]({file})")),
            "{file} linked from the markdown"
        );
        let png = png_check::read(&dir.join(file)).unwrap();
        assert_eq!(png.width, FIGURE_WIDTH_PX, "{file}");
        // Fig. 5 draws three joints in one panel, 7 one per panel, 6 and 8 two controllers:
        // that many trace colours, each in the plot and in the legend column beside it.
        let traces = [3, 2, 1, 2][i];
        for c in &COLORS[..traces] {
            let in_plot = png.count_in_columns(rgb(*c), 0, plot_x1);
            assert!(in_plot > 500, "{file}: trace {c:?} has {in_plot} pixels");
            let in_legend = png.count_in_columns(rgb(*c), plot_x1, png.width);
            assert!(in_legend > 20, "{file}: {c:?} missing from the legend");
        }
        assert!(
            png.distinct_colours(100) >= traces + 3,
            "{file}: too few colours"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// A `Write` the test can read back after `Progress` owns it.
#[derive(Clone, Default)]
struct Shared(std::rc::Rc<std::cell::RefCell<Vec<u8>>>);

impl std::io::Write for Shared {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.borrow_mut().extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[test]
fn progress_is_one_line_per_part_when_piped_and_in_place_on_a_terminal() {
    let buf = Shared::default();
    let mut p = Progress::to(Box::new(buf.clone()), false, 4);
    p.step("scenario paper, 24 s", "TDC");
    p.step("scenario paper, 24 s", "ST-TDC");
    p.step("transport delay, 24 s", "0 µs, TDC");
    p.step("figures", "both controllers");
    p.finish();
    let text = String::from_utf8(buf.0.borrow().clone()).unwrap();
    assert_eq!(
        text,
        "sim --report [1/4] scenario paper, 24 s\n\
         sim --report [3/4] transport delay, 24 s\n\
         sim --report [4/4] figures\n"
    );

    let buf = Shared::default();
    let mut p = Progress::to(Box::new(buf.clone()), true, 39);
    p.step(
        "scenario upright, 90 s",
        &"ST-TDC, s in deg/s, 5 Hz filter, default gain ceiling".repeat(2),
    );
    p.finish();
    let text = String::from_utf8(buf.0.borrow().clone()).unwrap();
    let line = text
        .strip_prefix("\r\x1b[K")
        .unwrap()
        .strip_suffix('\n')
        .unwrap();
    assert!(
        line.starts_with("sim --report [1/39] scenario upright, 90 s: ST-TDC"),
        "{line}"
    );
    assert_eq!(line.chars().count(), 79, "cut to fit 80 columns");
}
