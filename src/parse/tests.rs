//! Tests for the G-code parser. Expected numbers come from closed forms
//! written out in each test (circle geometry, unit factors), not from the parser.

use super::*;
use std::f64::consts::PI;

fn opts() -> ParseOptions {
    ParseOptions::default()
}

fn ok(src: &str) -> Program {
    match parse(src.as_bytes(), "t.ngc", &opts()) {
        Ok(p) => p,
        Err(e) => panic!("unexpected error:\n{e}"),
    }
}

fn fail(src: &str) -> ParseError {
    match parse(src.as_bytes(), "t.ngc", &opts()) {
        Ok(p) => panic!("expected an error, got {:?}", p.commands),
        Err(e) => e,
    }
}

/// (end, rapid, feed, line) of every move.
fn moves(p: &Program) -> Vec<([f64; 3], bool, f64, usize)> {
    p.commands
        .iter()
        .filter_map(|c| match *c {
            Command::Move {
                end_mm,
                rapid,
                feed_mm_s,
                line,
            } => Some((end_mm, rapid, feed_mm_s, line)),
            _ => None,
        })
        .collect()
}

fn ends(p: &Program) -> Vec<[f64; 3]> {
    moves(p).into_iter().map(|m| m.0).collect()
}

fn close(a: f64, b: f64, eps: f64) -> bool {
    (a - b).abs() <= eps
}

fn assert_pt(p: [f64; 3], q: [f64; 3], eps: f64) {
    assert!(
        (0..3).all(|i| close(p[i], q[i], eps)),
        "{p:?} != {q:?} (eps {eps})"
    );
}

// ---------------------------------------------------------------- words

#[test]
fn words_without_spaces() {
    let p = ok("G1X10Y5F60");
    // F60 mm/min = 1 mm/s.
    assert_eq!(moves(&p), vec![([10.0, 5.0, 0.0], false, 1.0, 1)]);
}

#[test]
fn lowercase_and_spaces_inside_words() {
    let p = ok("g1 x10 y5 f60\nG 1 X 1 0 . 5 Y 2");
    assert_eq!(ends(&p), vec![[10.0, 5.0, 0.0], [10.5, 2.0, 0.0]]);
}

#[test]
fn number_forms() {
    let p = ok("G0 X.5 Y5. Z-0.5\nG0 X+3");
    assert_eq!(ends(&p), vec![[0.5, 5.0, -0.5], [3.0, 5.0, -0.5]]);
}

#[test]
fn rapid_has_infinite_feed() {
    let p = ok("G0 X1");
    assert_eq!(moves(&p), vec![([1.0, 0.0, 0.0], true, f64::INFINITY, 1)]);
}

#[test]
fn modal_axis_only_lines_and_feed_alone() {
    let p = ok("F120\nG1 X1\nY2\nG0 Z3\nX4");
    let m = moves(&p);
    assert_eq!(m.len(), 4);
    assert_eq!(m[1], ([1.0, 2.0, 0.0], false, 2.0, 3));
    assert_eq!(m[3], ([4.0, 2.0, 3.0], true, f64::INFINITY, 5));
}

#[test]
fn start_position_is_used() {
    let o = ParseOptions {
        start_mm: [1.0, 2.0, 3.0],
        ..ParseOptions::default()
    };
    let p = parse(b"G91 G0 X1", "t", &o).unwrap();
    assert_eq!(ends(&p), vec![[2.0, 2.0, 3.0]]);
}

#[test]
fn g91_accumulates() {
    let p = ok("G91 G1 X1 F60\nX1\nX1 Y-2\nG90 X0");
    assert_eq!(
        ends(&p),
        vec![
            [1.0, 0.0, 0.0],
            [2.0, 0.0, 0.0],
            [3.0, -2.0, 0.0],
            [0.0, -2.0, 0.0]
        ]
    );
}

#[test]
fn g20_converts_coordinates_and_feed() {
    let p = ok("G20 G1 X1 Y-0.5 F600");
    let m = moves(&p);
    assert_eq!(m.len(), 1);
    assert_pt(m[0].0, [25.4, -12.7, 0.0], 1e-12);
    // 600 in/min = 600*25.4/60 mm/s = 254 mm/s.
    assert!(close(m[0].2, 600.0 * 25.4 / 60.0, 1e-9));
    let p = ok("G20\nG91 G0 X1\nG21 X1");
    assert_pt(ends(&p)[1], [26.4, 0.0, 0.0], 1e-12);
}

#[test]
fn zero_length_moves_are_dropped() {
    let p = ok("G0 X0 Y0\nG1 X1 F60\nX1\nG0 X1 Y0");
    assert_eq!(ends(&p), vec![[1.0, 0.0, 0.0]]);
}

#[test]
fn comments_and_ignored_words() {
    let src = "%\nO32123 (NC Viewer)\n(MSG, hello)\nN10 G17 G21 G40 G49 G54 G80 G90 G94 ; prologue\n\
               G0 G43 H1 Z5 (tool) M3 S1000 T1 M6 M8\nM62 P1\nG1 X1 F60 (x ( nested? )\n/G0 X99\nM9 M5\n%";
    let p = ok(src);
    assert_eq!(ends(&p), vec![[0.0, 0.0, 5.0], [1.0, 0.0, 5.0]]);
    assert_eq!(p.lines, 10);
}

#[test]
fn comments_may_hold_any_bytes() {
    let p = parse(
        b"G0 X1 (\xff\xfe caf\xc3\xa9) ; \x80\x00\nG0 X2",
        "t",
        &opts(),
    )
    .unwrap();
    assert_eq!(ends(&p).len(), 2);
}

#[test]
fn percent_delimiters() {
    // Opening % on the first non-blank line: the next % ends the program.
    let p = ok("\n  %\nG0 X1\n%\nG0 X2 $$$\n");
    assert_eq!(ends(&p), vec![[1.0, 0.0, 0.0]]);
    assert_eq!(p.lines, 4);
    // A % that does not open the file is just ignored.
    let p = ok("G0 X1\n%\nG0 X2\n%\nG0 X3");
    assert_eq!(ends(&p).len(), 3);
}

#[test]
fn byte_order_mark_is_skipped() {
    let p = parse(b"\xEF\xBB\xBFG0 X1", "t", &opts()).unwrap();
    assert_eq!(ends(&p), vec![[1.0, 0.0, 0.0]]);
    let e = parse(b"\xEF\xBB\xBFG0 X1 Q1", "t", &opts()).unwrap_err();
    assert_eq!(e.column, 7);
}

#[test]
fn exponent_is_a_separate_word() {
    let e = fail("G0 X1e3");
    assert_eq!((e.line, e.column), (1, 6));
    assert!(e.message.contains("E3"), "{}", e.message);
}

// ---------------------------------------------------------------- lines

#[test]
fn line_endings_count_like_an_editor() {
    // \n, \r\n and a lone \r each end one line; PyCAM's \r\r\n is a \r then a \r\n, two
    // line ends, as an editor shows it (a blank line between).
    for (src, lines, at) in [
        ("G0 X1\r\r\nG0 X2\r\r\nG0 X3", 5, [1, 3, 5]),
        ("G0 X1\r\nG0 X2\r\nG0 X3\r\n", 3, [1, 2, 3]),
        ("G0 X1\rG0 X2\rG0 X3", 3, [1, 2, 3]),
        ("G0 X1\r\rG0 X2\r\rG0 X3\r", 5, [1, 3, 5]),
        ("G0 X1\n\nG0 X2\n\nG0 X3\n", 5, [1, 3, 5]),
        ("G0 X1\n\rG0 X2\r\n\nG0 X3", 5, [1, 3, 5]),
    ] {
        let p = ok(src);
        assert_eq!(p.lines, lines, "{src:?}");
        let l: Vec<usize> = moves(&p).iter().map(|m| m.3).collect();
        assert_eq!(l, at, "{src:?}");
    }
    // Issue 14's case: an error on the fifth line of a CR-only file is on line 5.
    let e = fail("G0 X1\r\rG0 X2\r\rG0 Y\rG0 X3\r");
    assert_eq!((e.line, e.column), (5, 4));
    let e = fail("G0 X1\r\r\n\r\r\nG0 Y\r\r\n");
    assert_eq!((e.line, e.column), (5, 4));
}

/// A CR-only file streamed through a small buffer is cut line by line: the reader never
/// gathers more than a buffer's worth of text (its `carry` stays within a line and a
/// buffer), and gives the same commands, line numbers and line count as `parse`. With
/// CRLF cut between the CR and the LF by the buffer's end, the line is still one line.
#[test]
fn cr_only_files_stream_in_bounded_memory() {
    let mut src = String::new();
    for i in 0..20_000 {
        src.push_str(&format!("G1 X{} Y{} F600\r", i % 97, i % 13));
        if i % 1000 == 0 {
            src.push_str("(a blank line follows)\r\r");
        }
    }
    for text in [src.clone(), src.replace('\r', "\r\n")] {
        let whole = ok(&text);
        let o = opts();
        for cap in [64usize, 4096, 4097] {
            let mut r = Reader::new(
                std::io::BufReader::with_capacity(cap, text.as_bytes()),
                "p",
                &o,
            )
            .unwrap();
            let mut out = Vec::new();
            let mut most = 0;
            loop {
                let need = out.len() + 64;
                if !r.read_into(&mut out, need).unwrap() {
                    break;
                }
                most = most.max(r.carry.capacity());
            }
            most = most.max(r.carry.capacity());
            assert_eq!(out, whole.commands, "cap {cap}");
            assert_eq!(r.lines(), whole.lines);
            // 256 reserved at the start; a cut line is at most a buffer plus a line.
            assert!(most <= 256.max(2 * cap), "cap {cap}: carry grew to {most}");
        }
    }
}

#[test]
fn columns_count_characters() {
    // "(ü€😀)" is 5 characters and 11 bytes: the Y is character 10 (byte 16).
    let e = fail("(\u{fc}\u{20ac}\u{1f600}) G0 Y");
    assert_eq!((e.line, e.column), (1, 10));
    let shown = e.to_string();
    let lines: Vec<&str> = shown.lines().collect();
    // The caret stands under the Y, counted in characters.
    assert_eq!(
        lines[2].chars().position(|c| c == '^'),
        lines[1].chars().position(|c| c == 'Y')
    );
    // A byte that is not UTF-8 counts as one, shown as one escape.
    let e = fail("(\u{ff}) G0 Y\n");
    assert_eq!(e.column, 8);
    let e = parse(b"(\xff) G0 Y", "p", &opts()).unwrap_err();
    assert_eq!(e.column, 8);
    let shown = e.to_string();
    let lines: Vec<&str> = shown.lines().collect();
    assert_eq!(lines[1], "(\\xFF) G0 Y");
    assert_eq!(lines[2].find('^'), Some(10));
    // A C1 control character (two bytes) is one column, though shown as two escapes.
    let e = fail("(\u{85}) G0 Y");
    assert_eq!(e.column, 8);
    let shown = e.to_string();
    let lines: Vec<&str> = shown.lines().collect();
    assert_eq!(lines[1], "(\\xC2\\x85) G0 Y");
    assert_eq!(lines[2].find('^'), Some(14));
    // Warnings count characters too.
    let o = ParseOptions {
        ignore_extra_axes: true,
        ..ParseOptions::default()
    };
    let p = parse("(\u{e9}t\u{e9}) G0 X1 A2".as_bytes(), "p", &o).unwrap();
    assert_eq!((p.warnings[0].line, p.warnings[0].column), (1, 13));
}

#[test]
fn long_line_is_fine() {
    let mut src = String::from("G0 X1 (");
    src.push_str(&"a".repeat(2_000_000));
    src.push_str(")\nG0 X2");
    let p = ok(&src);
    assert_eq!(ends(&p), vec![[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]);
}

// ---------------------------------------------------------------- errors

#[test]
fn error_line_and_column() {
    let e = fail("G0 X1\n  G41 X2\n");
    assert_eq!((e.line, e.column, e.word.as_str()), (2, 3, "G41"));
    assert!(e.message.contains("cutter radius compensation"));
    assert!(e.message.contains("G40"));
    let shown = e.to_string();
    assert_eq!(shown, format!("t.ngc:2:3: {}\n  G41 X2\n  ^^^", e.message));
}

#[test]
fn display_of_a_long_line_is_a_window() {
    let src = format!("G0 {}X1 Q5", "N1 ".repeat(1000));
    let e = fail(&src);
    assert_eq!(e.column, 3 + 3000 + 4);
    let shown = e.to_string();
    let lines: Vec<&str> = shown.lines().collect();
    assert_eq!(lines.len(), 3);
    assert!(lines[1].chars().count() <= 130, "{}", lines[1]);
    let caret = lines[2].find('^').unwrap();
    assert_eq!(&lines[1][caret..caret + 2], "Q5");
}

#[test]
fn display_escapes_unprintable_bytes() {
    let e = parse(b"G0 \x01X1", "t", &opts()).unwrap_err();
    assert_eq!(e.column, 4);
    assert_eq!(e.source_line, "G0 \\x01X1");
    let shown = e.to_string();
    let lines: Vec<&str> = shown.lines().collect();
    assert_eq!(lines[2], "   ^^^^");
    assert_eq!(&lines[1][3..7], "\\x01");
}

#[test]
fn non_utf8_outside_comment() {
    let e = parse(b"G0 X1\nG0 \xc3X1", "t", &opts()).unwrap_err();
    assert_eq!((e.line, e.column), (2, 4));
    assert!(e.message.contains("UTF-8"), "{}", e.message);
    let e = parse("G0 é".as_bytes(), "t", &opts()).unwrap_err();
    assert!(e.message.contains("'é'"), "{}", e.message);
}

#[test]
fn malformed_words() {
    for (src, col, what) in [
        ("G1 X", 4, "has no number"),
        ("G1 X1.2.3 F60", 4, "malformed number"),
        ("G1 X--1 F60", 4, "malformed number"),
        ("G1 X- F60", 4, "malformed number"),
        ("G1 X1-2 F60", 4, "malformed number"),
        ("G0 Xnan", 4, "has no number"),
        ("G1 X1 (open", 7, "unclosed comment"),
        ("G1 X1 )", 7, "without an opening"),
        ("G1 X[1+2", 5, "unclosed expression"),
        ("G1 X#<r> F1", 5, "not defined"),
        ("G0 X1 X2", 7, "repeated"),
        ("G0 X1 % ", 7, "delimiter"),
    ] {
        let e = fail(src);
        assert_eq!((e.line, e.column), (1, col), "{src}: {e}");
        assert!(e.message.contains(what), "{src}: {}", e.message);
    }
}

#[test]
fn absurd_numbers() {
    let big = format!("G0 X1{}", "0".repeat(308)); // 1e308 > 1e9
    assert!(fail(&big).message.contains("out of range"));
    let inf = format!("G0 X1{}", "0".repeat(309)); // parses to infinity
    assert!(fail(&inf).message.contains("out of range"));
    assert!(fail("G0 X1000000001").message.contains("out of range"));
    // Accumulating G91 moves past 1e9 mm.
    let e = fail("G91 G0 X900000000\nX900000000");
    assert_eq!(e.line, 2);
}

#[test]
fn repeated_letter_names_the_second() {
    let e = fail("G0 X1 X2");
    assert_eq!((e.column, e.word.as_str()), (7, "X2"));
    assert!(e.message.contains("X2 after X1"), "{}", e.message);
}

#[test]
fn modal_group_conflicts() {
    for (src, col, word) in [
        ("G0 G1 X1 F60", 4, "G1"),
        ("G90 G91", 5, "G91"),
        ("G17 G18", 5, "G18"),
        ("G20 G21", 5, "G21"),
        ("G61 G64", 5, "G64"),
        ("G54 G55", 5, "G55"),
        ("M3 M5", 4, "M5"),
        ("M7 M9", 4, "M9"),
        ("M0 M30", 4, "M30"),
    ] {
        let e = fail(src);
        assert_eq!((e.column, e.word.as_str()), (col, word), "{src}");
        assert!(e.message.contains("modal group"), "{}", e.message);
    }
    // Different groups are fine.
    ok("G0 G17 G90 G21 G40 G49 G54 G64 G94 X1 M3 M8 M6");
}

#[test]
fn g80_with_motion_warns_and_g80_alone_cancels() {
    let p = ok("G00 G80 X1");
    assert_eq!(ends(&p), vec![[1.0, 0.0, 0.0]]);
    assert_eq!(p.warnings.len(), 1);
    let e = fail("G0 X1\nG80\nX2");
    assert_eq!((e.line, e.column), (3, 1));
    assert!(e.message.contains("G80"));
}

#[test]
fn axis_words_need_a_motion_mode() {
    let e = fail("X1 Y2");
    assert_eq!((e.line, e.column, e.word.as_str()), (1, 1, "X1"));
    assert!(e.message.contains("G0 or G1"));
}

#[test]
fn feed_is_required() {
    let e = fail("G0 X1\nG1 X2");
    assert_eq!((e.line, e.column, e.word.as_str()), (2, 1, "G1"));
    assert!(e.message.contains("without a feed rate"));
    let e = fail("G1 F0\nX2");
    assert_eq!((e.line, e.column, e.word.as_str()), (2, 1, "X2"));
    assert!(e.message.contains("F0"));
    assert!(fail("G1 X1 F-5").message.contains("negative feed"));
}

#[test]
fn unsupported_codes_name_the_fix() {
    for (src, word, what) in [
        ("G33 Z-1 K1", "G33", "spindle"),
        ("G76 P1 Z-1", "G76", "threading"),
        ("G84 X1 Z-1 R1", "G84", "tapping"),
        ("G7", "G7", "lathe"),
        ("G8", "G8", "lathe"),
        ("G96 S100", "G96", "G97"),
        ("G38.2 Z-1 F10", "G38.2", "probing"),
        ("G5.2 X1", "G5.2", "NURBS"),
        ("G71", "G71", "metric"),
        ("G42 D1", "G42", "G40"),
        ("G41 G1 X1 F10", "G41", "D0"),
        ("G10 L2 P1 R45", "R45", "rotation"),
        ("G10 L11 P1 Z1", "L11", "L11"),
        ("G53 G2 X1 I1", "G53", "G0 or G1"),
        ("G91 G53 G0 X1", "G53", "G90"),
        ("G28 G1 X1 F10", "G1", "separate lines"),
        ("G92", "G92", "axis words"),
        ("G93 G1 X1 F0", "G1", "inverse-time"),
        ("G95 G1 X1 F0.1", "G1", "spindle speed"),
        ("G81 X1 Z-1 F10", "G81", "without R"),
        ("G81 X1 R1 F10", "G81", "without Z"),
        ("G83 X1 Z-1 R1 F10", "G83", "without Q"),
        ("G82 X1 Z-1 R1 F10", "G82", "without P"),
        ("G81 X1 Z1 R-1 F10", "G81", "at or below R"),
        ("G86 X1 Z-1 R1 P1 F10", "G86", "M3"),
        ("G5 X1 Y1 P1 Q1 F10", "G5", "I and J"),
        ("G5 X1 Y1 Z1 I1 J1 P1 Q1 F10", "Z1", "XY plane"),
        ("M72", "M72", "M70"),
        ("G12", "G12", "cornerplan reads"),
        ("G1.5", "G1.5", "cornerplan reads"),
        ("M98 P100", "M98", "subprogram"),
        ("M99", "M99", "subprogram"),
        ("G1 X1 A5 F60", "A5", "(cornerplan --ignore-extra-axes)"),
        ("G1 X1 E5 F60", "E5", "(cornerplan --extra-axes carry)"),
        ("G0 X1 I1", "I1", "G2 or G3"),
        ("G0 X1 P1", "P1", "G4"),
        ("G0 L1", "L1", "G10"),
        ("o100 endsub", "o100 endsub", "outside a subroutine"),
        ("o<probe> frob", "o<probe> frob", "unknown O-word keyword"),
        ("G43 H1.5", "H1.5", "whole number"),
        ("O1 G0 X1", "O1", "alone"),
        ("M62", "M62", "without P"),
    ] {
        let e = fail(src);
        assert_eq!(e.word, word, "{src}: {e}");
        assert!(e.message.contains(what), "{src}: {}", e.message);
    }
}

/// H and D registers do nothing without G43 / G41–G42: accepted and ignored.
#[test]
fn h_and_d_words_are_ignored() {
    let p = parse(
        b"G0 X1 H1\nG1 X2 D1 F60\nG43 H2 G1 X3",
        "t",
        &ParseOptions::default(),
    )
    .unwrap();
    assert_eq!(
        ends(&p),
        vec![[1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [3.0, 0.0, 0.0]]
    );
    // G43 H2 reads tool 2's length, which nothing gave: zero, said once.
    assert_eq!(p.warnings.len(), 1, "{:?}", p.warnings);
    assert!(p.warnings[0].message.contains("tool 2"));
}

#[test]
fn extra_axes_can_be_ignored() {
    let o = ParseOptions {
        ignore_extra_axes: true,
        ..ParseOptions::default()
    };
    let p = parse(b"G92 E0\nG1 X1 E2 F60\nG1 E-1\nG1 X2 A3 E4", "t", &o).unwrap();
    assert_eq!(ends(&p), vec![[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]);
    // One warning per letter.
    assert_eq!(p.warnings.len(), 2);
    assert_eq!((p.warnings[0].line, p.warnings[0].column), (1, 5));
    // G92 with a real axis sets the offset of that axis (the E word dropped).
    let p = parse(b"G0 X5\nG92 X0 E0\nG0 X1", "t", &o).unwrap();
    assert_eq!(ends(&p), vec![[5.0, 0.0, 0.0], [6.0, 0.0, 0.0]]);
}

// ---------------------------------------------------------------- dwell, stop, path control

#[test]
fn dwell() {
    let p = ok("G4 P0.5\nG04 P2");
    assert_eq!(
        p.commands,
        vec![
            Command::Dwell {
                seconds: 0.5,
                line: 1
            },
            Command::Dwell {
                seconds: 2.0,
                line: 2
            }
        ]
    );
    assert!(fail("G4").message.contains("without P"));
    assert!(fail("G4 P-1").message.contains("negative dwell"));
}

#[test]
fn stops_and_program_end() {
    let p = ok("M0\nM1\nM60\nG0 X1 M2\nthis is not G-code $$$\n");
    assert_eq!(
        p.commands,
        vec![
            Command::Stop {
                kind: StopKind::M0,
                line: 1
            },
            Command::Stop {
                kind: StopKind::M1,
                line: 2
            },
            Command::Stop {
                kind: StopKind::M0,
                line: 3
            },
            Command::Move {
                end_mm: [1.0, 0.0, 0.0],
                rapid: true,
                feed_mm_s: f64::INFINITY,
                line: 4
            },
            Command::Stop {
                kind: StopKind::M2,
                line: 4
            },
        ]
    );
    assert_eq!(p.lines, 4);
    let p = parse(b"M30\n\x00\xff", "t", &opts()).unwrap();
    assert_eq!(p.commands.len(), 1);
}

#[test]
fn exact_stop_and_blending() {
    let p = ok("G61\nG61.1\nG64\nG64 P0.01 q00.01\nG20 G64p.001q.005");
    let got: Vec<(bool, Option<f64>)> = p
        .commands
        .iter()
        .map(|c| match c {
            Command::ExactStop {
                on, tolerance_mm, ..
            } => (*on, *tolerance_mm),
            _ => panic!("{c:?}"),
        })
        .collect();
    assert_eq!(
        got[..4],
        [
            (true, None),
            (true, None),
            (false, None),
            (false, Some(0.01))
        ]
    );
    assert!(!got[4].0);
    // 0.001 in = 0.0254 mm.
    assert!(close(got[4].1.unwrap(), 0.0254, 1e-15));
}

// ---------------------------------------------------------------- checksums

#[test]
fn checksum_good_and_bad() {
    let p = ok("G0 X1*62\nG0 X2*61 ; comment");
    assert_eq!(ends(&p), vec![[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]);
    let e = fail("G0 X1\nG0 X2*50");
    assert_eq!((e.line, e.column), (2, 6));
    assert!(e.message.contains("must be *61"), "{}", e.message);
    assert!(fail("G0 X1*").message.contains("*62"));
    assert!(fail("G0 X1*62 G1").message.contains("must end the line"));
}

// ---------------------------------------------------------------- arcs

/// Expected chord count from the sagitta bound: n = ceil(sweep / (2 acos(1 - tol/r))).
fn chord_count(sweep: f64, r: f64, tol: f64) -> usize {
    let n = (sweep / (2.0 * (1.0 - tol / r).clamp(-1.0, 1.0).acos())).ceil();
    // A tolerance at or above the radius: chords of at most 90° (arc.rs).
    let n = if tol >= r {
        n.max((sweep / std::f64::consts::FRAC_PI_2 - 1e-9).ceil())
    } else {
        n
    };
    (n as usize).max(1)
}

fn check_on_circle(pts: &[[f64; 3]], c: (f64, f64), r: f64, axes: (usize, usize)) {
    for p in pts {
        let d = (p[axes.0] - c.0).hypot(p[axes.1] - c.1);
        assert!(close(d, r, 1e-9), "{p:?} is {d} from the centre, not {r}");
    }
}

fn max_sagitta(start: [f64; 3], pts: &[[f64; 3]], c: (f64, f64), r: f64) -> f64 {
    let mut prev = start;
    let mut worst: f64 = 0.0;
    for p in pts {
        let mid = ((prev[0] + p[0]) / 2.0, (prev[1] + p[1]) / 2.0);
        worst = worst.max(r - (mid.0 - c.0).hypot(mid.1 - c.1));
        prev = *p;
    }
    worst
}

#[test]
fn quarter_circle_centre_form() {
    let p = ok("G1 X10 F60\nG3 X0 Y10 I-10 J0");
    let pts: Vec<[f64; 3]> = ends(&p)[1..].to_vec();
    let tol = 0.001;
    assert_eq!(pts.len(), chord_count(PI / 2.0, 10.0, tol));
    check_on_circle(&pts, (0.0, 0.0), 10.0, (0, 1));
    assert!(max_sagitta([10.0, 0.0, 0.0], &pts, (0.0, 0.0), 10.0) <= tol + 1e-12);
    assert_eq!(*pts.last().unwrap(), [0.0, 10.0, 0.0]);
    // Counter-clockwise: every point in the first quadrant, angle increasing.
    let mut last = 0.0;
    for q in &pts {
        let a = q[1].atan2(q[0]);
        assert!(a > last && q[0] >= -1e-12);
        last = a;
    }
    assert!(moves(&p)[1..].iter().all(|m| m.3 == 2 && m.2 == 1.0));
}

#[test]
fn coarser_tolerance_means_fewer_chords() {
    let o = ParseOptions {
        arc_tolerance_mm: 0.1,
        ..ParseOptions::default()
    };
    let p = parse(b"G1 X10 F60\nG2 X0 Y-10 I-10", "t", &o).unwrap();
    let pts = ends(&p)[1..].to_vec();
    assert_eq!(pts.len(), chord_count(PI / 2.0, 10.0, 0.1));
    // Clockwise from (10,0) to (0,-10): fourth quadrant.
    assert!(pts.iter().all(|q| q[0] >= -1e-12 && q[1] <= 1e-12));
    assert!(max_sagitta([10.0, 0.0, 0.0], &pts, (0.0, 0.0), 10.0) <= 0.1 + 1e-12);
}

#[test]
fn r_form_short_and_long_way() {
    // Chord (0,0)-(10,0), R 10: centre 5, ±sqrt(100-25) = ±8.660; sweep 2 asin(0.5) = 60 deg short, 300 long.
    let h = 75f64.sqrt();
    let p = ok("G2 X10 Y0 R10 F60");
    let pts = ends(&p);
    assert_eq!(pts.len(), chord_count(PI / 3.0, 10.0, 0.001));
    check_on_circle(&pts, (5.0, -h), 10.0, (0, 1));
    let top = pts.iter().map(|q| q[1]).fold(f64::MIN, f64::max);
    assert!(close(top, 10.0 - h, 1.1e-3), "{top}");
    let p = ok("G2 X10 Y0 R-10 F60");
    let pts = ends(&p);
    assert_eq!(pts.len(), chord_count(5.0 * PI / 3.0, 10.0, 0.001));
    check_on_circle(&pts, (5.0, h), 10.0, (0, 1));
    // Clockwise from -120 deg round to -60 deg the long way passes the top (90 deg), not the bottom.
    let top = pts.iter().map(|q| q[1]).fold(f64::MIN, f64::max);
    assert!(close(top, h + 10.0, 1.1e-3), "{top}");
    assert!(pts.iter().all(|q| q[1] >= -1e-9));
    // G3 short way bulges the other side.
    let pts = ends(&ok("G3 X10 Y0 R10 F60"));
    check_on_circle(&pts, (5.0, h), 10.0, (0, 1));
}

#[test]
fn r_form_errors() {
    let e = fail("G2 X10 Y0 R4 F60");
    assert!(e.message.contains("too small"), "{}", e.message);
    // A semicircle written with rounding (chord 0.001 longer than the diameter) is fine.
    let pts = ends(&ok("G2 X10.001 Y0 R5 F60"));
    assert_eq!(*pts.last().unwrap(), [10.001, 0.0, 0.0]);
    assert!(fail("G2 X0 Y0 R5 F60").message.contains("full circle"));
    assert!(fail("G2 X1 R1 I1 F60").message.contains("both R"));
}

#[test]
fn full_circle() {
    let p = ok("G1 X10 F60\nG2 X10 Y0 I-10");
    let pts = ends(&p)[1..].to_vec();
    assert_eq!(pts.len(), chord_count(2.0 * PI, 10.0, 0.001));
    check_on_circle(&pts, (0.0, 0.0), 10.0, (0, 1));
    let minx = pts.iter().map(|q| q[0]).fold(f64::MAX, f64::min);
    assert!(close(minx, -10.0, 1.1e-3));
    assert_eq!(*pts.last().unwrap(), [10.0, 0.0, 0.0]);
    // Two turns with P2.
    let p = ok("G1 X10 F60\nG2 X10 Y0 I-10 P2");
    assert_eq!(ends(&p).len() - 1, chord_count(4.0 * PI, 10.0, 0.001));
}

#[test]
fn helix_z_is_linear_in_angle() {
    let p = ok("G1 X10 F60\nG3 X-10 Y0 Z5 I-10");
    let pts = ends(&p)[1..].to_vec();
    check_on_circle(&pts, (0.0, 0.0), 10.0, (0, 1));
    for q in &pts {
        let a = q[1].atan2(q[0]).rem_euclid(2.0 * PI);
        let a = if a > 1.5 * PI { 0.0 } else { a };
        assert!(close(q[2], 5.0 * a / PI, 1e-9), "{q:?}");
    }
    assert_eq!(*pts.last().unwrap(), [-10.0, 0.0, 5.0]);
}

#[test]
fn g18_and_g19_planes() {
    // G18 (ZX, viewed from +Y: Z right, X up): G2 from X10 to Z10 is a clockwise quarter.
    let p = ok("G1 X10 F60\nG18 G2 X0 Z10 I-10 K0");
    let pts = ends(&p)[1..].to_vec();
    assert_eq!(pts.len(), chord_count(PI / 2.0, 10.0, 0.001));
    check_on_circle(&pts, (0.0, 0.0), 10.0, (2, 0));
    assert!(pts
        .iter()
        .all(|q| q[0] >= -1e-12 && q[2] >= -1e-12 && q[1] == 0.0));
    // ... and G3 the other way, three quarters through X = -10.
    let pts = ends(&ok("G1 X10 F60\nG18 G3 X0 Z10 I-10"));
    let minx = pts.iter().map(|q| q[0]).fold(f64::MAX, f64::min);
    assert!(close(minx, -10.0, 1.1e-3));
    // G19 (YZ, viewed from +X: Y right, Z up): G3 from Y10 to Z10 is a counter-clockwise quarter.
    let p = ok("G1 Y10 F60\nG19 G3 Y0 Z10 J-10 K0");
    let pts = ends(&p)[1..].to_vec();
    assert_eq!(pts.len(), chord_count(PI / 2.0, 10.0, 0.001));
    check_on_circle(&pts, (0.0, 0.0), 10.0, (1, 2));
    assert!(pts
        .iter()
        .all(|q| q[1] >= -1e-12 && q[2] >= -1e-12 && q[0] == 0.0));
    // Off-plane centre words are errors.
    assert!(fail("G1 X10 F60\nG3 X0 Y10 I-10 K1")
        .message
        .contains("K word"));
    assert!(fail("G1 X10 F60\nG18 G3 X0 Z10 J1")
        .message
        .contains("J word"));
}

#[test]
fn absolute_arc_centres_and_inch_arcs() {
    let p = ok("G90.1 G1 X20 Y10 F60\nG3 X10 Y20 I10 J10");
    check_on_circle(&ends(&p)[1..], (10.0, 10.0), 10.0, (0, 1));
    let p = ok("G20 G1 X1 F60\nG3 X0 Y1 I-1");
    check_on_circle(&ends(&p)[1..], (0.0, 0.0), 25.4, (0, 1));
}

#[test]
fn radius_mismatch() {
    // End radius 10.5 vs start radius 10: differs by 0.5 > max(0.005, 0.01).
    let e = fail("G1 X10 F60\nG3 X0 Y10.5 I-10");
    assert_eq!((e.line, e.column, e.word.as_str()), (2, 1, "G3"));
    assert!(
        e.message.contains("radius differ by 0.5000 mm"),
        "{}",
        e.message
    );
    // 0.004 mm off is within tolerance.
    let pts = ends(&ok("G1 X10 F60\nG3 X0 Y10.004 I-10"));
    assert_eq!(*pts.last().unwrap(), [0.0, 10.004, 0.0]);
    // Inch programs get LinuxCNC's inch tolerance, 0.0005 in: r = 0.1 in, off by 0.0003 in passes ...
    ok("G20 G1 X0.1 F60\nG3 X0 Y0.1003 I-0.1");
    // ... though the same 0.00762 mm in a mm program does not (> 0.005 mm and > 0.1 % of 2.54 mm) ...
    assert!(fail("G1 X2.54 F60\nG3 X0 Y2.54762 I-2.54")
        .message
        .contains("differ"));
    // ... and 0.0006 in is too much.
    assert!(fail("G20 G1 X0.1 F60\nG3 X0 Y0.1006 I-0.1")
        .message
        .contains("differ"));
    // Large radius: 0.001 r would allow 1 mm, but 0.5 mm is the cap.
    assert!(fail("G1 X1000 F60\nG3 X0 Y1000.6 I-1000")
        .message
        .contains("differ"));
}

#[test]
fn arc_word_misuse() {
    assert!(fail("G2 X1 F60").message.contains("without a centre"));
    assert!(fail("G2 I1 F60").message.contains("no end point"));
    assert!(fail("G1 X1 F60\nG2 X1 Y0 I0 J0")
        .message
        .contains("coincides"));
    assert!(fail("G1 X10 F60\nG2 X10 I-10 P1.5")
        .message
        .contains("turns"));
}

// ---------------------------------------------------------------- options

#[test]
fn bad_options() {
    let o = ParseOptions {
        arc_tolerance_mm: 0.0,
        ..ParseOptions::default()
    };
    let e = parse(b"G0 X1", "f.ngc", &o).unwrap_err();
    assert_eq!(e.line, 0);
    assert!(e.to_string().starts_with("f.ngc: arc tolerance"));
}

// ---------------------------------------------------------------- corpus

/// What each corpus file must give (without ignoring extra axes).
enum Expect {
    Commands,
    Error(usize, usize, &'static str),
}

#[test]
fn corpus_files() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/corpus");
    if !dir.is_dir() {
        eprintln!("corpus folder {} not found: skipped", dir.display());
        return;
    }
    use Expect::*;
    let table = [
        ("lcnc-cereal-vcarve.ngc", Commands),
        ("lcnc-lhchips4-3d.ngc", Commands),
        ("lcnc-trochoidal-gcmc.ngc", Commands),
        ("lcnc-51meander-plasma.ngc", Commands),
        ("lcnc-rgh-inch.ngc", Commands),
        ("ugs-gates-cambam.nc", Commands),
        ("ugs-shapeoko-pycam.ngc", Commands),
        ("ugs-arc-rword-sketchucam.gcode", Commands),
        (
            "gcoders-tweakie-nospace.gcode",
            Error(3, 1, "unsupported word G71"),
        ),
        ("gcode-ncviewer-fusion-inch.gcode", Commands),
        (
            "grblplotter-abs-rel-g91.nc",
            Error(6, 1, "G1 move without a feed rate"),
        ),
        (
            "asyncgcode-slic3r-3dprint.gcode",
            Error(21, 5, "unsupported word E0"),
        ),
    ];
    for (name, expect) in table {
        let path = dir.join(name);
        let Ok(src) = std::fs::read(&path) else {
            eprintln!("{name} missing: skipped");
            continue;
        };
        let got = parse(&src, name, &opts());
        match (expect, got) {
            (Commands, Ok(p)) => {
                assert!(!p.commands.is_empty(), "{name}");
                // Every move is finite and carries a line inside the file.
                for c in &p.commands {
                    if let Command::Move { end_mm, line, .. } = c {
                        assert!(end_mm.iter().all(|v| v.is_finite()));
                        assert!(*line >= 1 && *line <= p.lines);
                    }
                }
            }
            (Error(line, col, msg), Err(e)) => {
                assert_eq!((e.line, e.column), (line, col), "{name}: {e}");
                assert!(e.message.starts_with(msg), "{name}: {}", e.message);
            }
            (_, Ok(p)) => panic!(
                "{name}: expected an error, got {} commands",
                p.commands.len()
            ),
            (_, Err(e)) => panic!("{name}: unexpected error\n{e}"),
        }
    }
}

#[test]
fn corpus_specifics() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/corpus");
    let read = |n: &str| std::fs::read(dir.join(n)).ok();
    if let Some(src) = read("ugs-shapeoko-pycam.ngc") {
        // \r\r\n line ends: 4610 `\n`, each after a blank line an editor shows; the
        // count stops at the M2 line, the last but one (its blank line follows).
        let p = parse(&src, "pycam", &opts()).unwrap();
        assert_eq!(p.lines, 2 * 4610 - 1);
    }
    if let Some(src) = read("grblplotter-abs-rel-g91.nc") {
        // With a feed added in front, the incremental squares come out absolute.
        let mut s = b"F600\n".to_vec();
        s.extend_from_slice(&src);
        let p = parse(&s, "grbl", &opts()).unwrap();
        let e = ends(&p);
        // G0 X10 Y10 Z2, G91 G0 X-5 Y-5 -> (5,5,2), G1 Z-5 -> (5,5,-3), Y10 -> (5,15,-3).
        assert_eq!(
            &e[..4],
            &[
                [10.0, 10.0, 2.0],
                [5.0, 5.0, 2.0],
                [5.0, 5.0, -3.0],
                [5.0, 15.0, -3.0]
            ]
        );
    }
    if let Some(src) = read("asyncgcode-slic3r-3dprint.gcode") {
        let o = ParseOptions {
            ignore_extra_axes: true,
            ..ParseOptions::default()
        };
        // Without the G28 homing lines, the print parses when E is ignored,
        // and fails on the first E word otherwise.
        let text = String::from_utf8_lossy(&src).replace("G28", "(G28)");
        let e = parse(text.as_bytes(), "slic3r", &opts()).unwrap_err();
        assert!(e.word.starts_with('E'), "{e}");
        let p = parse(text.as_bytes(), "slic3r", &o).unwrap();
        assert!(moves(&p).len() > 8000);
    }
    if let Some(src) = read("lcnc-rgh-inch.ngc") {
        let p = parse(&src, "rgh", &opts()).unwrap();
        // All feeds inch-converted: F100100. in/min -> 100100*25.4/60 mm/s.
        let fmax = moves(&p)
            .iter()
            .filter(|m| !m.1)
            .map(|m| m.2)
            .fold(0.0, f64::max);
        assert!(close(fmax, 100100.0 * 25.4 / 60.0, 1e-6));
    }
}

// ---------------------------------------------------------------- never panics

mod props {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        #[test]
        fn never_panics_on_bytes(src in proptest::collection::vec(any::<u8>(), 0..400)) {
            let _ = parse(&src, "p", &ParseOptions::default());
        }

        #[test]
        fn never_panics_on_gcode_like_text(src in "([GMXYZIJKRFPNOQ ;()*%/\\.\\-+0-9\r\n]|G[0-3] |X-?[0-9]{1,3}\\.?[0-9]{0,3}|I-?[0-9]\\.[0-9] |R-?[0-9]\\.[0-9] |F[0-9]{1,4} ){0,60}") {
            let r = parse(src.as_bytes(), "p", &ParseOptions::default());
            if let Err(e) = r {
                // Rendering an error must not panic either.
                let _ = e.to_string();
            }
        }

        /// Chords of any arc: on the circle, within the sagitta tolerance, in the
        /// number the formula gives, ending exactly on the end point.
        #[test]
        fn chords_stay_within_tolerance(
            r in 0.01f64..1000.0,
            a0 in -PI..PI,
            sweep in 0.01f64..6.2,
            tol in 1e-4f64..0.1,
            ccw in any::<bool>(),
            cx in -100.0f64..100.0,
        ) {
            let c = [cx, 3.0, 0.0];
            let a1 = if ccw { a0 + sweep } else { a0 - sweep };
            let start = [c[0] + r * a0.cos(), c[1] + r * a0.sin(), 0.0];
            let end = [c[0] + r * a1.cos(), c[1] + r * a1.sin(), 2.0];
            let spec = arc::Arc {
                start,
                end,
                plane: arc::Plane::Xy,
                ccw,
                centre: arc::Centre::Point(c),
                turns: 1,
                radius_tol_mm: 0.005,
            };
            let mut pts = Vec::new();
            arc::linearize(&spec, tol, &mut |p| pts.push(p)).unwrap();
            let want = chord_count(sweep, r, tol);
            // Rounding of the end point's angle may tip the ceiling by one.
            prop_assert!(pts.len() == want || pts.len() + 1 == want || pts.len() == want + 1, "{} vs {}", pts.len(), want);
            prop_assert_eq!(*pts.last().unwrap(), end);
            for p in &pts {
                let d = (p[0] - c[0]).hypot(p[1] - c[1]);
                prop_assert!((d - r).abs() <= 1e-9 * r.max(1.0));
            }
            prop_assert!(max_sagitta(start, &pts, (c[0], c[1]), r) <= tol * (1.0 + 1e-9) + 1e-12);
            // The helix axis rises monotonically.
            prop_assert!(pts.windows(2).all(|w| w[1][2] >= w[0][2]));
        }

        #[test]
        fn arcs_end_on_the_programmed_point(i in -20.0f64..20.0, j in -20.0f64..20.0, ccw in any::<bool>()) {
            prop_assume!(i.hypot(j) > 0.1);
            // End on the same circle: rotate the start about the centre.
            let (cx, cy) = (i, j);
            let r = cx.hypot(cy);
            let a = (-cy).atan2(-cx) + 1.0;
            let (ex, ey) = (cx + r * a.cos(), cy + r * a.sin());
            let src = format!("G{} X{:.6} Y{:.6} I{:.6} J{:.6} F60", if ccw { 3 } else { 2 }, ex, ey, cx, cy);
            let p = parse(src.as_bytes(), "p", &ParseOptions::default()).unwrap();
            let last = *ends(&p).last().unwrap();
            let want: [f64; 3] = [format!("{ex:.6}").parse().unwrap(), format!("{ey:.6}").parse().unwrap(), 0.0];
            prop_assert_eq!(last, want);
        }
    }
}

/// The corpus files that fail do so only on the documented word: with it
/// commented out (or a feed added), the rest of each file parses.
#[test]
fn corpus_files_parse_once_the_reported_word_is_removed() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/corpus");
    for (n, from, to) in [
        ("gcoders-tweakie-nospace.gcode", "G71", "G21"),
        ("gcode-ncviewer-fusion-inch.gcode", "G53", "(G53)"),
        ("lcnc-cereal-vcarve.ngc", "G53", "(G53)"),
        ("lcnc-51meander-plasma.ngc", "G28", "(G28)"),
        ("grblplotter-abs-rel-g91.nc", "G1 Z-5", "G1 Z-5 F100"),
    ] {
        let Ok(src) = std::fs::read(dir.join(n)) else {
            continue;
        };
        let text = String::from_utf8_lossy(&src).replace(from, to);
        match parse(text.as_bytes(), n, &opts()) {
            Ok(p) => assert!(moves(&p).len() > 20, "{n}"),
            Err(e) => panic!("{n}: {e}"),
        }
    }
}

/// `X1e309` is X1 then E309 (no exponents, as in LinuxCNC); the error says so, and a
/// separate E word gets no such hint.
#[test]
fn exponent_looking_numbers_are_explained() {
    let e = fail("G1 F600 X1e309\n");
    assert_eq!((e.line, e.column, e.word.as_str()), (1, 11, "e309"));
    assert!(
        e.message
            .ends_with("if X1e309 was meant as one number: G-code numbers have no exponent, write it out in digits"),
        "{}",
        e.message
    );
    let e = fail("G1 F600 X1 E3\n");
    assert!(!e.message.contains("exponent"), "{}", e.message);
}

/// A megabyte-long number is reported with a short message: the word is cut.
#[test]
fn huge_words_are_cut_in_messages() {
    let src = format!("G1 F600 X{}\n", "9".repeat(1 << 20));
    let e = fail(&src);
    assert_eq!((e.line, e.column), (1, 9));
    assert!(
        e.message.starts_with(&format!(
            "number out of range in X{}... (1048577 characters)",
            "9".repeat(31)
        )),
        "{}",
        &e.message[..e.message.len().min(200)]
    );
    assert!(e.to_string().len() < 1000);
}

// ---------------------------------------------------------------- fast paths
//
// The shortcuts for the common line (number fast path, plain-line lexer, common-block
// interpreter, in-place line reading) are checked against what they stand in for: std's
// `str::parse::<f64>`, the general lexer, the general block interpreter and `parse`.

mod fast_paths {
    use super::*;
    use proptest::prelude::*;

    /// The value the lexer gives `X<text>`, through the general lexer and, when it takes
    /// the line, the plain-line lexer; both must agree.
    fn lexed(text: &str) -> Option<f64> {
        let line = format!("X{text}");
        let mut words = Vec::new();
        let mut scratch = Vec::new();
        let general = match expr::offline(|ctx| {
            lex::lex_line(line.as_bytes(), &mut words, &mut scratch, ctx)
        }) {
            Ok(LineKind::Words) => Some(words[0].value),
            _ => None,
        };
        if lex::lex_simple(line.as_bytes(), &mut words) {
            assert_eq!(words.len(), 1, "{text}");
            assert_eq!(
                Some(words[0].value.to_bits()),
                general.map(f64::to_bits),
                "{text}"
            );
        }
        general
    }

    /// std's value, or None where the lexer must refuse it (beyond 1e9).
    fn std_value(text: &str) -> Option<f64> {
        let v: f64 = text.parse().expect("a decimal std reads");
        (v.abs() <= lex::MAX_ABS).then_some(v)
    }

    fn same_as_std(text: &str) {
        assert_eq!(
            lexed(text).map(f64::to_bits),
            std_value(text).map(f64::to_bits),
            "{text}"
        );
    }

    #[test]
    fn decimal_edge_cases_match_std() {
        for text in [
            "0",
            "-0",
            "-0.0",
            "+0.",
            ".5",
            "-.5",
            "5.",
            "0.1",
            "0.3",
            "-45.6789",
            "12.3456",
            // 2^53, 2^53 + 1 (not exact: std's parser), and a mantissa past 2^53.
            "9007199254740992",
            "9007199254740993",
            "900719925.4740993",
            "0.9007199254740992",
            "0.9007199254740993",
            // 10^22 is the last exact power of ten; 10^-23 needs std's parser.
            "0.0000000000000000000001",
            "0.00000000000000000000001",
            "1.0000000000000000000000",
            "00000000000000000000000000001.5",
            "999999999.9999999",
            "999999999.99999999999",
            "1000000000",
            "1000000000.0000001",
            "-1000000000.5",
            "123456789.123456789",
            "0.1234567890123456789012345678901234567890",
            "4503599627370497.5",
        ] {
            same_as_std(text);
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(5000))]

        /// Any decimal the lexer reads has std's value, bit for bit (the lexer takes no
        /// exponents, so none are generated): short and long mantissas, leading and
        /// trailing zeros.
        #[test]
        fn decimals_match_std(text in "[+-]?[0-9]{0,25}(\\.[0-9]{0,30})?") {
            prop_assume!(text.bytes().any(|b| b.is_ascii_digit()));
            same_as_std(&text);
        }

        /// Mantissas around and beyond 2^53 with the point anywhere.
        #[test]
        fn long_mantissas_match_std(m in prop_oneof![0u64..1 << 54, any::<u64>()], point in 0usize..22, neg in any::<bool>()) {
            let digits = m.to_string();
            let k = point.min(digits.len());
            let text = format!("{}{}.{}", if neg { "-" } else { "" }, &digits[..digits.len() - k], &digits[digits.len() - k..]);
            same_as_std(&text);
        }

        /// The plain-line lexer gives the general lexer's words whenever it takes a line.
        #[test]
        fn plain_lines_lex_as_the_general_lexer(line in "([GXYZFNOgxyz]|[+-]|[0-9]{1,20}|\\.| |\t|;|\\(|\\)|#|\\*){0,30}") {
            let mut fast = Vec::new();
            if lex::lex_simple(line.as_bytes(), &mut fast) {
                let mut words = Vec::new();
                let mut scratch = Vec::new();
                let kind = expr::offline(|ctx| lex::lex_line(line.as_bytes(), &mut words, &mut scratch, ctx));
                prop_assert!(matches!(kind, Ok(LineKind::Words)), "{:?}", line);
                prop_assert_eq!(fast.len(), words.len());
                for (a, b) in fast.iter().zip(&words) {
                    prop_assert_eq!((a.letter, a.value.to_bits(), a.start, a.end), (b.letter, b.value.to_bits(), b.start, b.end));
                }
            }
        }

        #[test]
        fn line_end_search_matches_a_byte_scan(bytes in proptest::collection::vec(prop_oneof![Just(b'\n'), Just(b'\r'), any::<u8>(), Just(b'X')], 0..40), from in 0usize..40) {
            let s = &bytes[from.min(bytes.len())..];
            prop_assert_eq!(lex::find_line_end(s), s.iter().position(|&b| b == b'\n' || b == b'\r'));
        }

        /// The common-block shortcut changes nothing: the same commands, warnings, line
        /// count and errors as the general interpreter alone.
        #[test]
        fn common_blocks_match_the_general_path(src in "(((G0|G1|G00|G01|G1.0|G2|G3|G80|G91|G90|G20|G21|G4 P0.5|G64 P0.1|G61|M2|X-?[0-9]{1,3}\\.?[0-9]{0,4}|Y-?[0-9]{0,2}\\.[0-9]{1,3}|Z-?[0-9]{1,2}|F-?[0-9]{1,4}|I1|J-1|R2|N[0-9]{1,3}|A1|E2|X|X1e3|X 1|X1.2.3|;c|\\(c\\)) ?){0,8}(\n|\r\n)){0,25}") {
            let opts = ParseOptions::default();
            let fast = parse(src.as_bytes(), "p", &opts);
            let general = without_simple_blocks(|| parse(src.as_bytes(), "p", &opts));
            match (fast, general) {
                (Ok(a), Ok(b)) => {
                    prop_assert_eq!(a.commands, b.commands);
                    prop_assert_eq!(a.warnings, b.warnings);
                    prop_assert_eq!(a.lines, b.lines);
                }
                (Err(a), Err(b)) => prop_assert_eq!(a.to_string(), b.to_string()),
                (a, b) => prop_assert!(false, "{:?} vs {:?}", a.map(|p| p.commands), b.map(|p| p.commands)),
            }
        }

        /// The streamed reader, however its input is cut into buffer fills and however
        /// many commands are asked for at a time, gives `parse`'s commands, warnings,
        /// line count and error.
        #[test]
        fn reader_matches_parse_on_any_buffer_size(
            src in prop_oneof![
                "(\u{FEFF})?(((G1 X[0-9]\\.[0-9]{1,3} Y-?[0-9]{1,2}|G0 Z1|F600|G2 X1 I1|M2|%|;c|\\(c\\)|X1 Y2 \\(c|/G1 X9|O100|G91|G4 P1|M0) ?){0,3}(\n|\r\n|\r|\r\r\n|\n\n)){0,20}",
                proptest::collection::vec(prop_oneof![Just(b'\n'), Just(b'\r'), Just(b'G'), Just(b'1'), Just(b'X'), Just(b' '), any::<u8>()], 0..120)
                    .prop_map(|b| String::from_utf8_lossy(&b).into_owned()),
            ],
            cap in 1usize..24,
            min in 1usize..6,
        ) {
            let opts = ParseOptions::default();
            let whole = parse(src.as_bytes(), "p", &opts);
            let mut reader = Reader::new(std::io::BufReader::with_capacity(cap, src.as_bytes()), "p", &opts).unwrap();
            let mut commands = Vec::new();
            let streamed = loop {
                let want = commands.len() + min;
                match reader.read_into(&mut commands, want) {
                    Ok(true) => continue,
                    Ok(false) => break Ok(commands),
                    Err(e) => break Err(e.to_string()),
                }
            };
            match (whole, streamed) {
                (Ok(p), Ok(c)) => {
                    prop_assert_eq!(p.commands, c);
                    prop_assert_eq!(p.warnings, reader.take_warnings());
                    prop_assert_eq!(p.lines, reader.lines());
                }
                (Err(a), Err(b)) => prop_assert_eq!(a.to_string(), b),
                (a, b) => prop_assert!(false, "{:?} vs {:?}", a.map(|p| p.commands), b),
            }
        }
    }

    #[test]
    fn the_generated_program_takes_the_shortcuts() {
        let mut words = Vec::new();
        assert!(lex::lex_simple(b"G1 X12.3456 Y-45.6789", &mut words));
        assert_eq!(words.len(), 3);
        let opts = ParseOptions::default();
        let mut it = Interp::new("p", &opts);
        let mut out = Vec::new();
        it.m.feed_mm_s = Some(100.0);
        assert_eq!(it.simple_block(1, &words, &mut out), Some(Flow::Continue));
        assert_eq!(out.len(), 1);
    }
}

// ---------------------------------------------------------------- machine state (issue 12)
//
// The expected positions are rs274's (LinuxCNC's interpreter) canonical output for the same
// lines, in program coordinates, plus the offsets it reports (SET_G5X_OFFSET,
// SET_G92_OFFSET, USE_TOOL_LENGTH_OFFSET): cornerplan's output is machine coordinates.

fn with_setup(setup: crate::machine::Setup) -> ParseOptions {
    ParseOptions {
        setup: Some(setup),
        ..opts()
    }
}

/// rs274: `G10 L2 P1 X10 Y20 Z30` then `G0 X0 Y0 Z0` goes to machine (10, 20, 30); `G92 X5`
/// there makes the G92 offset -5, so `G0 X0` is machine X 5; `G53 G0 X0` is machine X 0;
/// G28.1 stores (0, 20, 30); `G28 Y3` goes through program Y 3 to machine Y 20; G30
/// (nothing stored) to machine 0.
#[test]
fn work_offsets_g92_g53_and_g28_as_linuxcnc() {
    let p = ok("G21 G90\nG0 X1 Y2 Z3\nG10 L2 P1 X10 Y20 Z30\nG0 X0 Y0 Z0\nG92 X5\nG0 X0\nG53 G0 X0\nG28.1\nG0 X1\nG28 Y3\nG30\nM2");
    let want = [
        [1.0, 2.0, 3.0],
        [10.0, 20.0, 30.0],
        [5.0, 20.0, 30.0],
        [0.0, 20.0, 30.0],
        [6.0, 20.0, 30.0],
        [6.0, 23.0, 30.0],
        [6.0, 20.0, 30.0],
        [0.0, 0.0, 0.0],
    ];
    let e = ends(&p);
    assert_eq!(e.len(), want.len(), "{e:?}");
    for (a, b) in e.iter().zip(want) {
        assert_pt(*a, b, 1e-12);
    }
    // Only G30 read a position nobody set.
    assert_eq!(p.warnings.len(), 1, "{:?}", p.warnings);
    assert!(p.warnings[0].message.contains("G30 position"));
    assert_eq!(p.warnings[0].line, 11);
}

/// rs274: G10 L20 P1 X2 with the G92 offset -1 at machine X 0 sets the G54 X offset to -1
/// (so the program X there is 2); with a 25.4 mm tool length, L20 Z2 at machine Z 0 sets
/// the offset to -27.4.
#[test]
fn g10_l20_counts_g92_and_the_tool() {
    let setup = crate::machine::Setup {
        tools: Some(vec![crate::machine::Tool {
            t: 1,
            z_mm: 25.4,
            x_mm: 0.0,
        }]),
        ..Default::default()
    };
    let src =
        b"G21\nG92 X1\nG10 L20 P1 X2\nG0 X2\nG92.1\nG0 X0\nT1 M6\nG43\nG10 L20 P1 Z2\nG0 Z0\nM2";
    let p = parse(src, "t", &with_setup(setup)).unwrap();
    // X2 with g5x -1 and g92 -1: machine 0 (no move); after G92.1, X0 is machine -1;
    // Z0 with g5x -27.4 and tool 25.4: machine -2.
    assert_eq!(ends(&p), vec![[-1.0, 0.0, 0.0], [-1.0, 0.0, -2.0]]);
    assert!(p.warnings.is_empty(), "{:?}", p.warnings);
}

#[test]
fn tool_length_and_stored_positions_from_the_machine_file() {
    let mut g5x = std::collections::BTreeMap::new();
    g5x.insert("G55".to_string(), [100.0, 50.0, -20.0]);
    let setup = crate::machine::Setup {
        g5x_offsets: g5x,
        g28_mm: Some([0.0, 0.0, 40.0]),
        tools: Some(vec![crate::machine::Tool {
            t: 3,
            z_mm: 12.5,
            x_mm: 0.0,
        }]),
        ..Default::default()
    };
    let p = parse(
        b"G55 G0 X1 Y2 Z3\nT3 M6 G43 H3\nG0 Z0\nG49 G0 Z0\nG28 Z5\n",
        "t",
        &with_setup(setup.clone()),
    )
    .unwrap();
    assert_eq!(
        ends(&p),
        vec![
            [101.0, 52.0, -17.0],
            [101.0, 52.0, -7.5],
            [101.0, 52.0, -20.0],
            [101.0, 52.0, -15.0],
            [101.0, 52.0, 40.0]
        ]
    );
    assert!(p.warnings.is_empty(), "{:?}", p.warnings);
    // A tool the table lacks is an error when a table is given.
    let e = parse(b"G43 H4", "t", &with_setup(setup)).unwrap_err();
    assert!(e.message.contains("tool 4"), "{e}");
}

/// rs274's STRAIGHT_TRAVERSE/FEED for `G98 G81 X1 Y1 Z-2 R1` from Z5, and for the G91
/// block `G81 X1 Z-2 R-3 L3` (still G98) from Z-4 with a repeat `X1`: initial level -4,
/// R -7, bottom -9, holes 1 apart, each time back to -4.
#[test]
fn canned_cycles_make_linuxcncs_moves() {
    let p = ok("G21 F60\nG0 Z5\nG98 G81 X1 Y1 Z-2 R1\nG80\nG91 G0 Z-9\nG81 X1 Z-2 R-3 L3\nX1\n");
    let got: Vec<([f64; 3], bool)> = moves(&p).iter().map(|m| (m.0, m.1)).collect();
    let mut want = vec![
        ([0.0, 0.0, 5.0], true),
        ([1.0, 1.0, 5.0], true),
        ([1.0, 1.0, 1.0], true),
        ([1.0, 1.0, -2.0], false),
        ([1.0, 1.0, 5.0], true),
        ([1.0, 1.0, -4.0], true),
    ];
    for x in [2.0, 3.0, 4.0, 5.0] {
        want.extend([
            ([x, 1.0, -4.0], true),
            ([x, 1.0, -7.0], true),
            ([x, 1.0, -9.0], false),
            ([x, 1.0, -4.0], true),
        ]);
    }
    assert_eq!(got, want);
    // LinuxCNC runs each cycle block in exact-stop mode: G61 around it, G64 after.
    let path: Vec<bool> = p
        .commands
        .iter()
        .filter_map(|c| match c {
            Command::ExactStop { on, .. } => Some(*on),
            _ => None,
        })
        .collect();
    assert_eq!(path, vec![true, false, true, false, true, false]);
}

/// 1/F minutes for the whole move, whatever its length; per revolution F·S.
#[test]
fn inverse_time_and_per_revolution_feeds() {
    let p = ok("G93 G1 X30 F2\nG2 X30 Y0 I-10 J0 F1\nS1000 G95 G1 X0 F0.06");
    let m = moves(&p);
    assert!(close(m[0].2, 30.0 / 30.0, 1e-12));
    // the circle's chords total just under 2π·10; the time is 60 s
    let n = m.len();
    let chords: f64 = (1..n - 1).map(|i| norm3(m[i].0, m[i - 1].0)).sum::<f64>();
    assert!(
        close(m[1].2, chords / 60.0, 1e-9),
        "{} {}",
        m[1].2,
        chords / 60.0
    );
    assert!(close(m[n - 1].2, 0.06 * 1000.0 / 60.0, 1e-12));
}

#[test]
fn splines_end_exactly_and_stay_in_plane() {
    let p = ok("G0 Z1\nG1 F600 X0\nG5 X10 Y0 I3 J5 P-3 Q5\nG5 X20 Y0 P-3 Q-5\nG5.1 X30 Y0 I5 J5");
    let e = ends(&p);
    assert!(e.iter().all(|q| q[2] == 1.0));
    assert!(e.contains(&[10.0, 0.0, 1.0]) && e.contains(&[20.0, 0.0, 1.0]));
    assert_eq!(*e.last().unwrap(), [30.0, 0.0, 1.0]);
    // the first G5's midpoint (t = 1/2) is (5, 3.75): some chord end is within tolerance
    let mid = e
        .iter()
        .map(|q| (q[0] - 5.0).hypot(q[1] - 3.75))
        .fold(f64::INFINITY, f64::min);
    assert!(mid < 0.05, "{mid}");
}

#[test]
fn words_around_motion_are_accepted_with_one_warning_per_code() {
    let p = ok("M3 S1000\nM31\nM31\nM101\nM101 P1 Q2\nM7 M48\nM66 P0 L0\nM67 E0 Q5\nM70\nG91 G18\nM72\nG1 X1 F60\nM73 P50 R10\nM5\nT2 M6");
    assert_eq!(ends(&p), vec![[1.0, 0.0, 0.0]]);
    let msgs: Vec<&str> = p.warnings.iter().map(|w| w.message.as_str()).collect();
    assert_eq!(msgs.len(), 2, "{msgs:?}");
    assert!(msgs[0].contains("M31") && msgs[1].contains("M101"));
    // M72 restored G90: X1 is absolute. Stops: M3, M101 twice, M66, M5, M6.
    let dwells = p
        .commands
        .iter()
        .filter(|c| matches!(c, Command::Dwell { .. }))
        .count();
    assert_eq!(dwells, 6);
}

#[test]
fn spin_up_dwell_from_the_machine_file() {
    let setup = crate::machine::Setup {
        spin_up_s: Some(2.5),
        ..Default::default()
    };
    let p = parse(b"M3 S100\nM3\nM4\nM5", "t", &with_setup(setup)).unwrap();
    let secs: Vec<f64> = p
        .commands
        .iter()
        .filter_map(|c| match c {
            Command::Dwell { seconds, .. } => Some(*seconds),
            _ => None,
        })
        .collect();
    assert_eq!(secs, vec![2.5, 0.0, 2.5, 0.0]);
}

#[test]
fn grbl_home_and_settings() {
    let setup = crate::machine::Setup {
        home_mm: Some([-5.0, -5.0, 0.0]),
        ..Default::default()
    };
    let p = parse(b"$H\n$X\n$$\nG91 G0 X1\n", "t", &with_setup(setup)).unwrap();
    assert_eq!(ends(&p), vec![[-4.0, -5.0, 0.0]]);
    // $H is warned about (LinuxCNC refuses it), then the other `$` lines once.
    assert_eq!(p.warnings.len(), 2);
    assert!(p.warnings[0].message.contains("$H"));
    assert!(p.warnings[1].message.contains("$X"));
}

#[test]
fn arc_tolerance_above_the_radius_keeps_the_circle() {
    let o = ParseOptions {
        arc_tolerance_mm: 5.0,
        ..opts()
    };
    let p = parse(b"G1 X1 F60\nG2 X1 Y0 I-1 J0", "t", &o).unwrap();
    // a full circle of radius 1 as four 90-degree chords, not dropped
    assert_eq!(ends(&p).len(), 5);
    assert_eq!(p.warnings.len(), 1);
    assert!(p.warnings[0].message.contains("arc tolerance"));
}

#[test]
fn lower_case_and_blanks_inside_numbers() {
    // rs274 reads `g1 x 1 0.5 y-2 . 5 f 6 00` as G1 X10.5 Y-2.5 F600
    let p = ok("g21 g90\ng1 x 1 0.5 y-2 . 5 f 6 00\n");
    assert_eq!(moves(&p), vec![([10.5, -2.5, 0.0], false, 10.0, 2)]);
}

fn norm3(a: [f64; 3], b: [f64; 3]) -> f64 {
    super::norm3(a, b)
}
