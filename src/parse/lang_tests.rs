//! Tests of the language layer on whole programs: parameters, expressions, messages and
//! O-word control flow, against LinuxCNC's own output for the same programs.

use super::*;

fn data(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/ngc")
        .join(name)
}

fn ends(p: &Program) -> Vec<[f64; 3]> {
    p.commands
        .iter()
        .filter_map(|c| match c {
            Command::Move { end_mm, .. } => Some(*end_mm),
            _ => None,
        })
        .collect()
}

/// The end points of rs274's STRAIGHT_TRAVERSE / STRAIGHT_FEED calls (repeats of the
/// last point dropped, as cornerplan drops zero-length moves) and its MESSAGE texts.
fn rs274_output(text: &str) -> (Vec<[f64; 3]>, Vec<String>) {
    let mut points: Vec<[f64; 3]> = Vec::new();
    let mut messages = Vec::new();
    let mut at = [0.0; 3];
    for line in text.lines() {
        if let Some(m) = line.strip_prefix("MESSAGE(\"") {
            messages.push(m.trim_end_matches("\")").trim_start().to_string());
            continue;
        }
        let Some(args) = line
            .strip_prefix("STRAIGHT_TRAVERSE(")
            .or_else(|| line.strip_prefix("STRAIGHT_FEED("))
        else {
            continue;
        };
        let v: Vec<f64> = args
            .trim_end_matches(')')
            .split(',')
            .map(|x| x.trim().parse().unwrap())
            .collect();
        let p = [v[0], v[1], v[2]];
        if p != at {
            points.push(p);
            at = p;
        }
    }
    (points, messages)
}

/// Plans `name` and compares it with `name`.rs274.txt (made by gen_rs274.sh from
/// LinuxCNC's rs274): the same end points within rs274's 4 decimals, the same messages.
fn same_as_rs274(name: &str) {
    let src = std::fs::read(data(&format!("{name}.ngc"))).unwrap();
    let expected = std::fs::read_to_string(data(&format!("{name}.rs274.txt"))).unwrap();
    let opts = ParseOptions {
        subroutine_path: vec![data("")],
        ..ParseOptions::default()
    };
    let p = parse(&src, name, &opts).unwrap_or_else(|e| panic!("{e}"));
    let (points, messages) = rs274_output(&expected);
    let ours = ends(&p);
    assert_eq!(ours.len(), points.len(), "{name}: {ours:?}\n{points:?}");
    for (k, (a, b)) in ours.iter().zip(&points).enumerate() {
        for axis in 0..3 {
            assert!(
                (a[axis] - b[axis]).abs() <= 0.00005 + 1e-12,
                "{name}: move {k}: {a:?} vs rs274 {b:?}"
            );
        }
    }
    let notes: Vec<String> = p
        .warnings
        .iter()
        .filter_map(|w| {
            ["DEBUG: ", "MSG: "]
                .iter()
                .find_map(|k| w.message.strip_prefix(k))
                .map(str::to_string)
        })
        .collect();
    assert_eq!(notes, messages, "{name}");
    // The streaming reader gives the same, at any chunk size.
    for min in [1, 7, 1000] {
        let mut r = Reader::new(&src[..], name, &opts).unwrap();
        let mut out = Vec::new();
        loop {
            let want = out.len() + min;
            if !r.read_into(&mut out, want).unwrap() {
                break;
            }
        }
        let streamed = Program {
            commands: out,
            warnings: r.take_warnings(),
            lines: r.lines(),
        };
        assert_eq!(streamed.commands, p.commands, "{name} streamed by {min}");
        assert_eq!(streamed.warnings, p.warnings, "{name} streamed by {min}");
    }
}

#[test]
fn operators_functions_and_parameters_as_rs274() {
    same_as_rs274("expr-operators");
}

#[test]
fn subroutines_as_rs274() {
    same_as_rs274("flow-subs");
}

#[test]
fn loops_and_conditionals_as_rs274() {
    same_as_rs274("flow-loops");
}

fn run(src: &str) -> Result<Program, ParseError> {
    parse(src.as_bytes(), "t.ngc", &ParseOptions::default())
}

fn fails(src: &str) -> ParseError {
    match run(src) {
        Ok(_) => panic!("accepted: {src}"),
        Err(e) => e,
    }
}

#[test]
fn assignments_take_effect_after_the_line() {
    // rs274: `#1=3 G0 X[#1]` moves to X0; the next line sees 3.
    let p = run("#1=3 G0 X[#1]\nG0 Y#1\n").unwrap();
    assert_eq!(ends(&p), vec![[0.0, 3.0, 0.0]]);
    // DEBUG on the line shows the new values but the state from before the line.
    let p = run("#30=5 #30=7 (DEBUG, #30)\nG1 F100 X1 (debug, #<_feed> #<_x>)\n").unwrap();
    let notes: Vec<&str> = p.warnings.iter().map(|w| w.message.as_str()).collect();
    assert_eq!(notes, ["DEBUG: 7.000000", "DEBUG: 0.000000 0.000000"]);
    assert_eq!((p.warnings[0].line, p.warnings[0].column), (1, 13));
}

#[test]
fn errors_point_at_the_word() {
    let e = fails("G0 X1\nG0 X[1/0]\n");
    assert_eq!((e.line, e.column, e.word.as_str()), (2, 7, "/"));
    assert!(e.message.contains("division by zero"), "{e}");
    let e = fails("G0 X[SQRT[-1]]");
    assert_eq!((e.column, e.word.as_str()), (6, "SQRT[-1]"));
    let e = fails("(\u{e9}) G0 X[FOO[1]]");
    assert_eq!((e.column, e.word.as_str()), (10, "FOO"));
    assert!(e.message.contains("unknown function FOO"), "{e}");
    let e = fails("G0 X#<nope>");
    assert!(e.message.contains("#<nope> is not defined"), "{e}");
    let e = fails("#5420=1");
    assert!(e.message.contains("read-only"), "{e}");
}

#[test]
fn flow_errors_name_the_line() {
    let e = fails("o1 while [1]\nG0 X1\no1 endwhile\n");
    assert!(
        e.message.contains("ran more than 10000000 iterations"),
        "{e}"
    );
    assert!(e.message.contains("(line 1)"), "{e}");
    assert_eq!((e.line, e.column), (1, 1));
    let opts = ParseOptions {
        max_loop_iterations: 5,
        ..ParseOptions::default()
    };
    let src = b"#1=0\no1 do\n#1=[#1+1]\no1 while [#1 LT 10]\n";
    let e = parse(src, "t", &opts).unwrap_err();
    assert!(e.message.contains("o1 do (line 2) ran more than 5"), "{e}");
    let e = fails("o1 if [1]\nG0 X1\n");
    assert_eq!(e.line, 1);
    assert!(e.message.contains("ends inside its if"), "{e}");
    let e = fails("o<missing> call\nM2\n");
    assert_eq!(e.line, 1);
    assert!(e.message.contains("no subroutine o<missing>"), "{e}");
    let e = fails("o1 sub\no1 call\no1 endsub\no1 call\n");
    assert!(e.message.contains("9 deep"), "{e}");
    let e = fails("o8 repeat [2]\no8 break\no8 endrepeat\n");
    assert!(e.message.contains("only in while and do"), "{e}");
    // rs274: a definition met after a call read ahead to it is refused.
    let e = fails("o100 call [1]\no100 sub\nG0 X1\no100 endsub\nM2\n");
    assert_eq!(e.line, 2);
    let e = fails("o1 endif\n");
    assert!(e.message.contains("without o1 if"), "{e}");
}

#[test]
fn subroutine_files_on_the_path() {
    let dir = std::env::temp_dir().join(format!("cornerplan-subs-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("sq.ngc"),
        "o<sq> sub\nG0 Z#1\nG0 Z[1/0]\no<sq> endsub\n",
    )
    .unwrap();
    let opts = ParseOptions {
        subroutine_path: vec![dir.join("none"), dir.clone()],
        ..ParseOptions::default()
    };
    let e = parse(b"o<sq> call [3]\n", "main.ngc", &opts).unwrap_err();
    // The error is in the subroutine's file, at its line.
    assert!(e.file.ends_with("sq.ngc"), "{e}");
    assert_eq!((e.line, e.column), (3, 7));
    std::fs::write(dir.join("sq.ngc"), "o<sq> sub\nG0 Z#1\no<sq> endsub\n").unwrap();
    let p = parse(b"o<sq> call [3]\no<SQ> call [4]\n", "main.ngc", &opts).unwrap();
    assert_eq!(ends(&p), vec![[0.0, 0.0, 3.0], [0.0, 0.0, 4.0]]);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A warning raised by a line of a subroutine file names that file, its line and column,
/// and is filed under the main program's line of the call.
#[test]
fn warnings_in_subroutine_files_name_the_file() {
    let dir = std::env::temp_dir().join(format!("cornerplan-subwarn-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("heat.ngc"),
        "o<heat> sub\nG0 Z1\n  M104 S200\no<heat> endsub\n",
    )
    .unwrap();
    let opts = ParseOptions {
        subroutine_path: vec![dir.clone()],
        ..ParseOptions::default()
    };
    let p = parse(b"G0 X1\n\no<heat> call\nM2\n", "main.ngc", &opts).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    let w = p
        .warnings
        .iter()
        .find(|w| w.message.contains("M104"))
        .expect("the M104 warning");
    let shown = dir.join("heat.ngc").display().to_string();
    assert!(
        w.message.starts_with(&format!("in {shown}:3:3: ")),
        "{}",
        w.message
    );
    assert_eq!(w.line, 3, "the call's line in main.ngc");
}

#[test]
fn loop_bodies_are_kept_not_the_file() {
    // A loop of 20 000 iterations over two lines: the reader hands out the moves in
    // chunks, never all at once.
    let src = b"#1=0\no1 while [#1 LT 20000]\nG0 X[#1 MOD 7]\n#1=[#1+1]\no1 endwhile\nM2\n";
    let opts = ParseOptions::default();
    let mut r = Reader::new(&src[..], "t", &opts).unwrap();
    let mut out = Vec::new();
    let mut most = 0;
    let mut total = 0;
    loop {
        out.clear();
        let more = r.read_into(&mut out, 100).unwrap();
        most = most.max(out.len());
        total += out.len();
        if !more {
            break;
        }
    }
    assert_eq!(total, 20000);
    assert!(most <= 101, "{most}");
}

proptest::proptest! {
    #[test]
    fn never_panics_on_language_lines(src in "((o1|o<a>|O2) (sub|endsub|call|return|if|elseif|else|endif|while|endwhile|do|repeat|endrepeat|break|continue) ?(\\[[-#0-9<>a.+*/ ]{0,8}\\])?|#[1-3] ?= ?\\[?[-0-9#.+ ]{0,6}\\]?|G[01] X[-#0-9\\[\\]. ]{0,6}|\\(DEBUG,#1 #<a>\\)|M2|\n){0,30}") {
        let opts = ParseOptions { max_loop_iterations: 1000, ..ParseOptions::default() };
        let _ = parse(src.as_bytes(), "p", &opts);
    }
}
