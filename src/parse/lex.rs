//! Splitting text into lines and lines into words (a letter and a number).

use super::expr::{self, Ctx, ExprError};

/// One word of a block: an upper-cased letter and its number.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Word {
    pub letter: u8,
    pub value: f64,
    /// Byte offset of the letter in the line.
    pub start: usize,
    /// Byte offset just past the word's last non-blank character.
    pub end: usize,
}

/// What a line turned out to be.
#[derive(Debug, PartialEq, Eq)]
pub(crate) enum LineKind {
    /// Words (possibly none) to interpret.
    Words,
    /// A block-deleted line or a lone `O` program number: nothing to do.
    Skip,
    /// A `%` program delimiter line.
    Percent,
}

/// A lexical error: the byte range of the offending text and what to say.
#[derive(Debug)]
pub(crate) struct LexError {
    pub start: usize,
    pub end: usize,
    pub message: String,
}

impl From<ExprError> for LexError {
    fn from(e: ExprError) -> Self {
        LexError {
            start: e.start,
            end: e.end,
            message: e.message,
        }
    }
}

/// The end of the run of digits at `line[i..]`, each appended to `mantissa` (wrapping:
/// the caller counts the digits to know whether it is exact).
fn digit_run(line: &[u8], mut i: usize, mantissa: &mut u64) -> usize {
    while i < line.len() && line[i].is_ascii_digit() {
        *mantissa = mantissa
            .wrapping_mul(10)
            .wrapping_add(u64::from(line[i] - b'0'));
        i += 1;
    }
    i
}

/// Just past the `)` closing the comment that opens at `line[i]`.
fn comment_end(line: &[u8], i: usize) -> Result<usize, LexError> {
    match line[i + 1..].iter().position(|&b| b == b')') {
        Some(k) => Ok(i + k + 2),
        None => Err(err(
            i,
            i + 1,
            "unclosed comment: '(' has no ')' on this line; close it or use ';' for a comment to the end of the line",
        )),
    }
}

fn err(start: usize, end: usize, message: impl Into<String>) -> LexError {
    LexError {
        start,
        end,
        message: message.into(),
    }
}

/// Largest magnitude accepted for any number, in program units.
pub(crate) const MAX_ABS: f64 = 1e9;

#[inline]
fn is_blank(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | 0x0b | 0x0c)
}

/// Finds the end of the line starting at `pos` and where the next line starts.
///
/// A line ends at `\n`, at `\r\n`, or at a lone `\r` (old-Mac style), as an editor
/// counts them: `\n\n` and `\r\r` are two line ends with an empty line between, and so
/// is PyCAM's `\r\r\n` (a `\r`, then a `\r\n`).
#[inline]
pub(crate) fn next_line(src: &[u8], pos: usize) -> (usize, usize) {
    match find_line_end(&src[pos..]) {
        None => (src.len(), src.len()),
        Some(i) => {
            let end = pos + i;
            let mut j = end + 1;
            if src[end] == b'\r' && j < src.len() && src[j] == b'\n' {
                j += 1;
            }
            (end, j)
        }
    }
}

/// Index of the first `\n` or `\r` in `s`.
///
/// Eight bytes at a time: a byte b of the word w is zero in w ^ (b·0x0101..) exactly where
/// it equals b, and (x − 0x0101..) & !x & 0x8080.. marks the lowest zero byte of x
/// correctly (a borrow can only mark bytes above a true zero), so the lowest mark is the
/// answer.
#[inline]
pub(crate) fn find_line_end(s: &[u8]) -> Option<usize> {
    const LO: u64 = 0x0101_0101_0101_0101;
    const HI: u64 = 0x8080_8080_8080_8080;
    let mut chunks = s.chunks_exact(8);
    let mut base = 0;
    for chunk in chunks.by_ref() {
        let mut bytes = [0u8; 8];
        bytes.copy_from_slice(chunk);
        let w = u64::from_le_bytes(bytes);
        let lf = w ^ (LO * u64::from(b'\n'));
        let cr = w ^ (LO * u64::from(b'\r'));
        let marks = ((lf.wrapping_sub(LO) & !lf) | (cr.wrapping_sub(LO) & !cr)) & HI;
        if marks != 0 {
            return Some(base + (marks.trailing_zeros() / 8) as usize);
        }
        base += 8;
    }
    chunks
        .remainder()
        .iter()
        .position(|&b| b == b'\n' || b == b'\r')
        .map(|k| base + k)
}

/// Splits the common line — letters each followed at once by a plain number
/// (`G1 X12.5 Y-3`), blanks between the words, nothing else — into the words
/// [`lex_line`] would give, without its other cases. False for any other line (a comment,
/// an `O` word, blanks inside a number, a long mantissa, a value out of range ...): then
/// `words` is to be discarded and `lex_line` reads the line.
#[inline]
pub(crate) fn lex_simple(line: &[u8], words: &mut Vec<Word>) -> bool {
    words.clear();
    let n = line.len();
    let mut i = 0;
    loop {
        while i < n && is_blank(line[i]) {
            i += 1;
        }
        if i == n {
            return true;
        }
        let start = i;
        let letter = line[i].to_ascii_uppercase();
        if !letter.is_ascii_uppercase() || letter == b'O' {
            return false;
        }
        i += 1;
        let negative = i < n && line[i] == b'-';
        if i < n && (line[i] == b'-' || line[i] == b'+') {
            i += 1;
        }
        let mut mantissa: u64 = 0;
        let run = i;
        i = digit_run(line, i, &mut mantissa);
        let mut count = i - run;
        let mut frac = 0;
        if i < n && line[i] == b'.' {
            i += 1;
            let run = i;
            i = digit_run(line, i, &mut mantissa);
            frac = i - run;
            count += frac;
        }
        if count == 0 {
            return false;
        }
        let end = i;
        // Only another word or the line's end may follow: after blanks, a digit or a
        // point would continue this number (`X1 2` is X12) and a sign spoils it.
        while i < n && is_blank(line[i]) {
            i += 1;
        }
        if i < n && !line[i].is_ascii_alphabetic() {
            return false;
        }
        let exact = count <= 19 && mantissa <= 1 << 53;
        let Some(value) = exact_decimal(negative, mantissa, exact, frac) else {
            return false;
        };
        if value.abs() > MAX_ABS {
            return false;
        }
        words.push(Word {
            letter,
            value,
            start,
            end,
        });
    }
}

/// Splits one line (without its line end) into words.
///
/// Handles `( )` and `;` comments, `%` lines, `/` block delete at the start of
/// the line, `O` program numbers, and a RepRap `*NN` checksum, which must come
/// after the words and is the XOR of every byte before the `*`. A word's number may be
/// a `#` parameter or a `[ ]` expression, and `#... = value` assignments are recorded in
/// `ctx.params.pending`, `(DEBUG,` `(PRINT,` `(MSG,` comments in `ctx.params.messages`
/// (both cleared first).
pub(crate) fn lex_line(
    line: &[u8],
    words: &mut Vec<Word>,
    scratch: &mut Vec<u8>,
    ctx: &mut Ctx,
) -> Result<LineKind, LexError> {
    ctx.params.pending.clear();
    ctx.params.messages.clear();
    words.clear();
    let n = line.len();
    let mut i = 0;
    while i < n && is_blank(line[i]) {
        i += 1;
    }
    if i < n && line[i] == b'%' {
        return Ok(LineKind::Percent);
    }
    if i < n && line[i] == b'/' {
        return Ok(LineKind::Skip);
    }
    while i < n {
        let c = line[i];
        if is_blank(c) {
            i += 1;
            continue;
        }
        match c {
            b'(' => {
                let end = comment_end(line, i)?;
                if let Some((kind, at)) = expr::message_kind(&line[i + 1..end - 1]) {
                    ctx.params.messages.push((kind, i + 1 + at, end - 1));
                }
                i = end;
            }
            b'#' => i = expr::assignment_at(line, i, ctx)?,
            b';' => break,
            b'*' => {
                check_checksum(line, i)?;
                break;
            }
            b'a'..=b'z' | b'A'..=b'Z' => {
                let w = lex_word(line, i, scratch, ctx)?;
                i = w.end;
                if w.letter == b'O' {
                    check_o_word(line, &w, words)?;
                    return Ok(LineKind::Skip);
                }
                words.push(w);
            }
            _ => return Err(bad_char(line, i)),
        }
    }
    Ok(LineKind::Words)
}

fn bad_char(line: &[u8], i: usize) -> LexError {
    let c = line[i];
    match c {
        b')' => err(i, i + 1, "')' without an opening '(': remove it or open the comment"),
        b'[' => err(
            i,
            i + 1,
            "expression '[' not after a letter: an expression is the value of a word, e.g. X[2 * #1]",
        ),
        b']' => err(i, i + 1, "']' without an opening '[': remove it or open the expression"),
        b'=' => err(
            i,
            i + 1,
            "'=' not after a parameter: an assignment is #1 = value or #<name> = value",
        ),
        b'/' => err(
            i,
            i + 1,
            "'/' (block delete) only counts at the start of a line; remove it here",
        ),
        b'%' => err(
            i,
            i + 1,
            "'%' is a program delimiter and must be alone on its line",
        ),
        0..=0x1f | 0x7f => err(
            i,
            i + 1,
            format!("unexpected control byte 0x{c:02X}: remove it (only comments may hold arbitrary bytes)"),
        ),
        0x80..=0xff => {
            let tail = &line[i..line.len().min(i + 4)];
            let ch = match std::str::from_utf8(tail) {
                Ok(s) => s.chars().next(),
                Err(e) if e.valid_up_to() > 0 => std::str::from_utf8(&tail[..e.valid_up_to()])
                    .ok()
                    .and_then(|s| s.chars().next()),
                Err(_) => None,
            };
            match ch {
                Some(ch) => err(
                    i,
                    i + ch.len_utf8(),
                    format!("unexpected character '{ch}': G-code words are ASCII; put other text inside a comment"),
                ),
                None => err(
                    i,
                    i + 1,
                    format!("invalid UTF-8 byte 0x{c:02X}: the file is not UTF-8 text here (only comments may hold arbitrary bytes)"),
                ),
            }
        }
        _ => err(
            i,
            i + 1,
            format!(
                "unexpected character '{}': a word is a letter followed by a number",
                c as char
            ),
        ),
    }
}

/// Reads the word whose letter is at `start`. Blanks may appear anywhere inside
/// the number (`X 1 0 . 5` is `X10.5`, as in LinuxCNC).
fn lex_word(line: &[u8], start: usize, scratch: &mut Vec<u8>, ctx: &Ctx) -> Result<Word, LexError> {
    let n = line.len();
    let letter = line[start].to_ascii_uppercase();
    let mut i = start + 1;
    while i < n && is_blank(line[i]) {
        i += 1;
    }
    if letter != b'O' && starts_value(line, i) {
        // `X#1`, `X[2 * #<r>]`, `X-#1`: LinuxCNC's real value.
        let (value, end) = expr::value_at(line, i, ctx)?;
        return checked_word(line, letter, value, start, end);
    }
    if letter == b'O' && i < n && line[i] == b'<' {
        // Named O-word: `o<name> sub`; report it as flow control.
        let close = line[i..].iter().position(|&b| b == b'>').map(|k| i + k + 1);
        let end = close.unwrap_or(n);
        return Err(flow_control(line, start, end));
    }
    let num_start = i;
    let mut end = i;
    let mut signed = false;
    let mut negative = false;
    if i < n && (line[i] == b'+' || line[i] == b'-') {
        signed = true;
        negative = line[i] == b'-';
        i += 1;
        end = i;
        while i < n && is_blank(line[i]) {
            i += 1;
        }
    }
    let mut digits = false;
    let mut dot = false;
    // The digits as one integer (wrapping, so only meaningful for at most 19 digits), how
    // many there are, and how many come after the point: value = mantissa / 10^frac.
    let mut mantissa: u64 = 0;
    let mut count = 0usize;
    let mut frac = 0usize;
    while i < n {
        let run = i;
        i = digit_run(line, i, &mut mantissa);
        if i > run {
            digits = true;
            count += i - run;
            if dot {
                frac += i - run;
            }
            end = i;
        }
        if i == n {
            break;
        }
        let b = line[i];
        if b == b'.' {
            if dot {
                return Err(malformed(line, start, i));
            }
            dot = true;
            i += 1;
            end = i;
        } else if is_blank(b) {
            i += 1;
        } else {
            break;
        }
    }
    // Exact in an f64: at most 2^53 (and at most 19 digits, so nothing wrapped).
    let exact = count <= 19 && mantissa <= 1 << 53;
    if !digits {
        if !signed && !dot {
            return Err(err(
                start,
                start + 1,
                format!(
                    "letter {} has no number: write a value after it (e.g. {}0)",
                    letter as char, letter as char
                ),
            ));
        }
        return Err(malformed(line, start, i));
    }
    if i < n && matches!(line[i], b'+' | b'-') {
        return Err(malformed(line, start, i));
    }
    let value = match exact_decimal(negative, mantissa, exact, frac) {
        Some(v) => v,
        None => {
            // Long mantissas and long fractions: std's correctly rounded parser.
            scratch.clear();
            scratch.extend(line[num_start..end].iter().filter(|&&b| !is_blank(b)));
            match std::str::from_utf8(scratch)
                .ok()
                .and_then(|t| t.parse().ok())
            {
                Some(v) => v,
                None => return Err(malformed(line, start, i)),
            }
        }
    };
    checked_word(line, letter, value, start, end)
}

/// Whether a parameter or expression starts at `line[i]`, possibly after signs.
fn starts_value(line: &[u8], mut i: usize) -> bool {
    while i < line.len() && (is_blank(line[i]) || line[i] == b'-' || line[i] == b'+') {
        i += 1;
    }
    i < line.len() && matches!(line[i], b'#' | b'[')
}

/// The word, unless its value is out of range.
fn checked_word(
    line: &[u8],
    letter: u8,
    value: f64,
    start: usize,
    end: usize,
) -> Result<Word, LexError> {
    if !value.is_finite() || value.abs() > MAX_ABS {
        return Err(err(
            start,
            end,
            format!(
                "number out of range in {}: magnitudes above 1e9 are not meaningful G-code values",
                compact(&line[start..end])
            ),
        ));
    }
    Ok(Word {
        letter,
        value,
        start,
        end,
    })
}

/// 10^0 ..= 10^22: every power of ten an f64 holds exactly.
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// The value of `±mantissa / 10^frac` when both are exact f64s, else None.
///
/// One IEEE division of two exact operands is correctly rounded, so this is the f64 nearest
/// the decimal, the same value `str::parse::<f64>` returns (Clinger's fast path); the
/// sign is applied after, which round-to-nearest-even keeps symmetric (`-0` is `-0.0`).
#[inline]
fn exact_decimal(negative: bool, mantissa: u64, exact: bool, frac: usize) -> Option<f64> {
    if !exact || frac >= POW10.len() {
        return None;
    }
    // Exact: `mantissa` is at most 2^53.
    let v = mantissa as f64 / POW10[frac];
    Some(if negative { -v } else { v })
}

/// A malformed number: report everything number-like from the letter on.
fn malformed(line: &[u8], start: usize, stop: usize) -> LexError {
    let mut end = stop;
    while end < line.len() && matches!(line[end], b'0'..=b'9' | b'.' | b'+' | b'-') {
        end += 1;
    }
    err(
        start,
        end,
        format!(
            "malformed number in {}: write one optional sign, digits and at most one decimal point (e.g. {}-1.5)",
            compact(&line[start..end]),
            line[start].to_ascii_uppercase() as char
        ),
    )
}

fn flow_control(line: &[u8], start: usize, end: usize) -> LexError {
    err(
        start,
        end,
        format!(
            "O-word flow control ({}) is not supported: cornerplan reads straight-line G-code; expand subroutines, loops and conditionals in the CAM post-processor",
            String::from_utf8_lossy(&line[start..end]).trim()
        ),
    )
}

/// An `O` program number must stand alone; `o100 sub`, `o100 if` ... are flow control.
fn check_o_word(line: &[u8], w: &Word, words: &[Word]) -> Result<(), LexError> {
    let n = line.len();
    let mut i = w.end;
    while i < n && is_blank(line[i]) {
        i += 1;
    }
    if i < n && line[i].is_ascii_alphabetic() {
        let mut j = i;
        while j < n && line[j].is_ascii_alphabetic() {
            j += 1;
        }
        // `O1 G1 X1` (single-letter words after O) is not flow control, just misplaced.
        if j - i > 1 {
            return Err(flow_control(line, w.start, j));
        }
    }
    if !words.is_empty() || (i < n && line[i] != b'(' && line[i] != b';') {
        return Err(err(
            w.start,
            w.end,
            "an O program number must be alone on its line: put the other words on the next line",
        ));
    }
    // Only comments may follow.
    while i < n {
        match line[i] {
            b if is_blank(b) => i += 1,
            b';' => break,
            b'(' => i = comment_end(line, i)?,
            _ => {
                return Err(err(
                    w.start,
                    w.end,
                    "an O program number must be alone on its line: put the other words on the next line",
                ))
            }
        }
    }
    Ok(())
}

/// Verifies a RepRap `*NN` checksum starting at `star`.
fn check_checksum(line: &[u8], star: usize) -> Result<(), LexError> {
    let n = line.len();
    let mut i = star + 1;
    let mut value: u32 = 0;
    let mut digits = 0;
    while i < n && line[i].is_ascii_digit() {
        value = value
            .saturating_mul(10)
            .saturating_add(u32::from(line[i] - b'0'));
        digits += 1;
        i += 1;
    }
    let expected = line[..star].iter().fold(0u8, |a, &b| a ^ b);
    if digits == 0 {
        return Err(err(
            star,
            i.max(star + 1),
            format!("checksum '*' without a number: the line's checksum is *{expected}; add it or remove the '*'"),
        ));
    }
    let mut j = i;
    while j < n && is_blank(line[j]) {
        j += 1;
    }
    if j < n && line[j] != b';' {
        return Err(err(
            star,
            i,
            "text after the checksum: a '*NN' checksum must end the line",
        ));
    }
    if value != u32::from(expected) {
        return Err(err(
            star,
            i,
            format!(
                "wrong checksum *{}: the XOR of the bytes before '*' is {expected}; the line was corrupted or the checksum must be *{expected}",
                String::from_utf8_lossy(&line[star + 1..i])
            ),
        ));
    }
    Ok(())
}

/// Longest word quoted whole in a message; a longer one (a megabyte of digits) is cut.
const MAX_QUOTED: usize = 40;

/// A word as written, blanks removed and letter upper-cased (for messages); a word
/// longer than 40 characters is cut to its first 32 and `...` with its length.
pub(crate) fn compact(text: &[u8]) -> String {
    let mut s = String::with_capacity(text.len().min(MAX_QUOTED + 24));
    let shown = text.iter().filter(|&&b| !is_blank(b)).count();
    for (k, &b) in text.iter().enumerate() {
        if is_blank(b) {
            continue;
        }
        if shown > MAX_QUOTED && s.len() >= 32 {
            s.push_str(&format!("... ({shown} characters)"));
            break;
        }
        if k == 0 {
            s.push(b.to_ascii_uppercase() as char);
        } else if b.is_ascii() {
            s.push(b as char);
        } else {
            s.push('?');
        }
    }
    s
}
