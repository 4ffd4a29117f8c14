//! The parser's error type and its `file:line:col` rendering with a caret.

use std::fmt;

/// A G-code input the parser refuses, located at the offending word.
///
/// Prints as `file:line:column: message`, then the source line (a window of
/// about 120 characters around the word when the line is long) and a caret
/// line under the word.
#[derive(Debug, Clone, thiserror::Error)]
pub struct ParseError {
    /// The file name as given to [`parse`](super::parse).
    pub file: String,
    /// 1-based source line; 0 when the error is not tied to a line (bad options).
    pub line: usize,
    /// 1-based column of the word's first character in its line, in characters (UTF-8
    /// scalar values; a byte that is not valid UTF-8 counts as one), as an editor shows it.
    pub column: usize,
    /// The offending word as written (e.g. `G41`, `x1.2.3`, `(`).
    pub word: String,
    /// What is wrong and how to fix it.
    pub message: String,
    /// The whole source line, made printable: a backslash is written `\\`,
    /// and every control byte (other than tab) and every byte that is not
    /// valid UTF-8 is written `\xNN`. Each escape stands for one source byte.
    pub source_line: String,
}

/// Makes raw line bytes printable, using the escapes documented on
/// [`ParseError::source_line`].
pub(crate) fn escape_line(bytes: &[u8]) -> String {
    let mut out = String::with_capacity(bytes.len() + 8);
    let mut rest = bytes;
    while !rest.is_empty() {
        let (valid, bad) = match std::str::from_utf8(rest) {
            Ok(s) => (s, 0),
            Err(e) => {
                let v = e.valid_up_to();
                // Safe split: `v` is the end of the valid prefix.
                let s = std::str::from_utf8(&rest[..v]).unwrap_or("");
                (s, e.error_len().unwrap_or(rest.len() - v))
            }
        };
        for c in valid.chars() {
            if c == '\\' {
                out.push_str("\\\\");
            } else if c.is_control() && c != '\t' {
                let mut buf = [0u8; 4];
                for b in c.encode_utf8(&mut buf).bytes() {
                    push_hex(&mut out, b);
                }
            } else {
                out.push(c);
            }
        }
        let consumed = valid.len();
        for &b in &rest[consumed..consumed + bad] {
            push_hex(&mut out, b);
        }
        rest = &rest[consumed + bad..];
    }
    out
}

/// The 1-based character column of byte offset `byte` of `line`: the UTF-8 scalar values
/// before it, each byte that is not valid UTF-8 counting as one (as [`escape_line`] shows
/// each such byte as one escape).
pub(crate) fn char_column(line: &[u8], byte: usize) -> usize {
    let mut rest = &line[..byte.min(line.len())];
    if rest.is_ascii() {
        return rest.len() + 1;
    }
    let mut count = 1;
    while !rest.is_empty() {
        match std::str::from_utf8(rest) {
            Ok(s) => {
                count += s.chars().count();
                break;
            }
            Err(e) => {
                let v = e.valid_up_to();
                count += std::str::from_utf8(&rest[..v]).map_or(0, |s| s.chars().count());
                let bad = e.error_len().unwrap_or(rest.len() - v);
                count += bad;
                rest = &rest[v + bad..];
            }
        }
    }
    count
}

fn push_hex(out: &mut String, b: u8) {
    const HEX: &[u8; 16] = b"0123456789ABCDEF";
    out.push('\\');
    out.push('x');
    out.push(HEX[usize::from(b >> 4)] as char);
    out.push(HEX[usize::from(b & 15)] as char);
}

/// One printable unit of an escaped line: its text and whether it starts a source
/// character (1) or continues one (0: the second byte of an escaped C1 control character).
struct Unit<'a> {
    text: &'a str,
    chars: usize,
}

fn units(escaped: &str) -> Vec<Unit<'_>> {
    let mut out = Vec::with_capacity(escaped.len());
    let bytes = escaped.as_bytes();
    let mut i = 0;
    while i < escaped.len() {
        if bytes[i] == b'\\' {
            if bytes.get(i + 1) == Some(&b'\\') {
                out.push(Unit {
                    text: "\\",
                    chars: 1,
                });
                i += 2;
                continue;
            }
            if bytes.get(i + 1) == Some(&b'x')
                && i + 4 <= escaped.len()
                && escaped.is_char_boundary(i + 4)
            {
                // U+0080..U+009F are escaped as \xC2 then \x80..\x9F: one character.
                let text = &escaped[i..i + 4];
                let continues = out.last().is_some_and(|u: &Unit| u.text == "\\xC2")
                    && matches!(&text[2..3], "8" | "9");
                out.push(Unit {
                    text,
                    chars: usize::from(!continues),
                });
                i += 4;
                continue;
            }
        }
        let c = escaped[i..].chars().next().unwrap_or(' ');
        let len = c.len_utf8();
        let text = if c == '\t' { " " } else { &escaped[i..i + len] };
        out.push(Unit { text, chars: 1 });
        i += len;
    }
    out
}

/// Display width budget of the shown source line.
const WINDOW: usize = 120;

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        render(self, f)
    }
}

fn render(e: &ParseError, f: &mut fmt::Formatter<'_>) -> fmt::Result {
    let ParseError {
        file,
        line,
        column,
        word,
        message,
        source_line,
    } = e;
    if *line == 0 {
        return write!(f, "{file}: {message}");
    }
    writeln!(f, "{file}:{line}:{column}: {message}")?;
    let units = units(source_line);
    // Find the unit that starts the word's first source character.
    let target = column.saturating_sub(1);
    let mut caret_unit = units.len();
    let mut seen = 0;
    for (k, u) in units.iter().enumerate() {
        if u.chars == 0 {
            continue;
        }
        if seen == target {
            caret_unit = k;
            break;
        }
        seen += 1;
    }
    let (first, last) = if units.len() <= WINDOW {
        (0, units.len())
    } else {
        let first = caret_unit.saturating_sub(WINDOW / 3);
        let last = (first + WINDOW).min(units.len());
        (last.saturating_sub(WINDOW).min(first), last)
    };
    let mut shown = String::new();
    let mut caret_col = 0;
    if first > 0 {
        shown.push_str("...");
    }
    for (k, u) in units.iter().enumerate().take(last).skip(first) {
        if k == caret_unit {
            caret_col = shown.chars().count();
        }
        shown.push_str(u.text);
    }
    if caret_unit >= last {
        caret_col = shown.chars().count();
    }
    if last < units.len() {
        shown.push_str("...");
    }
    let width = word.chars().count().clamp(1, WINDOW);
    writeln!(f, "{shown}")?;
    write!(f, "{}{}", " ".repeat(caret_col), "^".repeat(width))
}
