//! The CDR reader mirroring [`CdrWriter`](super::CdrWriter), for `rtmaster inspect`.

use super::writer::ENCAPSULATION_LE;
use std::fmt;

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CdrError {
    /// The message ended before field `at` (byte offset) could be read.
    Truncated { at: usize },
    /// Not a little-endian plain CDR payload.
    BadHeader([u8; 4]),
    /// A string without its NUL or with invalid UTF-8.
    BadString { at: usize },
}

impl fmt::Display for CdrError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CdrError::Truncated { at } => write!(f, "CDR message truncated at byte {at}"),
            CdrError::BadHeader(h) => write!(f, "unsupported CDR encapsulation header {h:02x?}"),
            CdrError::BadString { at } => write!(f, "malformed CDR string at byte {at}"),
        }
    }
}

impl std::error::Error for CdrError {}

pub struct CdrReader<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> CdrReader<'a> {
    pub fn new(data: &'a [u8]) -> Result<CdrReader<'a>, CdrError> {
        let header: [u8; 4] = data
            .get(..4)
            .ok_or(CdrError::Truncated { at: 0 })?
            .try_into()
            .expect("4 bytes");
        if header != ENCAPSULATION_LE {
            return Err(CdrError::BadHeader(header));
        }
        Ok(CdrReader { data, pos: 4 })
    }

    fn take(&mut self, alignment: usize, n: usize) -> Result<&'a [u8], CdrError> {
        let offset = self.pos - 4;
        self.pos += (alignment - offset % alignment) % alignment;
        let bytes = self
            .data
            .get(self.pos..self.pos + n)
            .ok_or(CdrError::Truncated { at: self.pos })?;
        self.pos += n;
        Ok(bytes)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], CdrError> {
        Ok(self.take(N, N)?.try_into().expect("N bytes"))
    }

    pub fn u8(&mut self) -> Result<u8, CdrError> {
        Ok(self.take(1, 1)?[0])
    }
    pub fn u16(&mut self) -> Result<u16, CdrError> {
        Ok(u16::from_le_bytes(self.array()?))
    }
    pub fn u32(&mut self) -> Result<u32, CdrError> {
        Ok(u32::from_le_bytes(self.array()?))
    }
    pub fn i32(&mut self) -> Result<i32, CdrError> {
        Ok(i32::from_le_bytes(self.array()?))
    }
    pub fn u64(&mut self) -> Result<u64, CdrError> {
        Ok(u64::from_le_bytes(self.array()?))
    }
    pub fn f32(&mut self) -> Result<f32, CdrError> {
        Ok(f32::from_le_bytes(self.array()?))
    }
    pub fn f64(&mut self) -> Result<f64, CdrError> {
        Ok(f64::from_le_bytes(self.array()?))
    }

    pub fn string(&mut self) -> Result<String, CdrError> {
        let len = self.u32()? as usize;
        let at = self.pos;
        let bytes = self.take(1, len)?;
        match bytes.split_last() {
            Some((0, text)) => {
                String::from_utf8(text.to_vec()).map_err(|_| CdrError::BadString { at })
            }
            _ => Err(CdrError::BadString { at }),
        }
    }

    /// A sequence length, checked against the bytes left so a corrupt count cannot make us
    /// allocate gigabytes.
    pub fn seq_len(&mut self) -> Result<usize, CdrError> {
        let len = self.u32()? as usize;
        if len > self.data.len() - self.pos.min(self.data.len()) {
            return Err(CdrError::Truncated { at: self.pos });
        }
        Ok(len)
    }

    pub fn seq<T>(
        &mut self,
        mut element: impl FnMut(&mut Self) -> Result<T, CdrError>,
    ) -> Result<Vec<T>, CdrError> {
        let len = self.seq_len()?;
        (0..len).map(|_| element(self)).collect()
    }

    /// `builtin_interfaces/Time` back to nanoseconds since the epoch.
    pub fn time(&mut self) -> Result<u64, CdrError> {
        let sec = self.i32()?;
        let nanosec = self.u32()?;
        Ok(sec.max(0) as u64 * 1_000_000_000 + nanosec as u64)
    }
}
