//! Splitting text into lines and lines into words (a letter and a number).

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
/// A line ends at `\n`, at `\r\n`, or at any run of `\r` optionally followed by
/// one `\n` (so `\r\r\n`, as PyCAM writes, is one line end, and a lone `\r`,
/// old-Mac style, is one too). `\n\n` is two line ends: an empty line between.
#[inline]
pub(crate) fn next_line(src: &[u8], pos: usize) -> (usize, usize) {
    let rest = &src[pos..];
    match rest.iter().position(|&b| b == b'\n' || b == b'\r') {
        None => (src.len(), src.len()),
        Some(i) => {
            let end = pos + i;
            let mut j = end;
            if src[j] == b'\r' {
                while j < src.len() && src[j] == b'\r' {
                    j += 1;
                }
                if j < src.len() && src[j] == b'\n' {
                    j += 1;
                }
            } else {
                j += 1;
            }
            (end, j)
        }
    }
}

/// Splits one line (without its line end) into words.
///
/// Handles `( )` and `;` comments, `%` lines, `/` block delete at the start of
/// the line, `O` program numbers, and a RepRap `*NN` checksum, which must come
/// after the words and is the XOR of every byte before the `*`.
pub(crate) fn lex_line(
    line: &[u8],
    words: &mut Vec<Word>,
    scratch: &mut Vec<u8>,
) -> Result<LineKind, LexError> {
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
            b'(' => match line[i + 1..].iter().position(|&b| b == b')') {
                Some(k) => i += k + 2,
                None => {
                    return Err(err(
                        i,
                        i + 1,
                        "unclosed comment: '(' has no ')' on this line; close it or use ';' for a comment to the end of the line",
                    ))
                }
            },
            b';' => break,
            b'*' => {
                check_checksum(line, i)?;
                break;
            }
            b'a'..=b'z' | b'A'..=b'Z' => {
                let w = lex_word(line, i, scratch)?;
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
        b'#' => err(
            i,
            i + 1,
            "parameters ('#') are not supported: cornerplan reads plain G-code; expand the program in the CAM post-processor",
        ),
        b'[' | b']' => err(
            i,
            i + 1,
            "expressions ('[ ]') are not supported: cornerplan reads plain G-code with literal numbers",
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
fn lex_word(line: &[u8], start: usize, scratch: &mut Vec<u8>) -> Result<Word, LexError> {
    let n = line.len();
    let letter = line[start].to_ascii_uppercase();
    let mut i = start + 1;
    while i < n && is_blank(line[i]) {
        i += 1;
    }
    if letter == b'O' && i < n && line[i] == b'<' {
        // Named O-word: `o<name> sub`; report it as flow control.
        let close = line[i..].iter().position(|&b| b == b'>').map(|k| i + k + 1);
        let end = close.unwrap_or(n);
        return Err(flow_control(line, start, end));
    }
    scratch.clear();
    let mut end = i;
    if i < n && (line[i] == b'+' || line[i] == b'-') {
        scratch.push(line[i]);
        i += 1;
        end = i;
        while i < n && is_blank(line[i]) {
            i += 1;
        }
    }
    let mut digits = false;
    let mut dot = false;
    while i < n {
        let b = line[i];
        if b.is_ascii_digit() {
            digits = true;
            scratch.push(b);
            i += 1;
            end = i;
        } else if b == b'.' {
            if dot {
                return Err(malformed(line, start, i));
            }
            dot = true;
            scratch.push(b);
            i += 1;
            end = i;
        } else if is_blank(b) {
            i += 1;
        } else {
            break;
        }
    }
    if !digits {
        if scratch.is_empty() && i < n && matches!(line[i], b'#' | b'[') {
            return Err(bad_char(line, i));
        }
        if scratch.is_empty() {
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
    let text = std::str::from_utf8(scratch).unwrap_or("");
    let value: f64 = match text.parse() {
        Ok(v) => v,
        Err(_) => return Err(malformed(line, start, i)),
    };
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
            b'(' => match line[i + 1..].iter().position(|&b| b == b')') {
                Some(k) => i += k + 2,
                None => {
                    return Err(err(
                        i,
                        i + 1,
                        "unclosed comment: '(' has no ')' on this line; close it or use ';' for a comment to the end of the line",
                    ))
                }
            },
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
