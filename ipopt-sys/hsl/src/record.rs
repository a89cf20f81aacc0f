//! A record of the `ma27bd_` calls of a process, for replaying them outside Ipopt
//! (`examples/replay.rs`): set `UAVTRAJ_KKT_RECORD` to a file path and every factorization's
//! input is appended to that file.
//!
//! Each call is one record, little-endian: `N` and `NZ` (`u64` each), `IRN` and `ICN` (`NZ`
//! `i32` each), `A(1..NZ)` (`f64`), the pivot order `IKEEP(1..N)` (`i32`), then `CNTL(1)` and
//! `CNTL(3)` (`f64`). The file only grows; a failed write is reported once on standard error and
//! recording stops.

use std::fs::{File, OpenOptions};
use std::io::{self, Write};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, OnceLock};

/// The environment variable naming the record file.
pub const ENV: &str = "UAVTRAJ_KKT_RECORD";

/// One recorded `ma27bd_` call.
#[derive(Debug, Clone, PartialEq)]
pub struct Call {
    /// `N`.
    pub n: usize,
    /// `IRN(1..NZ)`.
    pub irn: Vec<i32>,
    /// `ICN(1..NZ)`.
    pub icn: Vec<i32>,
    /// `A(1..NZ)`, the matrix values.
    pub a: Vec<f64>,
    /// `IKEEP(1..N)`, the pivot order.
    pub order: Vec<i32>,
    /// `CNTL(1)`, the pivot threshold.
    pub u: f64,
    /// `CNTL(3)`, the absolute zero-pivot tolerance.
    pub zero: f64,
}

/// The record file, opened at the first call; `None` (and no lock ever taken) when the variable
/// is not set.
fn file() -> Option<&'static Mutex<File>> {
    static FILE: OnceLock<Option<Mutex<File>>> = OnceLock::new();
    FILE.get_or_init(|| {
        let path = std::env::var_os(ENV)?;
        OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|e| eprintln!("{ENV}: cannot open {}: {e}", Path::new(&path).display()))
            .ok()
            .map(Mutex::new)
    })
    .as_ref()
}

/// Appends the call to the record file when `UAVTRAJ_KKT_RECORD` is set (read once).
pub(crate) fn append(call: CallRef<'_>) {
    static FAILED: AtomicBool = AtomicBool::new(false);
    let Some(file) = file() else {
        return;
    };
    if FAILED.load(Ordering::Relaxed) {
        return;
    }
    let buf = encode(&call);
    let Ok(mut f) = file.lock() else {
        return;
    };
    if let Err(e) = f.write_all(&buf) {
        eprintln!("{ENV}: write failed, recording stops: {e}");
        FAILED.store(true, Ordering::Relaxed);
    }
}

/// The record of one call (see the module docs for the layout).
fn encode(call: &CallRef<'_>) -> Vec<u8> {
    let mut buf = Vec::with_capacity(32 + call.irn.len() * 16 + call.order.len() * 4);
    buf.extend((call.n as u64).to_le_bytes());
    buf.extend((call.irn.len() as u64).to_le_bytes());
    call.irn.iter().for_each(|v| buf.extend(v.to_le_bytes()));
    call.icn.iter().for_each(|v| buf.extend(v.to_le_bytes()));
    call.a.iter().for_each(|v| buf.extend(v.to_le_bytes()));
    call.order.iter().for_each(|v| buf.extend(v.to_le_bytes()));
    buf.extend(call.u.to_le_bytes());
    buf.extend(call.zero.to_le_bytes());
    buf
}

/// A call's arrays as `ma27bd_` received them.
pub(crate) struct CallRef<'a> {
    pub n: usize,
    pub irn: &'a [i32],
    pub icn: &'a [i32],
    pub a: &'a [f64],
    pub order: &'a [i32],
    pub u: f64,
    pub zero: f64,
}

/// Reads every call of a record file.
pub fn read(path: &Path) -> io::Result<Vec<Call>> {
    let bytes = std::fs::read(path)?;
    let mut cursor = Cursor {
        bytes: &bytes,
        at: 0,
    };
    let mut calls = Vec::new();
    while cursor.at < bytes.len() {
        let n = cursor.size()?;
        let nz = cursor.size()?;
        let irn = cursor.ints(nz)?;
        let icn = cursor.ints(nz)?;
        let a = cursor.reals(nz)?;
        let order = cursor.ints(n)?;
        let tail = cursor.reals(2)?;
        calls.push(Call {
            n,
            irn,
            icn,
            a,
            order,
            u: tail[0],
            zero: tail[1],
        });
    }
    Ok(calls)
}

/// Reads a record file front to back.
struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Cursor<'_> {
    fn take(&mut self, len: usize) -> io::Result<&[u8]> {
        let end = self.at.checked_add(len).filter(|&e| e <= self.bytes.len());
        let Some(end) = end else {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                format!("record truncated at byte {}", self.at),
            ));
        };
        let s = &self.bytes[self.at..end];
        self.at = end;
        Ok(s)
    }

    fn size(&mut self) -> io::Result<usize> {
        let s = self.take(8)?;
        let v = u64::from_le_bytes([s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7]]);
        usize::try_from(v).map_err(|_| io::Error::new(io::ErrorKind::InvalidData, "record size"))
    }

    fn ints(&mut self, len: usize) -> io::Result<Vec<i32>> {
        let s = self.take(len.saturating_mul(4))?;
        Ok(s.chunks_exact(4)
            .map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    }

    fn reals(&mut self, len: usize) -> io::Result<Vec<f64>> {
        let s = self.take(len.saturating_mul(8))?;
        Ok(s.chunks_exact(8)
            .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_written_call_reads_back_the_same() {
        let call = Call {
            n: 3,
            irn: vec![1, 2, 3, 3],
            icn: vec![1, 2, 3, 1],
            a: vec![2.0, -1.5, 1e-300, f64::MAX],
            order: vec![3, 1, 2],
            u: 1e-8,
            zero: 0.0,
        };
        let path = std::env::temp_dir().join(format!("hsl-record-{}.bin", std::process::id()));
        let one = encode(&CallRef {
            n: call.n,
            irn: &call.irn,
            icn: &call.icn,
            a: &call.a,
            order: &call.order,
            u: call.u,
            zero: call.zero,
        });
        std::fs::write(&path, [one.clone(), one].concat()).expect("write");
        let back = read(&path).expect("read");
        assert_eq!(back, vec![call.clone(), call]);
        // A truncated file is an error, not a short read.
        let bytes = std::fs::read(&path).expect("bytes");
        std::fs::write(&path, &bytes[..bytes.len() - 3]).expect("truncate");
        assert!(read(&path).is_err());
        let _ = std::fs::remove_file(&path);
    }
}
