//! PLACEHOLDER: replaced by the parser branch.
#[derive(Debug, Clone)]
pub struct ParseOptions {
    pub start_mm: [f64; 3],
    pub arc_tolerance_mm: f64,
    pub ignore_extra_axes: bool,
}
impl Default for ParseOptions {
    fn default() -> Self {
        ParseOptions {
            start_mm: [0.0; 3],
            arc_tolerance_mm: 0.001,
            ignore_extra_axes: false,
        }
    }
}
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    Move {
        end_mm: [f64; 3],
        rapid: bool,
        feed_mm_s: f64,
        line: usize,
    },
    Dwell {
        seconds: f64,
        line: usize,
    },
    Stop {
        kind: StopKind,
        line: usize,
    },
    ExactStop {
        on: bool,
        tolerance_mm: Option<f64>,
        line: usize,
    },
}
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum StopKind {
    M0,
    M1,
    M2,
    M30,
}
#[derive(Debug, Clone, PartialEq)]
pub struct Warning {
    pub line: usize,
    pub column: usize,
    pub message: String,
}
#[derive(Debug, Clone)]
pub struct Program {
    pub commands: Vec<Command>,
    pub warnings: Vec<Warning>,
    pub lines: usize,
}
#[derive(Debug, Clone, thiserror::Error)]
#[error("{file}:{line}:{column}: {message}")]
pub struct ParseError {
    pub file: String,
    pub line: usize,
    pub column: usize,
    pub word: String,
    pub message: String,
    pub source_line: String,
}
pub fn parse(src: &[u8], file: &str, opts: &ParseOptions) -> Result<Program, ParseError> {
    let text = String::from_utf8_lossy(src);
    let mut pos = opts.start_mm;
    let mut cmds = Vec::new();
    let mut rapid = true;
    let mut feed = f64::NAN;
    for (i, l) in text.lines().enumerate() {
        let line = i + 1;
        let mut l0 = String::new();
        let mut depth = 0;
        for ch in l.split(';').next().unwrap().chars() {
            if ch == '(' {
                depth += 1
            } else if ch == ')' {
                depth -= 1
            } else if depth == 0 {
                l0.push(ch)
            }
        }
        let l = l0.to_uppercase();
        let mut end = pos;
        let mut moved = false;
        for w in l.split_whitespace() {
            let (c, v) = w.split_at(1);
            let v: f64 = v.parse().map_err(|_| ParseError {
                file: file.into(),
                line,
                column: 1,
                word: w.into(),
                message: "bad".into(),
                source_line: l.clone(),
            })?;
            match c {
                "G" if v == 0.0 => rapid = true,
                "G" if v == 1.0 => rapid = false,
                "G" if v == 4.0 => {}
                "P" => cmds.push(Command::Dwell { seconds: v, line }),
                "M" => cmds.push(Command::Stop {
                    kind: if v == 2.0 { StopKind::M2 } else { StopKind::M0 },
                    line,
                }),
                "F" => feed = v / 60.0,
                "X" => {
                    end[0] = v;
                    moved = true
                }
                "Y" => {
                    end[1] = v;
                    moved = true
                }
                "Z" => {
                    end[2] = v;
                    moved = true
                }
                _ => {}
            }
        }
        if moved && end != pos {
            cmds.push(Command::Move {
                end_mm: end,
                rapid,
                feed_mm_s: if rapid { f64::INFINITY } else { feed },
                line,
            });
            pos = end;
        }
    }
    Ok(Program {
        commands: cmds,
        warnings: vec![],
        lines: text.lines().count(),
    })
}
