//! The CDR writer: primitives aligned to their size, counted from the byte after the 4-byte
//! encapsulation header.

/// CDR little-endian encapsulation header (representation id 0x0001, options 0).
pub const ENCAPSULATION_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Writes one message at a time into a buffer that is cleared, never shrunk, so steady-state
/// encoding does not allocate.
#[derive(Debug, Default)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl CdrWriter {
    pub fn with_capacity(bytes: usize) -> CdrWriter {
        CdrWriter {
            buf: Vec::with_capacity(bytes),
        }
    }

    /// Starts a new message: drops the previous bytes (keeping the capacity) and writes the header.
    pub fn begin(&mut self) {
        self.buf.clear();
        self.buf.extend_from_slice(&ENCAPSULATION_LE);
    }

    /// The encoded message, header included.
    pub fn bytes(&self) -> &[u8] {
        &self.buf
    }

    pub fn capacity(&self) -> usize {
        self.buf.capacity()
    }

    /// Pads with zeros to a multiple of `alignment` (a power of two) from the body's start.
    fn align(&mut self, alignment: usize) {
        let offset = self.buf.len() - ENCAPSULATION_LE.len();
        let pad = offset.wrapping_neg() & (alignment - 1);
        self.buf.resize(self.buf.len() + pad, 0);
    }

    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    pub fn u16(&mut self, v: u16) {
        self.align(2);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn u64(&mut self, v: u64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn f32(&mut self, v: f32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// String: u32 length including the terminating NUL, the bytes, the NUL.
    pub fn str(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    /// Sequence length prefix; the elements follow, each aligned by its own write.
    pub fn seq_len(&mut self, len: usize) {
        self.u32(len as u32);
    }

    /// A `float64[]` of `len` values produced by `value(i)`, without building a temporary array.
    /// One alignment for the whole array (its elements follow each other aligned), one reserve.
    pub fn seq_f64(&mut self, len: usize, mut value: impl FnMut(usize) -> f64) {
        self.seq_len(len);
        if len > 0 {
            self.align(8);
        }
        self.buf.reserve(8 * len);
        for i in 0..len {
            self.buf.extend_from_slice(&value(i).to_le_bytes());
        }
    }

    /// A `float32[]` of `len` values produced by `value(i)`, each rounded to the nearest f32.
    /// The length prefix leaves the elements 4-aligned already.
    pub fn seq_f32(&mut self, len: usize, mut value: impl FnMut(usize) -> f64) {
        self.seq_len(len);
        self.buf.reserve(4 * len);
        for i in 0..len {
            self.buf.extend_from_slice(&(value(i) as f32).to_le_bytes());
        }
    }
    /// `builtin_interfaces/Time` from nanoseconds since the Unix epoch.
    pub fn time(&mut self, stamp_ns: u64) {
        let (sec, nanosec) = split_stamp(stamp_ns);
        self.i32(sec);
        self.u32(nanosec);
    }
}

/// (sec, nanosec) of a `builtin_interfaces/Time`; seconds saturate at i32::MAX (year 2038).
pub fn split_stamp(stamp_ns: u64) -> (i32, u32) {
    let sec = (stamp_ns / 1_000_000_000).min(i32::MAX as u64) as i32;
    (sec, (stamp_ns % 1_000_000_000) as u32)
}
