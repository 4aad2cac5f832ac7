//! Damage costs only the damaged part: a real log written by the logger is truncated, has 4-KiB
//! pages zeroed, bits flipped and length fields crafted, and the reader must neither panic nor
//! abort, must invent nothing, and must return every message whose chunk the damage did not
//! touch. `recover` must copy all of them into a file the `mcap` crate reads back.
//!
//! Cases are drawn from a fixed-seed PRNG; `RTMASTER_DAMAGE_CASES` (default 160, a few seconds)
//! and `RTMASTER_DAMAGE_SEED` widen the search:
//! `RTMASTER_DAMAGE_CASES=5000 cargo test --release -p rtmaster --test damaged_logs`.

use rtmaster::inspect::records::{self, Limits, MAGIC, Record};
use rtmaster::inspect::recover::recover_into;
use rtmaster::logger::{self, RunInfo, selftest::synthetic_record};
use rtmaster_shared::config::Config;
use std::collections::HashMap;
use std::fs::File;
use std::path::{Path, PathBuf};

/// xorshift64*: deterministic, no dependency.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n.max(1)
    }
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rtm-damage-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A finished log of `cycles` cycles cut into many chunks (the logger closes a chunk at every
/// flush: 10 ms, and the producer pauses between bursts).
fn write_log(dir: &Path, cycles: u64) -> PathBuf {
    let mut cfg = Config::default_config();
    cfg.log.flush_interval_ms = 10;
    let info = RunInfo::from_config(&cfg, "d", "lockstep", "test");
    let (producer, handle) = logger::start(&cfg, dir, info).unwrap();
    for k in 0..cycles {
        assert!(producer.push_cycle_waiting(&synthetic_record(k, 1_000_000, 6)));
        if k % 100 == 99 {
            std::thread::sleep(std::time::Duration::from_millis(15));
        }
    }
    handle.finish().unwrap();
    dir.join("d").join("d_0.mcap")
}

type Key = (u16, u32, u64, u64);

fn key(header: &mcap::records::MessageHeader, data: &[u8]) -> Key {
    // FNV-1a of the payload: a changed byte changes the key.
    let h = data.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
    });
    (header.channel_id, header.sequence, header.log_time, h)
}

/// One top-level record of the clean file and the messages it holds.
struct Span {
    start: u64,
    end: u64,
    messages: Vec<Key>,
}

fn scan_bytes(dir: &Path, bytes: &[u8]) -> (Result<records::Scan, String>, Vec<Key>) {
    let p = dir.join("case.mcap");
    std::fs::write(&p, bytes).unwrap();
    let f = File::open(&p).unwrap();
    let mut keys = Vec::new();
    let r = records::scan_file(&f, Limits::default(), |rec| {
        if let Record::Message { header, data } = rec {
            keys.push(key(&header, data));
        }
    });
    (r, keys)
}

/// The clean file's records (walked by trusting its lengths: it is the undamaged original), each
/// with its messages (read by scanning that record alone behind a magic).
fn spans(dir: &Path, clean: &[u8]) -> Vec<Span> {
    let mut out = Vec::new();
    let mut at = 8usize;
    while at + 9 <= clean.len() {
        let len = u64::from_le_bytes(clean[at + 1..at + 9].try_into().unwrap()) as usize;
        let end = at + 9 + len;
        let mut alone = MAGIC.to_vec();
        alone.extend_from_slice(&clean[at..end]);
        let messages = if clean[at] == 0x06 || clean[at] == 0x05 {
            scan_bytes(dir, &alone).1
        } else {
            Vec::new()
        };
        out.push(Span {
            start: at as u64,
            end: end as u64,
            messages,
        });
        at = end;
        if clean[at - 9 - len] == 0x02 {
            break;
        }
    }
    out
}

fn count(keys: &[Key]) -> HashMap<Key, usize> {
    let mut m = HashMap::new();
    for k in keys {
        *m.entry(*k).or_default() += 1;
    }
    m
}

enum Damage {
    Truncate(u64),
    ZeroPage(u64),
    Flip(Vec<(u64, u8)>),
    /// Overwrite the 8-byte length of the record at this offset.
    Length(u64, u64),
    /// Overwrite 8 bytes at this offset (a field inside a record: chunk size, string length).
    Field(u64, u64),
}

impl Damage {
    fn apply(&self, clean: &[u8]) -> Vec<u8> {
        let mut b = clean.to_vec();
        match *self {
            Damage::Truncate(t) => b.truncate(t as usize),
            Damage::ZeroPage(p) => {
                let end = (p as usize + 4096).min(b.len());
                b[p as usize..end].fill(0);
            }
            Damage::Flip(ref bits) => {
                for &(at, bit) in bits {
                    b[at as usize] ^= 1 << bit;
                }
            }
            Damage::Length(at, v) | Damage::Field(at, v) => {
                let at = at as usize;
                let end = (at + 8).min(b.len());
                b[at..end].copy_from_slice(&v.to_le_bytes()[..end - at]);
            }
        }
        b
    }

    /// Bytes of the clean file changed or removed, as `[start, end)` ranges.
    fn touched(&self, len: u64) -> Vec<(u64, u64)> {
        match *self {
            Damage::Truncate(t) => vec![(t, len)],
            Damage::ZeroPage(p) => vec![(p, (p + 4096).min(len))],
            Damage::Flip(ref bits) => bits.iter().map(|&(a, _)| (a, a + 1)).collect(),
            Damage::Length(at, _) | Damage::Field(at, _) => vec![(at, (at + 8).min(len))],
        }
    }

    fn draw(rng: &mut Rng, clean: &[u8], spans: &[Span]) -> Damage {
        let len = clean.len() as u64;
        let crafted = [u64::MAX, u64::MAX / 2, 1 << 40, len, len * 2, 0, 1, 9, 4096];
        match rng.below(5) {
            0 => Damage::Truncate(rng.below(len)),
            1 => Damage::ZeroPage(rng.below(len.div_ceil(4096)) * 4096),
            2 => Damage::Flip(
                (0..1 + rng.below(3))
                    .map(|_| (rng.below(len), rng.below(8) as u8))
                    .collect(),
            ),
            3 => {
                let s = &spans[rng.below(spans.len() as u64) as usize];
                let v = match rng.below(3) {
                    0 => crafted[rng.below(crafted.len() as u64) as usize],
                    1 => (s.end - s.start - 9) ^ (1 << rng.below(64)),
                    _ => rng.next(),
                };
                Damage::Length(s.start + 1, v)
            }
            _ => {
                // Inside a record's first fields: chunk times and sizes, string lengths.
                let s = &spans[rng.below(spans.len() as u64) as usize];
                let room = (s.end - s.start).saturating_sub(9 + 8).min(48);
                let at = s.start + 9 + rng.below(room + 1);
                Damage::Field(at, crafted[rng.below(crafted.len() as u64) as usize])
            }
        }
    }
}

fn describe(d: &Damage) -> String {
    match d {
        Damage::Truncate(t) => format!("truncated at {t}"),
        Damage::ZeroPage(p) => format!("page {p} zeroed"),
        Damage::Flip(b) => format!("bits flipped {b:?}"),
        Damage::Length(a, v) => format!("length at {a} set to {v}"),
        Damage::Field(a, v) => format!("8 bytes at {a} set to {v}"),
    }
}

#[test]
fn damaged_logs_lose_only_the_damaged_chunks_and_invent_nothing() {
    let dir = temp_dir("prop");
    let path = write_log(&dir, 2500);
    let clean = std::fs::read(&path).unwrap();
    let spans = spans(&dir, &clean);
    let all: Vec<Key> = spans.iter().flat_map(|s| s.messages.clone()).collect();
    let chunks = spans.iter().filter(|s| !s.messages.is_empty()).count();
    // Independent check of the reference: the mcap crate reads the same number of messages.
    assert_eq!(all.len(), mcap::MessageStream::new(&clean).unwrap().count());
    assert!(chunks >= 10, "only {chunks} chunks: the test needs many");
    let (whole, keys) = scan_bytes(&dir, &clean);
    let whole = whole.unwrap();
    assert!(whole.complete && whole.losses.is_empty(), "{whole:?}");
    assert_eq!(keys, all);
    let originals = count(&all);

    let cases: u64 = std::env::var("RTMASTER_DAMAGE_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(160);
    let seed = std::env::var("RTMASTER_DAMAGE_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0x5eed_1234_u64);
    let mut rng = Rng(seed | 1);
    let mut lost_total = 0usize;
    for case in 0..cases {
        let damage = Damage::draw(&mut rng, &clean, &spans);
        let what = format!("case {case} (seed {seed}): {}", describe(&damage));
        let bytes = damage.apply(&clean);
        let touched = damage.touched(clean.len() as u64);
        let hit = |s: &Span| touched.iter().any(|&(a, b)| a < s.end && s.start < b);
        let expected: Vec<Key> = spans
            .iter()
            .filter(|s| !hit(s))
            .flat_map(|s| s.messages.clone())
            .collect();
        let (result, got) = scan_bytes(&dir, &bytes);
        let scan = match result {
            Ok(s) => s,
            // Refusing the file is allowed only when nothing of it is left to prove it MCAP.
            Err(e) => {
                assert!(expected.is_empty(), "{what}: refused: {e}");
                continue;
            }
        };
        assert_eq!(scan.messages as usize, got.len(), "{what}");
        let got_counts = count(&got);
        for (k, n) in &got_counts {
            assert!(
                originals.get(k).is_some_and(|o| n <= o),
                "{what}: a message that was not in the log: {k:?}"
            );
        }
        let missing = expected
            .iter()
            .filter(|k| got_counts.get(k).is_none_or(|&n| n == 0))
            .count();
        assert_eq!(
            missing, 0,
            "{what}: {missing} messages outside the damage lost; losses {:?}",
            scan.losses
        );
        if got.len() < all.len() {
            assert!(
                !scan.losses.is_empty(),
                "{what}: messages lost without a reported loss"
            );
        }
        for l in &scan.losses {
            let (a, b) = l.bytes;
            assert!(a < b && b <= bytes.len() as u64, "{what}: {l:?}");
        }
        lost_total += all.len() - got.len();

        // recover copies what was read into a file the mcap crate opens, indexed.
        if case % 8 == 0 {
            let src = dir.join("case.mcap");
            let out = dir.join("out.mcap");
            let _ = std::fs::remove_file(&out);
            let r = recover_into(
                &[(src.clone(), File::open(&src).unwrap())],
                File::create(&out).unwrap(),
                Limits::default(),
                &out,
            )
            .unwrap_or_else(|e| panic!("{what}: recover: {e}"));
            assert_eq!(r.messages + r.orphaned_messages, got.len() as u64, "{what}");
            // The logger defines schemas and channels in the file's first chunk.
            let definitions = spans.iter().find(|s| clean[s.start as usize] == 0x06);
            if !definitions.is_some_and(hit) {
                assert_eq!(r.orphaned_messages, 0, "{what}: channel definitions intact");
            }
            let written = std::fs::read(&out).unwrap();
            let summary = mcap::Summary::read(&written).unwrap().expect("indexed");
            let n: u64 = summary.stats.map_or(0, |s| s.message_count);
            assert_eq!(n, r.messages, "{what}");
        }
    }
    eprintln!(
        "{cases} damaged copies of a {} byte log ({} messages, {chunks} chunks): none panicked, \
         {lost_total} messages lost in total, every one inside a damaged chunk",
        clean.len(),
        all.len()
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
