//! The working counter split into start-up and steady state: the one rule `launch`'s summary,
//! `run`'s, `inspect` (text and `--json`) and `bench/wkc.py` use (issue 14.4). In the library so
//! the daemon's RT loop (`master/cycle.rs`, which observes each cycle) and the log reader share it.
//!
//! `launch` starts the joint emulators after the bus exists, while the loop already runs, so the
//! first cycles are ZERO or INCOMPLETE by construction: no process is there yet to answer. They
//! say nothing about the bus, and counting them as misses made a 10-s run look like 99.3 %
//! COMPLETE when its steady state was 99.9 %. The steady state therefore begins at the **first
//! COMPLETE cycle** (every joint answered one frame together) and runs to the end, shutdown
//! included; every later miss counts, whatever its cause (a lost joint, a restart, a stall).
//! Cycles before it are the start-up, reported beside, never hidden. A run in which no cycle was
//! ever COMPLETE has no steady state: all its cycles are start-up.

use rtmaster_shared::record::WkcVerdict;

/// Verdict counts, indexed by `WkcVerdict as usize` (zero, incomplete, complete).
pub type Counts = [u64; 3];

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WkcSplit {
    /// The cycle the steady state began at (the first COMPLETE one); None: not yet.
    pub steady_from: Option<u64>,
    pub startup: Counts,
    pub steady: Counts,
}

impl WkcSplit {
    /// One judged cycle, in cycle order (no allocation, no branch the RT loop cannot afford).
    pub fn observe(&mut self, cycle: u64, verdict: WkcVerdict) {
        if self.steady_from.is_none() && verdict == WkcVerdict::Complete {
            self.steady_from = Some(cycle);
        }
        let side = if self.steady_from.is_some() {
            &mut self.steady
        } else {
            &mut self.startup
        };
        side[verdict as usize] += 1;
    }

    /// The split of cycles given in any order: sorted by cycle, then observed.
    pub fn of(mut cycles: Vec<(u64, WkcVerdict)>) -> WkcSplit {
        cycles.sort_by_key(|c| c.0);
        let mut s = WkcSplit::default();
        for (k, v) in cycles {
            s.observe(k, v);
        }
        s
    }

    pub fn steady_cycles(&self) -> u64 {
        self.steady.iter().sum()
    }

    pub fn startup_cycles(&self) -> u64 {
        self.startup.iter().sum()
    }

    /// COMPLETE share of the steady state, %; None without a steady state.
    pub fn steady_complete_pct(&self) -> Option<f64> {
        let n = self.steady_cycles();
        (n > 0).then(|| 100.0 * self.steady[WkcVerdict::Complete as usize] as f64 / n as f64)
    }

    /// The summary's line (within 80 columns): `WKC steady state …` then the start-up.
    pub fn render(&self) -> String {
        let [zero, incomplete, complete] = self.steady;
        let [s_zero, s_incomplete, _] = self.startup;
        match (self.steady_from, self.steady_complete_pct()) {
            (Some(from), Some(pct)) => format!(
                "WKC steady state {pct:.3} % complete ({complete}), incomplete {incomplete}, \
                 zero {zero};\n  start-up before cycle {from} (the first complete): {s_zero} \
                 zero, {s_incomplete} incomplete\n"
            ),
            _ => format!(
                "WKC steady state: none, no cycle was complete;\n  start-up {} cycles: \
                 {s_zero} zero, {s_incomplete} incomplete\n",
                self.startup_cycles()
            ),
        }
    }

    /// The `--json` object (launch's `timing.wkc_steady`, inspect's `wkc_steady`).
    pub fn json(&self) -> serde_json::Value {
        let [zero, incomplete, complete] = self.steady;
        let [s_zero, s_incomplete, s_complete] = self.startup;
        serde_json::json!({
            "from_cycle": self.steady_from,
            "complete": complete,
            "incomplete": incomplete,
            "zero": zero,
            "complete_pct": self.steady_complete_pct(),
            "startup": {"cycles": self.startup_cycles(), "zero": s_zero,
                        "incomplete": s_incomplete, "complete": s_complete},
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use WkcVerdict::{Complete as C, Incomplete as I, Zero as Z};

    #[test]
    fn steady_state_begins_at_the_first_complete_cycle() {
        let mut s = WkcSplit::default();
        for (k, v) in [Z, Z, I, I, C, C, Z, I, C].into_iter().enumerate() {
            s.observe(k as u64 + 10, v);
        }
        assert_eq!(s.steady_from, Some(14));
        assert_eq!(s.startup, [2, 2, 0]);
        assert_eq!(s.steady, [1, 1, 3]);
        assert_eq!(s.steady_complete_pct(), Some(60.0));
    }

    #[test]
    fn no_complete_cycle_means_no_steady_state() {
        let mut s = WkcSplit::default();
        for (k, v) in [Z, I, Z].into_iter().enumerate() {
            s.observe(k as u64, v);
        }
        assert_eq!(s.steady_from, None);
        assert_eq!(s.startup_cycles(), 3);
        assert_eq!(s.steady_complete_pct(), None);
        assert!(s.render().contains("none"));
    }

    #[test]
    fn any_order_gives_the_split_of_cycle_order() {
        let ordered = WkcSplit::of(vec![(0, Z), (1, I), (2, C), (3, Z), (4, C)]);
        let shuffled = WkcSplit::of(vec![(3, Z), (4, C), (0, Z), (2, C), (1, I)]);
        assert_eq!(ordered, shuffled);
        assert_eq!(ordered.steady_from, Some(2));
        assert_eq!(ordered.startup, [1, 1, 0]);
        assert_eq!(ordered.steady, [1, 0, 2]);
    }
}
