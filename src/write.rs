//! Output: the samples as CSV, and the JSON report. Exporters are pure: they write to any
//! `Write`; only the binary touches the file system.
//!
//! Numbers are written in fixed decimals: v·10^p rounded half away from zero, then
//! printed as an integer with the point put back (no exponent, no "-0").

use crate::plan::{JunctionPlan, Plan, PlanWarning, StopReason};
use crate::trajectory::{CommandStats, RunInfo, StopInfo, Trajectory};
use serde::Serialize;
use std::io::{self, Write};

/// Appends `v` with `decimals` digits after the point.
pub fn push_fixed(buf: &mut Vec<u8>, v: f64, decimals: usize) {
    let mut tmp = [0u8; MAX_FIXED];
    match put_fixed(&mut tmp, 0, v, decimals.min(9)) {
        Some(n) => buf.extend_from_slice(&tmp[..n]),
        // Too large for the integer path (or not finite): let the formatter do it.
        None => {
            let _ = write!(buf, "{:.*}", decimals, v);
        }
    }
}

/// Room [`put_fixed`] needs at the position it writes to (it copies a 32-byte scratch;
/// the longest number, a sign, 16 digits and a point, is 18 bytes).
const MAX_FIXED: usize = 32;

/// Writes `v` with `d` ≤ 9 decimals at `out[pos..]` and returns where it ends, or `None`
/// where only the general formatter can (not finite, or |v·10^d| ≥ 9·10^15). The
/// decimals are a constant in each arm, so the splits of the digits are multiplications.
#[inline(always)]
fn put_fixed(out: &mut [u8], pos: usize, v: f64, d: usize) -> Option<usize> {
    match d {
        0 => put_fixed_d::<0>(out, pos, v),
        1 => put_fixed_d::<1>(out, pos, v),
        2 => put_fixed_d::<2>(out, pos, v),
        3 => put_fixed_d::<3>(out, pos, v),
        4 => put_fixed_d::<4>(out, pos, v),
        5 => put_fixed_d::<5>(out, pos, v),
        6 => put_fixed_d::<6>(out, pos, v),
        7 => put_fixed_d::<7>(out, pos, v),
        8 => put_fixed_d::<8>(out, pos, v),
        _ => put_fixed_d::<9>(out, pos, v),
    }
}

/// 10^k for every digit count an integer part below 9·10^15 can have.
const POW10: [u64; 17] = {
    let mut t = [1u64; 17];
    let mut k = 1;
    while k < 17 {
        t[k] = t[k - 1] * 10;
        k += 1;
    }
    t
};

/// `v·10^D` rounded half away from zero (as `f64::round` does), or `None` where
/// [`put_fixed`] gives up (not finite, or a magnitude of 9·10^15 or more). Integer
/// arithmetic on the truncation, so that no call to the C library's `round` is made:
/// below 2^53 the truncation and the fraction `y − trunc(y)` are exact, so the result is
/// the same.
#[inline(always)]
fn scaled_round<const D: usize>(v: f64) -> Option<i64> {
    let y = v * POW10[D] as f64;
    // Not NaN, and in range with room for the rounding step.
    if y.is_nan() || y.abs() >= 9.0e15 + 1.0 {
        return None;
    }
    let t = y as i64;
    let frac = y - t as f64;
    let r = if frac >= 0.5 {
        t + 1
    } else if frac <= -0.5 {
        t - 1
    } else {
        t
    };
    (r.unsigned_abs() < 9_000_000_000_000_000).then_some(r)
}

/// Two digits of `n % 100`.
#[inline(always)]
fn pair(n: u64) -> [u8; 2] {
    let r = (n % 100) as usize;
    [DIGITS2[2 * r], DIGITS2[2 * r + 1]]
}

/// Writes `v` with `D` decimals at `out[pos..]` (which has [`MAX_FIXED`] bytes of room)
/// and returns where it ends. Eight digits are made at a time ([`digits8`]): one block
/// when all of v·10^D has at most eight, else one for the integer and one for the
/// fraction part when each is below 10^8 (every coordinate and time a machine has);
/// longer ones take the two-digit loop of [`put_fixed_long`].
#[inline(always)]
fn put_fixed_d<const D: usize>(out: &mut [u8], pos: usize, v: f64) -> Option<usize> {
    let r = scaled_round::<D>(v)?;
    let mag = r.unsigned_abs();
    let sign = usize::from(r < 0);
    if D < 8 && mag < 100_000_000 {
        // All digits in one block: its integer digits, then its fraction again one
        // place to the right behind the point.
        let all = digits8(mag as u32);
        let zeros = ((all.trailing_zeros() / 8) as usize).min(7 - D);
        let ascii = all + ASCII_ZEROS;
        let mut tmp = [0u8; 40];
        let start = 8 + sign - zeros;
        tmp[start..start + 8].copy_from_slice(&ascii.to_le_bytes());
        let int_end = start + 8 - D;
        if D > 0 {
            let frac = (ascii >> (8 * (8 - D))).to_le_bytes();
            tmp[int_end + 1..int_end + 9].copy_from_slice(&frac);
            tmp[int_end] = b'.';
        }
        tmp[8] = if sign == 1 { b'-' } else { tmp[8] };
        out[pos..pos + 32].copy_from_slice(&tmp[8..40]);
        return Some(pos + int_end - 8 + if D > 0 { 1 + D } else { 0 });
    }
    let (int, frac) = (mag / POW10[D], mag % POW10[D]);
    if D > 8 || int >= 100_000_000 {
        return Some(put_fixed_long::<D>(out, pos, r));
    }
    let int_digits = digits8(int as u32);
    // Leading zeros are the low zero bytes of the digit values (the first byte is the
    // most significant digit); at least one digit is kept.
    let zeros = ((int_digits.trailing_zeros() / 8) as usize).min(7);
    let digits = 8 - zeros;
    // The text starts at tmp[8]; each eight-digit block is stored whole, ending where
    // its last digit goes, the fraction first so that the integer part overwrites the
    // fraction block's leading zeros, then the point and the sign.
    let mut tmp = [0u8; 40];
    let int_end = 8 + sign + digits;
    if D > 0 {
        let f = (digits8(frac as u32) + ASCII_ZEROS).to_le_bytes();
        let start = int_end + 1 + D - 8;
        tmp[start..start + 8].copy_from_slice(&f);
    }
    let i = (int_digits + ASCII_ZEROS).to_le_bytes();
    tmp[int_end - 8..int_end].copy_from_slice(&i);
    if D > 0 {
        tmp[int_end] = b'.';
    }
    tmp[8] = if sign == 1 { b'-' } else { tmp[8] };
    out[pos..pos + 32].copy_from_slice(&tmp[8..40]);
    Some(pos + sign + digits + if D > 0 { 1 + D } else { 0 })
}

const ASCII_ZEROS: u64 = 0x3030_3030_3030_3030;

/// The eight decimal digit values of `x` < 10^8, most significant in the lowest byte
/// (so `to_le_bytes` gives them in reading order), by splitting into halves, quarters and
/// single digits in the lanes of one u64: /10^4 by division, then /100 and /10 in 32- and
/// 16-bit lanes by multiply-and-shift (exact for lane values below 10^4 and 100; checked
/// for every x in the tests).
#[inline(always)]
fn digits8(x: u32) -> u64 {
    let x = x as u64;
    let (hi, lo) = (x / 10_000, x % 10_000);
    let v = hi | (lo << 32);
    let h = ((v * 10_486) >> 20) & 0x0000_007F_0000_007F;
    let v = h | ((v - h * 100) << 16);
    let t = ((v * 103) >> 10) & 0x000F_000F_000F_000F;
    t | ((v - t * 10) << 8)
}

/// [`put_fixed_d`] for any magnitude: the digits two at a time from the end.
#[inline(never)]
fn put_fixed_long<const D: usize>(out: &mut [u8], pos: usize, r: i64) -> usize {
    let mag = r.unsigned_abs();
    let (int, mut frac) = (mag / POW10[D], mag % POW10[D]);
    // Built in a 32-byte scratch (every index masked into it, so no bounds checks) and
    // copied out whole; the caller's buffer has room for it.
    let mut tmp = [0u8; 32];
    let mut len = 0;
    if r < 0 {
        tmp[0] = b'-';
        len = 1;
    }
    // The integer part without leading zeros (at least one digit), written from its end.
    let mut digits = 1;
    while digits < 16 && int >= POW10[digits] {
        digits += 1;
    }
    let mut i = len + digits;
    let mut x = int;
    while x >= 100 {
        let p = pair(x);
        x /= 100;
        i -= 2;
        tmp[i & 31] = p[0];
        tmp[(i + 1) & 31] = p[1];
    }
    if x >= 10 {
        let p = pair(x);
        tmp[(i - 2) & 31] = p[0];
        tmp[(i - 1) & 31] = p[1];
    } else {
        tmp[(i - 1) & 31] = b'0' + x as u8;
    }
    len += digits;
    if D > 0 {
        tmp[len & 31] = b'.';
        // Exactly D fraction digits, zero-padded.
        let mut j = len + 1 + D;
        for _ in 0..D / 2 {
            let p = pair(frac);
            frac /= 100;
            j -= 2;
            tmp[j & 31] = p[0];
            tmp[(j + 1) & 31] = p[1];
        }
        if D % 2 == 1 {
            tmp[(j - 1) & 31] = b'0' + frac as u8;
        }
        len += 1 + D;
    }
    out[pos..pos + 32].copy_from_slice(&tmp);
    pos + len
}

const DIGITS2: &[u8; 200] = b"\
0001020304050607080910111213141516171819\
2021222324252627282930313233343536373839\
4041424344454647484950515253545556575859\
6061626364656667686970717273747576777879\
8081828384858687888990919293949596979899";

/// Decimals needed to print the sample times of period `period_s` exactly (at most 9).
pub fn time_decimals(period_s: f64, precision: usize) -> usize {
    let mut d = 0;
    while d < 9 {
        let scaled = period_s * 10f64.powi(d as i32);
        if (scaled - scaled.round()).abs() < 1e-9 * scaled.max(1.0) {
            break;
        }
        d += 1;
    }
    d.max(precision)
}

/// Writes `t,x,y[,z]` rows: one a sample, t = n·T.
pub fn write_csv<W: Write>(
    out: W,
    traj: &Trajectory,
    with_z: bool,
    precision: usize,
) -> io::Result<()> {
    let layout =
        Layout::new(Format::Csv, with_z, precision, traj.period_s).with_carried(traj.carried_axes);
    write_trajectory(out, traj, layout)
}

/// Writes a whole trajectory in `layout`: its header, then its rows.
pub fn write_trajectory<W: Write>(mut out: W, traj: &Trajectory, layout: Layout) -> io::Result<()> {
    out.write_all(&layout.header(traj.rows.len() as u64))?;
    let mut buf = Vec::new();
    let width = layout.carried.count_ones() as usize;
    for (i, rows) in traj.rows.chunks(1 << 14).enumerate() {
        buf.clear();
        let first = traj.first_index + (i << 14) as i64;
        let at = (i << 14) * width;
        let carried = traj.carried.get(at..at + rows.len() * width).unwrap_or(&[]);
        layout.encode_carried(&mut buf, first, rows, carried);
        out.write_all(&buf)?;
    }
    out.flush()
}

/// The sample file formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// `t,x,y[,z]` with a header line (the default).
    Csv,
    /// `x y [z]`, space separated, no header, no time: one line a servo period, as
    /// LinuxCNC's halstreamer reads it (`loadrt streamer depth=… cfg=ff[f]`).
    Halstreamer,
    /// NumPy `.npy`, little-endian float64, shape (samples, 3 or 4): `t, x, y[, z]`
    /// (and the carried axes after them).
    Npy,
}

/// How rows are written: the format, the columns and the number format.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layout {
    pub format: Format,
    pub with_z: bool,
    /// Decimals of positions (text formats).
    pub precision: usize,
    /// Decimals of times (CSV).
    pub time_decimals: usize,
    pub period_s: f64,
    /// The carried axes written after the positions (`--extra-axes carry`), bit i for
    /// [`crate::parse::CARRIED`]\[i\], in that order.
    pub carried: u8,
}

impl Layout {
    pub fn new(format: Format, with_z: bool, precision: usize, period_s: f64) -> Self {
        let precision = precision.min(9);
        Layout {
            format,
            with_z,
            precision,
            time_decimals: time_decimals(period_s, precision),
            period_s,
            carried: 0,
        }
    }

    /// This layout with the carried axes of `mask` as extra columns.
    pub fn with_carried(self, mask: u8) -> Self {
        Layout {
            carried: mask,
            ..self
        }
    }

    fn cols(&self) -> usize {
        if self.with_z {
            3
        } else {
            2
        }
    }

    /// Columns of a row, the time included (the `.npy` shape's second figure).
    pub fn columns(&self) -> usize {
        1 + self.cols() + self.carried.count_ones() as usize
    }

    /// What comes before the rows: the CSV header, or an `.npy` header for `rows` samples
    /// (always [`NPY_HEADER_LEN`] bytes, so it can be rewritten once the count is known).
    pub fn header(&self, rows: u64) -> Vec<u8> {
        match self.format {
            Format::Csv => {
                let mut h = if self.with_z {
                    b"t,x,y,z".to_vec()
                } else {
                    b"t,x,y".to_vec()
                };
                for (a, &letter) in crate::parse::CARRIED.iter().enumerate() {
                    if self.carried & (1 << a) != 0 {
                        h.push(b',');
                        h.push(letter.to_ascii_lowercase());
                    }
                }
                h.push(b'\n');
                h
            }
            Format::Halstreamer => Vec::new(),
            Format::Npy => npy_header(rows, self.columns()),
        }
    }

    /// Appends the encoding of `rows`, the first being global sample `first_index`.
    pub fn encode(&self, buf: &mut Vec<u8>, first_index: i64, rows: &[[f64; 3]]) {
        self.encode_carried(buf, first_index, rows, &[]);
    }

    /// [`Layout::encode`] with the carried axes' values of the rows (`carried.count_ones()`
    /// a row, as [`crate::stream::RowSink::carried`] gives them) written after each row's
    /// positions; none are written when `carried` is empty.
    pub fn encode_carried(
        &self,
        buf: &mut Vec<u8>,
        first_index: i64,
        rows: &[[f64; 3]],
        carried: &[f64],
    ) {
        let cols = self.cols();
        let width = if carried.is_empty() {
            0
        } else {
            self.carried.count_ones() as usize
        };
        match self.format {
            Format::Csv | Format::Halstreamer => {
                self.encode_text(buf, first_index, rows, carried, width)
            }
            Format::Npy => {
                buf.reserve(rows.len() * 8 * (cols + 1 + width));
                for (i, row) in rows.iter().enumerate() {
                    let t = (first_index + i as i64) as f64 * self.period_s;
                    buf.extend_from_slice(&t.to_le_bytes());
                    for v in &row[..cols] {
                        buf.extend_from_slice(&v.to_le_bytes());
                    }
                    for v in &carried[i * width..(i + 1) * width] {
                        buf.extend_from_slice(&v.to_le_bytes());
                    }
                }
            }
        }
    }
}

impl Layout {
    /// CSV or halstreamer lines, built a block of rows at a time on the stack and appended
    /// with one copy per block.
    fn encode_text(
        &self,
        buf: &mut Vec<u8>,
        first_index: i64,
        rows: &[[f64; 3]],
        carried: &[f64],
        width: usize,
    ) {
        const ROWS: usize = 64;
        // t, x, y, z and the seven carried axes.
        const ROW_BYTES: usize = 11 * (MAX_FIXED + 1);
        let cols = self.cols();
        let csv = self.format == Format::Csv;
        let sep = if csv { b',' } else { b' ' };
        let mut block = [0u8; ROWS * ROW_BYTES];
        buf.reserve(rows.len() * (cols * (self.precision + 5) + 1));
        let last = first_index + rows.len() as i64;
        let mut clock = if csv {
            Clock::new(self.period_s, self.time_decimals, first_index.max(0), last)
        } else {
            None
        };
        for (c, chunk) in rows.chunks(ROWS).enumerate() {
            let mut pos = 0;
            for (i, row) in chunk.iter().enumerate() {
                if csv {
                    let n = first_index + (c * ROWS + i) as i64;
                    pos = match clock.as_mut().filter(|_| n >= 0) {
                        Some(clock) => clock.put(&mut block, pos),
                        None => {
                            let t = n as f64 * self.period_s;
                            put_or_format(buf, &mut block, pos, t, self.time_decimals)
                        }
                    };
                    block[pos] = sep;
                    pos += 1;
                }
                for (k, v) in row[..cols].iter().enumerate() {
                    if k > 0 {
                        block[pos] = sep;
                        pos += 1;
                    }
                    pos = put_or_format(buf, &mut block, pos, *v, self.precision);
                }
                let r = c * ROWS + i;
                for v in &carried[r * width..(r + 1) * width] {
                    block[pos] = sep;
                    pos += 1;
                    pos = put_or_format(buf, &mut block, pos, *v, self.precision);
                }
                block[pos] = b'\n';
                pos += 1;
            }
            buf.extend_from_slice(&block[..pos]);
        }
    }
}

/// The CSV time column from sample n ≥ 0 on, counted in integers: t·10^d = n·P with P =
/// T·10^d a whole number, kept as whole seconds (whose digits are kept until they change)
/// and the fraction. The same text as `put_fixed(n·T, d)`: when T·10^d is P up to the
/// rounding of T itself, the product n·T·10^d is within n·P·6·10^-16 of n·P, which rounds
/// to n·P while n·P < 5·10^14 (the guards of [`Clock::new`]; checked against the float path
/// in the tests, with periods just off a decimal, where the clock must not run).
struct Clock {
    step: u64,
    /// 10^d.
    unit: u64,
    decimals: usize,
    secs: u64,
    frac: u64,
    /// The digits of `secs` and their count.
    secs_text: [u8; 24],
    secs_len: usize,
}

impl Clock {
    /// A clock at sample `first` ≥ 0 for samples before `end`, where the integer path
    /// holds: 1 ≤ d ≤ 8, T·10^d whole and below 10^d, and n·P < 10^15 up to `end`.
    fn new(period_s: f64, decimals: usize, first: i64, end: i64) -> Option<Clock> {
        if !(1..=8).contains(&decimals) {
            return None;
        }
        let unit = POW10[decimals];
        let p = period_s * unit as f64;
        let step = p.round();
        // T·10^d a whole number up to the rounding of T and of the product (2.5·10^-16
        // relative), so that n·T·10^d = n·P·(1 + ε) with |ε| < 6·10^-16.
        if step < 1.0 || step >= unit as f64 || (p - step).abs() > 2.5e-16 * step {
            return None;
        }
        let step = step as u64;
        let end = u64::try_from(end.max(0)).ok()?;
        // n·P·|ε| < 0.5: the float path rounds to n·P.
        if end.checked_mul(step)? >= 500_000_000_000_000 {
            return None;
        }
        let at = first as u64 * step;
        let mut clock = Clock {
            step,
            unit,
            decimals,
            secs: at / unit,
            frac: at % unit,
            secs_text: [0; 24],
            secs_len: 0,
        };
        clock.spell_secs();
        Some(clock)
    }

    fn spell_secs(&mut self) {
        let mut tmp = [0u8; MAX_FIXED + 8];
        let end = put_fixed_long::<0>(&mut tmp, 0, self.secs as i64);
        self.secs_text[..end].copy_from_slice(&tmp[..end]);
        self.secs_len = end;
    }

    /// Writes this sample's time at `out[pos..]` (room as for [`put_fixed`]) and moves to
    /// the next sample.
    #[inline(always)]
    fn put(&mut self, out: &mut [u8], pos: usize) -> usize {
        let n = self.secs_len;
        out[pos..pos + 24].copy_from_slice(&self.secs_text);
        out[pos + n] = b'.';
        let digits = (digits8(self.frac as u32) + ASCII_ZEROS) >> (8 * (8 - self.decimals));
        out[pos + n + 1..pos + n + 9].copy_from_slice(&digits.to_le_bytes());
        self.frac += self.step;
        if self.frac >= self.unit {
            self.frac -= self.unit;
            self.secs += 1;
            self.spell_secs();
        }
        pos + n + 1 + self.decimals
    }
}

/// [`put_fixed`] into `block`, or (where it cannot) `block[..pos]` and then the general
/// formatter's text appended to `buf`, leaving the block empty.
#[inline(always)]
fn put_or_format(buf: &mut Vec<u8>, block: &mut [u8], pos: usize, v: f64, d: usize) -> usize {
    match put_fixed(block, pos, v, d) {
        Some(end) => end,
        None => {
            buf.extend_from_slice(&block[..pos]);
            let _ = write!(buf, "{:.*}", d, v);
            0
        }
    }
}

/// Length of the `.npy` header [`Layout::header`] writes (format version 1.0).
pub const NPY_HEADER_LEN: usize = 128;

/// An `.npy` v1.0 header for a C-order float64 array of `rows` × `cols`, padded to
/// [`NPY_HEADER_LEN`] bytes; the row count is right-aligned in a fixed field.
pub fn npy_header(rows: u64, cols: usize) -> Vec<u8> {
    let dict =
        format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({rows:>20}, {cols}), }}");
    let mut h = b"\x93NUMPY\x01\x00".to_vec();
    let len = NPY_HEADER_LEN - 10;
    h.extend_from_slice(&(len as u16).to_le_bytes());
    h.extend_from_slice(dict.as_bytes());
    while h.len() < NPY_HEADER_LEN - 1 {
        h.push(b' ');
    }
    h.push(b'\n');
    h
}

/// Rows an encoder takes at a time.
const PIECE_ROWS: usize = 1 << 14;

/// A piece of rows on its way to an encoder: its place in the output, the global index
/// of its first row, the rows.
/// of its first row, the rows, the carried axes' values of the rows.
type Piece = (u64, i64, Vec<[f64; 3]>, Vec<f64>);

/// A row sink whose rows are encoded on `threads` encoder threads while a writer thread
/// writes the encoded pieces in order, so planning, encoding and writing all overlap.
/// At most a fixed number of pieces is in flight (the producer waits for a free buffer),
/// which bounds the memory whatever the speed of the disk. Built by
/// [`with_parallel_writer`].
pub struct ChannelSink {
    tx: Option<std::sync::mpsc::SyncSender<Piece>>,
    spare: std::sync::mpsc::Receiver<Vec<[f64; 3]>>,
    /// Row buffers made so far, at most `pool`.
    made: usize,
    pool: usize,
    next: u64,
    /// Set by the writer when a write failed: stop producing.
    failed: std::sync::Arc<std::sync::atomic::AtomicBool>,
    pub rows: u64,
    /// The layout's carried axes, and the values [`crate::stream::RowSink::carried`] gave
    /// for the next rows.
    carried_axes: u8,
    carried: Vec<f64>,
}

impl ChannelSink {
    fn buffer(&mut self) -> io::Result<Vec<[f64; 3]>> {
        if let Ok(v) = self.spare.try_recv() {
            return Ok(v);
        }
        if self.made < self.pool {
            self.made += 1;
            return Ok(Vec::with_capacity(PIECE_ROWS));
        }
        self.spare.recv().map_err(|_| stopped())
    }
}

fn stopped() -> io::Error {
    io::Error::new(io::ErrorKind::BrokenPipe, "the writer stopped")
}

impl crate::stream::RowSink for ChannelSink {
    fn carried_axes(&self) -> u8 {
        self.carried_axes
    }

    fn carried(&mut self, _first_index: i64, values: &[f64]) -> io::Result<()> {
        self.carried.clear();
        self.carried.extend_from_slice(values);
        Ok(())
    }

    fn rows(&mut self, first_index: i64, rows: &[[f64; 3]]) -> io::Result<()> {
        let width = self.carried_axes.count_ones() as usize;
        for (k, piece) in rows.chunks(PIECE_ROWS).enumerate() {
            if self.failed.load(std::sync::atomic::Ordering::Relaxed) {
                return Err(stopped());
            }
            let mut v = self.buffer()?;
            v.clear();
            v.extend_from_slice(piece);
            let first = first_index + (k * PIECE_ROWS) as i64;
            let at = k * PIECE_ROWS * width;
            let carried = self
                .carried
                .get(at..at + piece.len() * width)
                .map_or_else(Vec::new, <[f64]>::to_vec);
            let tx = self.tx.as_ref().expect("open");
            tx.send((self.next, first, v, carried))
                .map_err(|_| stopped())?;
            self.next += 1;
            self.rows += piece.len() as u64;
        }
        Ok(())
    }
}

/// Runs `produce` with a [`ChannelSink`] whose rows are encoded on `threads` threads and
/// written to `out` in order, after the layout's header (`Layout::header(0)`), which is
/// written with the first rows: a run that fails before any row writes nothing. Returns
/// what `produce` returned, the row count, and the writer's result (the first write
/// error, if any).
pub fn with_parallel_writer<W: Write + Send, T>(
    mut out: W,
    layout: Layout,
    threads: usize,
    produce: impl FnOnce(&mut ChannelSink) -> T,
) -> (T, u64, io::Result<W>) {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::mpsc::{channel, sync_channel};
    use std::sync::{Arc, Mutex};
    let threads = threads.max(1);
    let pool = 2 * threads + 2;
    let (work_tx, work_rx) = sync_channel::<Piece>(pool);
    let work_rx = Mutex::new(work_rx);
    let (done_tx, done_rx) = sync_channel::<(u64, Vec<u8>, Vec<[f64; 3]>)>(pool);
    let (spare_tx, spare_rx) = channel();
    let spare_bytes: Mutex<Vec<Vec<u8>>> = Mutex::new(Vec::new());
    let failed = Arc::new(AtomicBool::new(false));
    std::thread::scope(|scope| {
        for _ in 0..threads {
            let done_tx = done_tx.clone();
            let (work_rx, spare_bytes) = (&work_rx, &spare_bytes);
            scope.spawn(move || loop {
                let piece = work_rx.lock().expect("encoder queue").recv();
                let Ok((seq, first, rows, carried)) = piece else {
                    return;
                };
                let mut bytes = spare_bytes
                    .lock()
                    .expect("byte buffers")
                    .pop()
                    .unwrap_or_default();
                bytes.clear();
                layout.encode_carried(&mut bytes, first, &rows, &carried);
                if done_tx.send((seq, bytes, rows)).is_err() {
                    return;
                }
            });
        }
        drop(done_tx);
        let writer_failed = Arc::clone(&failed);
        let spare_bytes = &spare_bytes;
        let writer = scope.spawn(move || -> io::Result<W> {
            // Pieces that arrived before their turn, by sequence number.
            let mut waiting = std::collections::BTreeMap::new();
            let mut next = 0u64;
            let mut error: Option<io::Error> = None;
            for (seq, bytes, rows) in done_rx {
                waiting.insert(seq, (bytes, rows));
                while let Some((bytes, rows)) = waiting.remove(&next) {
                    if error.is_none() {
                        let header = if next == 0 {
                            layout.header(0)
                        } else {
                            Vec::new()
                        };
                        if let Err(e) = out.write_all(&header).and_then(|_| out.write_all(&bytes)) {
                            writer_failed.store(true, Ordering::Relaxed);
                            error = Some(e);
                        }
                    }
                    next += 1;
                    spare_bytes.lock().expect("byte buffers").push(bytes);
                    let _ = spare_tx.send(rows);
                }
            }
            match error {
                Some(e) => Err(e),
                None => out.flush().map(|_| out),
            }
        });
        let mut sink = ChannelSink {
            tx: Some(work_tx),
            spare: spare_rx,
            made: 0,
            pool,
            next: 0,
            failed,
            rows: 0,
            carried_axes: layout.carried,
            carried: Vec::new(),
        };
        let result = produce(&mut sink);
        let rows = sink.rows;
        // Closing the queue ends the encoders, and then the writer.
        drop(sink);
        let written = writer.join().expect("writer thread");
        (result, rows, written)
    })
}

/// One junction in the report.
#[derive(Debug, Clone, Serialize)]
pub struct JunctionReport {
    pub index: usize,
    /// G-code line of the corner point.
    pub line: usize,
    pub q_deg: f64,
    pub eta: f64,
    pub k: f64,
    pub v1_mm_s: f64,
    pub v2_mm_s: f64,
    pub v3_mm_s: f64,
    pub cap_mm_s: f64,
    pub speed_mm_s: f64,
    pub delta_mm2: f64,
    pub delta_axis_mm: [f64; 3],
    /// √δ̂, mm: the Eq. 17 index on a length scale, beside the measured deviation (it is
    /// an index of how much the corner is cut, not a distance).
    pub sqrt_delta_mm: f64,
    /// Largest distance of the written command from the programmed path near this
    /// junction (samples nearest to it along the path), mm: measured, not estimated.
    pub measured_deviation_mm: Option<f64>,
    /// The same for the predicted response of the machine's axis models to the written
    /// command (src/response.rs), mm: in mm mode (None in Eq. 17 mode or without a model).
    pub response_deviation_mm: Option<f64>,
    /// Corner tolerance in mm in force here (None: Eq. 17 mode).
    pub tolerance_mm: Option<f64>,
    /// Time held at rest here inside a run (safety pause, or the pause that holds the
    /// corner tolerance), s.
    pub pause_s: f64,
    pub stop: Option<StopReason>,
}

impl JunctionReport {
    /// The record of junction `index` (G-code `line`) from its planned figures; the
    /// junction's own tolerance, pause and stop, and the measured deviation if any.
    pub fn new(
        index: usize,
        line: usize,
        p: &JunctionPlan,
        at: (Option<f64>, f64, Option<StopReason>),
        measured_deviation_mm: Option<f64>,
    ) -> Self {
        let (tolerance_mm, pause_s, stop) = at;
        JunctionReport {
            index,
            line,
            q_deg: p.q_rad.to_degrees(),
            eta: p.eta,
            k: p.k,
            v1_mm_s: p.v1,
            v2_mm_s: p.v2,
            v3_mm_s: p.v3,
            cap_mm_s: p.cap,
            speed_mm_s: p.speed,
            delta_mm2: p.delta_mm2,
            delta_axis_mm: p.delta_axis_mm,
            sqrt_delta_mm: p.delta_mm2.sqrt(),
            measured_deviation_mm,
            response_deviation_mm: None,
            tolerance_mm,
            pause_s,
            stop,
        }
    }
}

/// Totals of a run of the planner.
#[derive(Debug, Clone, Serialize)]
pub struct Totals {
    pub start_mm: [f64; 3],
    pub end_mm: [f64; 3],
    pub blocks: usize,
    pub junctions: usize,
    /// Programmed motion: t = 0 to the end of the last block, s.
    pub cycle_time_programmed_s: f64,
    /// Written command: first to last sample, lead-in and tail included, s.
    pub cycle_time_written_s: f64,
    pub samples: usize,
    pub first_sample_t_s: f64,
    pub last_sample_t_s: f64,
    pub max_delta_mm2: f64,
    pub min_junction_speed_mm_s: f64,
    pub mean_junction_speed_mm_s: f64,
    pub max_junction_speed_mm_s: f64,
    /// Lead-in of the first run and tail of the last, s.
    pub lead_in_s: f64,
    pub tail_s: f64,
    pub command: CommandStats,
    pub limits: Limits,
    pub regulation_passes: usize,
    /// Smallest corner tolerance in mm in force (None: Eq. 17 mode everywhere).
    pub tolerance_mm: Option<f64>,
    /// Passes of the mm-tolerance search (plan + render + measure; 0 in Eq. 17 mode).
    pub tolerance_passes: usize,
    /// Largest measured deviation of the written command from the programmed path near
    /// any junction, mm.
    pub max_measured_deviation_mm: Option<f64>,
    /// What the corner tolerance in mm was held on (None: Eq. 17 mode).
    pub tolerance_on: Option<crate::machine::ToleranceOn>,
    /// Largest predicted-response deviation near any junction, mm (mm mode with a model).
    pub max_response_deviation_mm: Option<f64>,
    pub warnings: usize,
}

/// The machine limits the command is compared against.
#[derive(Debug, Clone, Serialize)]
pub struct Limits {
    /// Vmax, the path speed limit.
    pub max_feed_mm_s: f64,
    /// The G0 speed.
    pub rapid_mm_s: f64,
    /// A, the path acceleration.
    pub accel_mm_s2: f64,
    pub tolerance_mm2: f64,
    /// Per-axis limits, where the machine has them.
    pub axis_limits: crate::machine::AxisLimitsSet,
}

impl Limits {
    pub fn of(machine: &crate::machine::Machine) -> Self {
        Limits {
            max_feed_mm_s: machine.max_feed_mm_s,
            rapid_mm_s: machine.rapid_speed(),
            accel_mm_s2: machine.accel_mm_s2,
            tolerance_mm2: machine.tolerance_mm2,
            axis_limits: machine.axis_limits,
        }
    }
}

/// What the report says of the run before its junctions.
#[derive(Debug, Clone, Serialize)]
pub struct ReportHead {
    pub file: String,
    pub machine: String,
    pub shaper: String,
    pub compensation: bool,
    pub period_s: f64,
    /// Shaper mean delay τ common to all axes, s.
    pub tau_s: f64,
}

/// The JSON report of `--report`.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    #[serde(flatten)]
    pub head: ReportHead,
    pub totals: Totals,
    pub junctions: Vec<JunctionReport>,
    pub stops: Vec<StopInfo>,
    pub runs: Vec<RunInfo>,
    pub warnings: Vec<PlanWarning>,
}

/// Junction figures of interest in a summary: only the junctions that are not stops.
pub fn moving_junction_speeds(plan: &Plan) -> Vec<f64> {
    (1..plan.junctions.len().saturating_sub(1))
        .filter(|&j| plan.path.junctions[j].stop.is_none())
        .map(|j| plan.speeds[j])
        .collect()
}

impl Report {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        file: &str,
        machine: &crate::machine::Machine,
        shaper: &str,
        compensation: bool,
        tau_s: f64,
        plan: &Plan,
        traj: &Trajectory,
        warnings: Vec<PlanWarning>,
    ) -> Self {
        let blocks = &plan.path.blocks;
        let junctions: Vec<JunctionReport> = plan
            .junctions
            .iter()
            .enumerate()
            .map(|(j, p)| {
                let at = &plan.path.junctions[j];
                JunctionReport::new(j, at.line, p, (at.tolerance_mm, at.pause_s, at.stop), None)
            })
            .collect();
        let speeds = moving_junction_speeds(plan);
        let (min_v, max_v, mean_v) = if speeds.is_empty() {
            (0.0, 0.0, 0.0)
        } else {
            (
                speeds.iter().copied().fold(f64::INFINITY, f64::min),
                speeds.iter().copied().fold(0.0, f64::max),
                speeds.iter().sum::<f64>() / speeds.len() as f64,
            )
        };
        let last_run = traj.runs.last();
        let programmed = last_run.map_or(0.0, |r| traj.time(r.offset) + r.motion_s);
        let totals = Totals {
            start_mm: plan.path.start_mm,
            end_mm: blocks.last().map_or(plan.path.start_mm, |b| b.end_mm),
            blocks: blocks.len(),
            junctions: plan.junctions.len(),
            cycle_time_programmed_s: programmed,
            cycle_time_written_s: traj.written_s(),
            samples: traj.rows.len(),
            first_sample_t_s: traj.time(traj.first_index),
            last_sample_t_s: traj.time(traj.first_index + traj.rows.len() as i64 - 1),
            max_delta_mm2: plan
                .junctions
                .iter()
                .map(|j| j.delta_mm2)
                .fold(0.0, f64::max),
            min_junction_speed_mm_s: min_v,
            mean_junction_speed_mm_s: mean_v,
            max_junction_speed_mm_s: max_v,
            lead_in_s: traj.runs.first().map_or(0.0, |r| r.lead_in_s),
            tail_s: last_run.map_or(0.0, |r| r.tail_s),
            command: traj.stats(),
            limits: Limits::of(machine),
            regulation_passes: plan.passes,
            tolerance_mm: plan
                .path
                .junctions
                .iter()
                .filter_map(|j| j.tolerance_mm)
                .reduce(f64::min),
            tolerance_passes: 0,
            max_measured_deviation_mm: None,
            tolerance_on: None,
            max_response_deviation_mm: None,
            warnings: warnings.len(),
        };
        Report {
            head: ReportHead {
                file: file.to_string(),
                machine: machine.name.clone(),
                shaper: shaper.to_string(),
                compensation,
                period_s: traj.period_s,
                tau_s,
            },
            totals,
            junctions,
            stops: traj.stops.clone(),
            runs: traj.runs.clone(),
            warnings,
        }
    }
}

impl Report {
    /// Adds the measured deviation near every junction (one value a junction) and the
    /// passes of the mm-tolerance search.
    pub fn with_measured(mut self, measured_mm: &[f64], plan: &Plan, passes: usize) -> Self {
        debug_assert_eq!(measured_mm.len(), plan.junctions.len());
        for (j, m) in self.junctions.iter_mut().zip(measured_mm) {
            j.measured_deviation_mm = Some(*m);
        }
        self.totals.max_measured_deviation_mm = measured_mm.iter().copied().reduce(f64::max);
        self.totals.tolerance_passes = passes;
        self
    }

    /// Adds what the mm tolerance was held on and, where the machine has a model, the
    /// predicted response's deviation near every junction.
    pub fn with_response(
        mut self,
        on: crate::machine::ToleranceOn,
        response_mm: Option<&[f64]>,
    ) -> Self {
        self.totals.tolerance_on = Some(on);
        if let Some(r) = response_mm {
            for (j, d) in self.junctions.iter_mut().zip(r) {
                j.response_deviation_mm = Some(*d);
            }
            self.totals.max_response_deviation_mm = r.iter().copied().reduce(f64::max);
        }
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The next state of a xorshift generator, and from it a value uniform in ±½ times a
    /// power of ten between 10^lowest and 10^(lowest + decades − 1).
    fn random_value(x: &mut u64, decades: u64, lowest: i32) -> f64 {
        *x ^= *x << 13;
        *x ^= *x >> 7;
        *x ^= *x << 17;
        let mag = 10f64.powi((*x % decades) as i32 + lowest);
        ((*x >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * mag
    }

    fn fixed(v: f64, d: usize) -> String {
        let mut b = Vec::new();
        push_fixed(&mut b, v, d);
        String::from_utf8(b).unwrap()
    }

    /// std's formatter, without the sign of a negative zero (the reference of the tests).
    fn std_fixed(v: f64, d: usize) -> String {
        let s = format!("{:.*}", d, v);
        if s.trim_start_matches('-')
            .chars()
            .all(|c| c == '0' || c == '.')
        {
            s.trim_start_matches('-').to_string()
        } else {
            s
        }
    }

    /// Against std's formatter, which rounds the exact binary value half to even; the
    /// values are chosen away from ties.
    #[test]
    fn fixed_matches_std_formatting() {
        let values = [
            0.0,
            1.0,
            -1.0,
            0.123456789,
            -12.3456784,
            1e-7,
            -4e-7,
            99999.9999996,
            123456.5,
            1e6,
            -1e6,
            0.5e-6,
        ];
        for v in values {
            for d in [0, 1, 3, 6, 9] {
                let want = std_fixed(v, d);
                if (v * 10f64.powi(d as i32)).fract().abs() == 0.5 {
                    continue;
                }
                assert_eq!(fixed(v, d), want, "{v} at {d}");
            }
        }
    }

    /// The two-digit formatter against std on many values of every magnitude the
    /// samples take (ties, which std rounds to even on the binary value, skipped).
    #[test]
    fn fixed_matches_std_on_many_values() {
        let mut x = 0x1234_5678_9abc_def1u64;
        for _ in 0..20_000 {
            let v = random_value(&mut x, 14, -8);
            for d in [0, 3, 6, 9] {
                let scaled = v * 10f64.powi(d as i32);
                if (scaled.abs().fract() - 0.5).abs() < 1e-6 {
                    continue;
                }
                let want = std_fixed(v, d);
                assert_eq!(fixed(v, d), want, "{v} at {d}");
            }
        }
    }

    /// The integer rounding against `f64::round` (half away from zero) on exact halves,
    /// their neighbours one ulp away, and random values up to the limit.
    #[test]
    fn integer_rounding_is_f64_round() {
        let check = |v: f64| {
            let y = v * 1e6;
            let want = y.round();
            match scaled_round::<6>(v) {
                Some(r) => assert_eq!(r as f64, want, "{v:e}"),
                None => assert!(want.is_nan() || want.abs() >= 9.0e15, "{v:e}"),
            }
        };
        let mut x = 0x2545_f491_4f6c_dd1du64;
        for k in 0..200_000 {
            let v = random_value(&mut x, 22, -10);
            let n = (x >> 20) as f64 * if k % 2 == 0 { 1.0 } else { -1.0 };
            let half = (n + 0.5) / 1e6;
            for v in [half, half.next_up(), half.next_down(), n / 1e6] {
                check(v);
            }
            check(v);
        }
        for v in [
            0.0,
            -0.0,
            0.5e-6,
            -0.5e-6,
            8.999_999_999_999_999e9,
            9e9,
            -9e9,
            1e300,
        ] {
            check(v);
        }
        check(f64::NAN);
        check(f64::INFINITY);
    }

    /// The lane arithmetic of `digits8` against plain division, for every x below 10^8.
    #[test]
    fn eight_digits_at_a_time() {
        let reference = |x: u32| {
            let mut d = [0u8; 8];
            let mut y = x;
            for k in (0..8).rev() {
                d[k] = (y % 10) as u8;
                y /= 10;
            }
            u64::from_le_bytes(d)
        };
        for x in 0..100_000_000 {
            assert_eq!(digits8(x), reference(x), "{x}");
        }
    }

    /// The eight-at-a-time path against the two-digit loop, for every decimal count it
    /// takes, on values of every magnitude and sign.
    #[test]
    fn both_digit_paths_agree() {
        fn check<const D: usize>(v: f64) {
            let (mut a, mut b) = ([0u8; 64], [0u8; 64]);
            let Some(n) = put_fixed_d::<D>(&mut a, 3, v) else {
                return;
            };
            let m = put_fixed_long::<D>(&mut b, 3, scaled_round::<D>(v).unwrap());
            assert_eq!(&a[3..n], &b[3..m], "{v:e} at {D}");
        }
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..100_000 {
            let v = random_value(&mut x, 20, -9);
            check::<0>(v);
            check::<1>(v);
            check::<2>(v);
            check::<3>(v);
            check::<4>(v);
            check::<5>(v);
            check::<6>(v);
            check::<7>(v);
            check::<8>(v);
            check::<9>(v);
        }
    }

    /// The integer clock of the CSV time column against the float path, for periods whose
    /// decimals it takes (and some it must refuse), across zero and whole seconds, far out.
    #[test]
    fn clock_matches_float_times() {
        for (period, first) in [
            (0.001, -5),
            (0.001, 999_990),
            (0.00025, 0),
            (0.0005, 123_456_789),
            (0.004, 3),
            (0.1, 0),
            (0.000125, 7_999_999_000),
            (1.0 / 3000.0, 0),
            (2.5, 0),
        ] {
            for precision in [0, 3, 6] {
                let layout = Layout::new(Format::Csv, false, precision, period);
                let rows = vec![[0.0; 3]; 3000];
                let mut got = Vec::new();
                layout.encode(&mut got, first, &rows);
                let got = String::from_utf8(got).unwrap();
                for (i, line) in got.lines().enumerate() {
                    let t = (first + i as i64) as f64 * period;
                    let mut want = Vec::new();
                    push_fixed(&mut want, t, layout.time_decimals);
                    let want = String::from_utf8(want).unwrap();
                    assert_eq!(
                        line.split(',').next().unwrap(),
                        want,
                        "{period} {first} {i}"
                    );
                }
            }
        }
    }

    #[test]
    fn no_negative_zero_and_huge_values() {
        assert_eq!(fixed(-1e-12, 6), "0.000000");
        assert_eq!(fixed(-0.0, 3), "0.000");
        assert_eq!(fixed(1e300, 2), format!("{:.2}", 1e300));
    }

    /// halstreamer lines: positions only, space separated, no header; CSV keeps t first.
    #[test]
    fn text_layouts() {
        let rows = [[1.0, -2.5, 0.25], [1.5, 0.0, 3.0]];
        let mut b = Vec::new();
        let hal = Layout::new(Format::Halstreamer, false, 3, 0.001);
        assert!(hal.header(2).is_empty());
        hal.encode(&mut b, -1, &rows);
        assert_eq!(String::from_utf8(b).unwrap(), "1.000 -2.500\n1.500 0.000\n");
        let mut b = Vec::new();
        let csv = Layout::new(Format::Csv, true, 2, 0.001);
        assert_eq!(csv.header(0), b"t,x,y,z\n");
        csv.encode(&mut b, -1, &rows);
        assert_eq!(
            String::from_utf8(b).unwrap(),
            "-0.001,1.00,-2.50,0.25\n0.000,1.50,0.00,3.00\n"
        );
    }

    /// Whole CSV and halstreamer batches against lines built with std's formatter, on
    /// random rows of every magnitude, with values the integer path cannot take (huge, not
    /// finite) in the middle of a block.
    #[test]
    fn text_batches_match_std_lines() {
        let mut x = 0x0dd_ba11_cafe_f00du64;
        let mut rows = Vec::new();
        for i in 0..1000 {
            let mut row = [0.0; 3];
            for v in &mut row {
                *v = random_value(&mut x, 12, -6);
            }
            if i == 100 {
                row[1] = 3e17;
            }
            if i == 101 {
                row[0] = f64::INFINITY;
            }
            rows.push(row);
        }
        for (format, with_z, precision) in [
            (Format::Csv, true, 6),
            (Format::Csv, false, 3),
            (Format::Halstreamer, true, 9),
            (Format::Halstreamer, false, 0),
        ] {
            let layout = Layout::new(format, with_z, precision, 0.001);
            let mut got = Vec::new();
            layout.encode(&mut got, -7, &rows);
            let got = String::from_utf8(got).unwrap();
            let cols = if with_z { 3 } else { 2 };
            let sep = if format == Format::Csv { "," } else { " " };
            for (i, (line, row)) in got.lines().zip(&rows).enumerate() {
                let mut fields: Vec<String> = Vec::new();
                if format == Format::Csv {
                    let t = (i as i64 - 7) as f64 * 0.001;
                    fields.push(std_fixed(t, layout.time_decimals));
                }
                let tie = row[..cols].iter().any(|v| {
                    let s = v * 10f64.powi(precision as i32);
                    s.is_finite() && (s.abs().fract() - 0.5).abs() < 1e-6
                });
                if tie {
                    continue;
                }
                fields.extend(row[..cols].iter().map(|v| std_fixed(*v, precision)));
                assert_eq!(line, fields.join(sep), "row {i} in {format:?}");
            }
            assert_eq!(got.lines().count(), rows.len());
        }
    }

    /// The .npy header follows format 1.0: magic, a little-endian length, a dict padded
    /// with spaces to a multiple of 64 bytes ending in a newline; records are f64 LE.
    #[test]
    fn npy_layout() {
        let h = npy_header(12345, 4);
        assert_eq!(h.len(), NPY_HEADER_LEN);
        assert_eq!(h.len() % 64, 0);
        assert_eq!(&h[..8], b"\x93NUMPY\x01\x00");
        assert_eq!(
            u16::from_le_bytes([h[8], h[9]]) as usize,
            NPY_HEADER_LEN - 10
        );
        let dict = std::str::from_utf8(&h[10..]).unwrap();
        assert!(dict.ends_with('\n'));
        assert!(dict.contains("'descr': '<f8'") && dict.contains("'fortran_order': False"));
        assert!(dict.replace(' ', "").contains("'shape':(12345,4)"));
        let mut b = Vec::new();
        Layout::new(Format::Npy, true, 6, 0.001).encode(&mut b, 2, &[[1.0, 2.0, 3.0]]);
        assert_eq!(b.len(), 32);
        assert_eq!(f64::from_le_bytes(b[..8].try_into().unwrap()), 0.002);
        assert_eq!(f64::from_le_bytes(b[24..].try_into().unwrap()), 3.0);
    }

    #[test]
    fn time_decimals_cover_the_period() {
        assert_eq!(time_decimals(0.001, 0), 3);
        assert_eq!(time_decimals(0.001, 6), 6);
        assert_eq!(time_decimals(0.00025, 2), 5);
        assert_eq!(time_decimals(0.5, 0), 1);
    }
}
