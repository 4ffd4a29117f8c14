//! O-word control flow: subroutines (`sub`/`endsub`/`call`/`return`), conditionals
//! (`if`/`elseif`/`else`/`endif`) and loops (`while`/`endwhile`, `do`/`while`,
//! `repeat`/`endrepeat`, `break`, `continue`), as LinuxCNC's RS274NGC interpreter runs
//! them.
//!
//! The file is read once, in order. The lines that may run again are kept, and only
//! those: the body of each defined subroutine, and while a loop of the main program is
//! open the lines read since it opened (the *tape*, dropped when the last loop closes).
//! A call of a subroutine that is neither defined yet nor in a file on the subroutine
//! path reads ahead to its definition, as LinuxCNC does; the lines read ahead are kept
//! and run after the call.
//!
//! Semantics, each checked against LinuxCNC's `rs274`:
//! * A call's arguments `[a] [b] ...` land in `#1`, `#2` ... of the callee; `#1`-`#30`
//!   and the named locals belong to the call and the caller's come back on return; all
//!   other parameters are shared. Calls nest at most 9 deep.
//! * `return [v]` (or an `endsub [v]`) sets `#<_value>` to v and `#<_value_returned>` to
//!   1; without a value both are 0 after the call.
//! * `repeat [n]` runs its body n times, n rounded to the nearest integer (none if n < 1).
//! * `break` and `continue` name a `while` or `do` loop (LinuxCNC refuses them in a
//!   `repeat`); `continue` goes on with the loop's next test.
//! * O-words are matched by name: `o100` and `o<name>` (blanks dropped, any case).
//! * Where rs274 departs from LinuxCNC's manual, the manual is followed: rs274 (2.9)
//!   runs a `do` loop only once when it comes after a loop left by `break`, and a
//!   `continue` that looks for its loop's end stops at an earlier `break` of that loop.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// One source line kept for running again: its 1-based number and text (no line end).
#[derive(Debug, Clone)]
pub(crate) struct SrcLine {
    pub no: usize,
    pub text: Box<[u8]>,
}

/// A defined subroutine.
#[derive(Debug)]
pub(crate) struct Sub {
    /// The file it was read from (for messages).
    pub file: Arc<str>,
    /// The lines between `sub` and `endsub`.
    pub lines: Vec<SrcLine>,
    /// It was found by reading ahead from a call: meeting its definition again is an error.
    pub ahead: bool,
}

/// The O-word keywords.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kw {
    Sub,
    Endsub,
    Call,
    Return,
    If,
    Elseif,
    Else,
    Endif,
    While,
    Endwhile,
    Do,
    Repeat,
    Endrepeat,
    Break,
    Continue,
}

const KEYWORDS: [(&str, Kw); 15] = [
    ("sub", Kw::Sub),
    ("endsub", Kw::Endsub),
    ("call", Kw::Call),
    ("return", Kw::Return),
    ("if", Kw::If),
    ("elseif", Kw::Elseif),
    ("else", Kw::Else),
    ("endif", Kw::Endif),
    ("while", Kw::While),
    ("endwhile", Kw::Endwhile),
    ("do", Kw::Do),
    ("repeat", Kw::Repeat),
    ("endrepeat", Kw::Endrepeat),
    ("break", Kw::Break),
    ("continue", Kw::Continue),
];

/// An O-word line: `o<name> keyword ...`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct OLine {
    /// `<name>` lower-cased without blanks, or the number as written without leading zeros.
    pub name: String,
    pub kw: Kw,
    /// Byte range of the O-word and its keyword.
    pub start: usize,
    pub end: usize,
}

impl OLine {
    /// The O-word as LinuxCNC writes it in messages (`o<name>`, `o100`).
    pub(crate) fn label(&self) -> String {
        format!("o{}", self.name)
    }
}

/// An error of the control flow: the byte range in the line and what to say.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct FlowError {
    pub start: usize,
    pub end: usize,
    pub message: String,
}

fn fail<T>(start: usize, end: usize, message: impl Into<String>) -> Result<T, FlowError> {
    Err(FlowError {
        start,
        end,
        message: message.into(),
    })
}

#[inline]
fn is_blank(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | 0x0b | 0x0c)
}

/// Reads an O-word line without evaluating anything: None for any other line (also a
/// lone program number `O100`, or a block-deleted line).
pub(crate) fn scan(line: &[u8]) -> Result<Option<OLine>, FlowError> {
    let n = line.len();
    let mut i = 0;
    while i < n && is_blank(line[i]) {
        i += 1;
    }
    if i == n || !matches!(line[i], b'o' | b'O') {
        return Ok(None);
    }
    let start = i;
    i += 1;
    while i < n && is_blank(line[i]) {
        i += 1;
    }
    let name = if i < n && line[i] == b'<' {
        let Some(k) = line[i..].iter().position(|&b| b == b'>') else {
            return fail(
                start,
                n,
                "unclosed O-word name: 'o<' has no '>' on this line",
            );
        };
        let name: String = line[i + 1..i + k]
            .iter()
            .filter(|&&b| !is_blank(b))
            .map(|&b| b.to_ascii_lowercase() as char)
            .collect();
        if name.is_empty() || !name.bytes().all(|b| b.is_ascii_graphic()) {
            return fail(
                start,
                i + k + 1,
                "invalid O-word name: write o<name> with letters, digits and _",
            );
        }
        i += k + 1;
        format!("<{name}>")
    } else {
        let d = i;
        let mut digits = String::new();
        while i < n && (line[i].is_ascii_digit() || is_blank(line[i])) {
            if line[i].is_ascii_digit() {
                digits.push(line[i] as char);
            }
            i += 1;
        }
        if digits.is_empty() {
            return Ok(None);
        }
        let _ = d;
        let trimmed = digits.trim_start_matches('0');
        if trimmed.is_empty() {
            "0".to_string()
        } else {
            trimmed.to_string()
        }
    };
    while i < n && is_blank(line[i]) {
        i += 1;
    }
    let k0 = i;
    while i < n && line[i].is_ascii_alphabetic() {
        i += 1;
    }
    if i == k0 {
        // A program number (`O100` alone): not flow control.
        return Ok(None);
    }
    let word = String::from_utf8_lossy(&line[k0..i]).to_ascii_lowercase();
    let Some(&(_, kw)) = KEYWORDS.iter().find(|(k, _)| *k == word) else {
        if k0 + 1 == i {
            // `O1 G1 X1`: a misplaced program number, not a keyword.
            return Ok(None);
        }
        return fail(
            start,
            i,
            format!(
                "unknown O-word keyword '{word}': the keywords are {}",
                KEYWORDS.map(|(k, _)| k).join(" ")
            ),
        );
    };
    Ok(Some(OLine {
        name,
        kw,
        start,
        end: i,
    }))
}

/// What a loop is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum LoopKind {
    While,
    Do,
    Repeat,
}

/// An open `if` or loop.
#[derive(Debug, Clone)]
enum Block {
    If {
        name: String,
        /// A branch has run (the rest are skipped).
        taken: bool,
        line: usize,
    },
    Loop {
        name: String,
        kind: LoopKind,
        /// Index of the opener line (`while`, `do`, `repeat`) in the level's lines.
        opener: usize,
        /// Source line of the opener, for messages.
        line: usize,
        /// Iterations begun.
        iterations: u64,
        /// `repeat`: iterations still to run after this one.
        left: u64,
    },
}

/// The main program (level 0, lines from the file and its tape) or one call.
#[derive(Debug)]
struct Level {
    /// None for the main program.
    sub: Option<Arc<Sub>>,
    name: String,
    /// Index of the next line to run in the sub's lines, or in the tape for level 0 (at
    /// the tape's end, level 0 reads the file).
    pc: usize,
    blocks: Vec<Block>,
    /// The line of the call that made this level (0 for the main program).
    call_line: usize,
}

/// Where lines are going while they are not run.
#[derive(Debug)]
enum Mode {
    Run,
    /// Lines are passed over until an O-word of `name` (at `level`) with one of the
    /// keywords; `then_run` says whether that line is then run as usual.
    Skip {
        name: String,
        level: usize,
        until: &'static [Kw],
        then_run: bool,
    },
    /// Lines are collected into a subroutine's body until its `endsub`.
    Define {
        name: String,
        level: usize,
        file: Arc<str>,
        lines: Vec<SrcLine>,
        ahead: bool,
    },
}

/// A call waiting for its subroutine's definition further down the file.
#[derive(Debug)]
struct Ahead {
    name: String,
    args: Vec<f64>,
    /// Where the call was, for the message at the file's end.
    line: usize,
    /// A definition of another subroutine is being passed over.
    inside: Option<String>,
    found: Option<Vec<SrcLine>>,
}

/// Deepest nesting of calls (LinuxCNC's limit).
pub(crate) const MAX_CALL_DEPTH: usize = 9;

/// What the interpreter is to do with a line given to [`Control`].
#[derive(Debug, PartialEq)]
pub(crate) enum Step {
    /// Nothing (the line was passed over or kept).
    Skip,
    /// Interpret it as a block.
    Run,
    /// It is an O-word line to run: [`Control::run_oword`].
    OWord(OLine),
    /// A call begins: set `#1`.. to the arguments and open a local scope.
    Enter(Vec<f64>),
    /// A call ends, with the returned value if any.
    Leave(Option<f64>),
}

/// The control flow state.
#[derive(Debug)]
pub(crate) struct Control {
    subs: HashMap<String, Arc<Sub>>,
    levels: Vec<Level>,
    /// Level 0's lines kept while a loop of the main program is open, or read ahead.
    tape: Vec<SrcLine>,
    mode: Mode,
    ahead: Option<Ahead>,
    /// Most iterations of one loop before the program is refused.
    pub max_iterations: u64,
    pub path: Vec<PathBuf>,
    /// The file the main program comes from.
    file: Arc<str>,
}

impl Control {
    pub(crate) fn new(file: &str, path: Vec<PathBuf>, max_iterations: u64) -> Self {
        Control {
            subs: HashMap::new(),
            levels: vec![Level {
                sub: None,
                name: String::new(),
                pc: 0,
                blocks: Vec::new(),
                call_line: 0,
            }],
            tape: Vec::new(),
            mode: Mode::Run,
            ahead: None,
            max_iterations,
            path,
            file: Arc::from(file),
        }
    }

    /// Whether nothing is open: no block, call, definition or read-ahead (the fast path
    /// may take a line).
    #[inline]
    pub(crate) fn idle(&self) -> bool {
        self.levels.len() == 1
            && self.levels[0].blocks.is_empty()
            && matches!(self.mode, Mode::Run)
            && self.ahead.is_none()
            && self.tape.is_empty()
    }

    /// How deep in calls the line running now is (0: the main program).
    pub(crate) fn depth(&self) -> usize {
        self.levels.len() - 1
    }

    /// The line of the main program whose call is running now (0 outside any call).
    pub(crate) fn main_call_line(&self) -> usize {
        self.levels.get(1).map_or(0, |l| l.call_line)
    }

    /// The file of the line running now, when it is not the main program's.
    pub(crate) fn current_file(&self) -> Option<&str> {
        let level = self.levels.last()?;
        match &level.sub {
            Some(sub) if *sub.file != *self.file => Some(&sub.file),
            _ => None,
        }
    }

    /// The next kept line to run (a call's, or level 0's tape), advancing past it; None
    /// when the next line comes from the file.
    pub(crate) fn next_kept(&mut self) -> Option<SrcLine> {
        if self.ahead.is_some() {
            return None;
        }
        let top = self.levels.len() - 1;
        let level = &mut self.levels[top];
        match &level.sub {
            Some(sub) => {
                let line = match sub.lines.get(level.pc) {
                    Some(l) => l.clone(),
                    None => {
                        // The end of the body: as `endsub` (the body holds no endsub).
                        SrcLine {
                            no: sub.lines.last().map_or(0, |l| l.no + 1),
                            text: format!("o{} endsub", level.name).into_bytes().into(),
                        }
                    }
                };
                level.pc += 1;
                Some(line)
            }
            None => {
                let line = self.tape.get(level.pc)?.clone();
                level.pc += 1;
                Some(line)
            }
        }
    }

    /// Whether a kept line is waiting to run.
    pub(crate) fn has_kept(&self) -> bool {
        if self.ahead.is_some() {
            return false;
        }
        self.levels.len() > 1 || self.levels[0].pc < self.tape.len()
    }

    /// Takes a line read from the file: keeps it when it may run again or is read ahead,
    /// and says what to do with it now.
    pub(crate) fn file_line(&mut self, line: &[u8], no: usize) -> Result<Step, FlowError> {
        let o = scan(line)?;
        if let Some(ahead) = &mut self.ahead {
            self.tape.push(SrcLine {
                no,
                text: line.into(),
            });
            if let Some(o) = &o {
                match (&ahead.inside, &mut ahead.found, o.kw) {
                    (None, None, Kw::Sub) if o.name == ahead.name => {
                        ahead.found = Some(Vec::new());
                        return Ok(Step::Skip);
                    }
                    (None, Some(_), Kw::Endsub) if o.name == ahead.name => {
                        return Ok(self.found_ahead());
                    }
                    (None, None, Kw::Sub) => ahead.inside = Some(o.name.clone()),
                    (Some(n), None, Kw::Endsub) if *n == o.name => ahead.inside = None,
                    _ => {}
                }
            }
            if let Some(body) = &mut ahead.found {
                body.push(SrcLine {
                    no,
                    text: line.into(),
                });
            }
            return Ok(Step::Skip);
        }
        let looping = self.levels[0]
            .blocks
            .iter()
            .any(|b| matches!(b, Block::Loop { .. }));
        let opens_loop = matches!(
            &o,
            Some(OLine {
                kw: Kw::While | Kw::Do | Kw::Repeat,
                ..
            })
        );
        if self.levels.len() == 1 && (looping || opens_loop) {
            self.tape.push(SrcLine {
                no,
                text: line.into(),
            });
            self.levels[0].pc = self.tape.len();
        }
        self.step(line, no, o)
    }

    /// Says what to do with a kept line (from [`Control::next_kept`]).
    pub(crate) fn kept(&mut self, line: &[u8], no: usize) -> Result<Step, FlowError> {
        let o = scan(line)?;
        self.step(line, no, o)
    }

    fn step(&mut self, line: &[u8], no: usize, o: Option<OLine>) -> Result<Step, FlowError> {
        let depth = self.levels.len() - 1;
        match &mut self.mode {
            Mode::Run => Ok(match o {
                Some(o) => Step::OWord(o),
                None => Step::Run,
            }),
            Mode::Define {
                name, level, lines, ..
            } => {
                if let Some(o) = &o {
                    if o.kw == Kw::Endsub && o.name == *name && *level == depth {
                        self.define();
                        return Ok(Step::Skip);
                    }
                }
                lines.push(SrcLine {
                    no,
                    text: line.into(),
                });
                Ok(Step::Skip)
            }
            Mode::Skip {
                name,
                level,
                until,
                then_run,
            } => {
                let Some(o) = o else { return Ok(Step::Skip) };
                if o.name != *name || *level != depth || !until.contains(&o.kw) {
                    return Ok(Step::Skip);
                }
                let run = *then_run;
                self.mode = Mode::Run;
                if run {
                    return Ok(Step::OWord(o));
                }
                // The end of a skipped `if` or loop: it closes here.
                if matches!(o.kw, Kw::Endif) {
                    self.pop_block(&o.name);
                }
                Ok(Step::Skip)
            }
        }
    }

    fn pop_block(&mut self, name: &str) {
        let top = self.levels.len() - 1;
        let blocks = &mut self.levels[top].blocks;
        if let Some(k) = blocks.iter().rposition(|b| block_name(b) == name) {
            blocks.truncate(k);
        }
    }

    fn define(&mut self) {
        let mode = std::mem::replace(&mut self.mode, Mode::Run);
        if let Mode::Define {
            name,
            file,
            lines,
            ahead,
            ..
        } = mode
        {
            self.subs.insert(name, Arc::new(Sub { file, lines, ahead }));
        }
    }

    /// The read-ahead met the end of the definition it looked for: define it and make
    /// the call; the lines read ahead run after it.
    fn found_ahead(&mut self) -> Step {
        let Some(ahead) = self.ahead.take() else {
            return Step::Skip;
        };
        let sub = Arc::new(Sub {
            file: self.file.clone(),
            lines: ahead.found.unwrap_or_default(),
            ahead: true,
        });
        self.subs.insert(ahead.name.clone(), sub.clone());
        self.push_call(ahead.name, sub, ahead.line);
        Step::Enter(ahead.args)
    }

    fn push_call(&mut self, name: String, sub: Arc<Sub>, call_line: usize) {
        self.levels.push(Level {
            sub: Some(sub),
            name,
            pc: 0,
            blocks: Vec::new(),
            call_line,
        });
    }

    /// Level 0 forgets its tape once no loop is open and all of it has run.
    pub(crate) fn tidy(&mut self) {
        let l0 = &self.levels[0];
        if self.ahead.is_none()
            && l0.pc >= self.tape.len()
            && !l0.blocks.iter().any(|b| matches!(b, Block::Loop { .. }))
        {
            self.tape.clear();
            self.levels[0].pc = 0;
        }
    }

    /// Runs an O-word line (from [`Step::OWord`]); `eval(i)` evaluates the value at
    /// `line[i]` (a `[`) and returns it with the index past it.
    pub(crate) fn run_oword(
        &mut self,
        o: &OLine,
        line: &[u8],
        no: usize,
        eval: &mut dyn FnMut(usize) -> Result<(f64, usize), FlowError>,
    ) -> Result<Step, FlowError> {
        let a = OArgs {
            o,
            label: o.label(),
            values: arguments(line, o.end, eval)?,
            depth: self.levels.len() - 1,
            no,
        };
        match o.kw {
            Kw::Sub => self.o_sub(&a),
            Kw::Endsub | Kw::Return => self.o_leave(&a),
            Kw::Call => self.o_call(a),
            Kw::If => self.o_if(&a),
            Kw::Elseif | Kw::Else | Kw::Endif => self.o_else(&a),
            Kw::While | Kw::Do | Kw::Repeat => self.o_loop(&a),
            Kw::Endwhile | Kw::Endrepeat => self.o_end_loop(&a),
            Kw::Break | Kw::Continue => self.o_break(&a),
        }
    }

    /// `o… sub`: the lines up to its `endsub` are a definition, not run.
    fn o_sub(&mut self, a: &OArgs) -> Result<Step, FlowError> {
        let (o, label, depth) = (a.o, &a.label, a.depth);
        if self.subs.get(&o.name).is_some_and(|sub| sub.ahead) {
            return a.fail(format!(
                "{label} sub is met after a call already read ahead to it: LinuxCNC refuses this; move the definition before the call, or after the program's end (M2)"
            ));
        }
        let file = match &self.levels[depth].sub {
            Some(sub) => sub.file.clone(),
            None => self.file.clone(),
        };
        self.mode = Mode::Define {
            name: o.name.clone(),
            level: depth,
            file,
            lines: Vec::new(),
            ahead: false,
        };
        Ok(Step::Skip)
    }

    /// `o… endsub` / `o… return [value]`: back from the subroutine.
    fn o_leave(&mut self, a: &OArgs) -> Result<Step, FlowError> {
        let (o, label, depth) = (a.o, &a.label, a.depth);
        let what = if o.kw == Kw::Return {
            "return"
        } else {
            "endsub"
        };
        if depth == 0 {
            return a.fail(format!("{label} {what} outside a subroutine: it belongs between {label} sub and {label} endsub"));
        }
        if self.levels[depth].name != o.name {
            return a.fail(format!(
                "{label} {what} inside subroutine o{}: use o{} {what}",
                self.levels[depth].name, self.levels[depth].name
            ));
        }
        if a.values.len() > 1 {
            return a.fail(format!(
                "{label} {what} returns one [value], not {}",
                a.values.len()
            ));
        }
        self.levels.pop();
        Ok(Step::Leave(a.values.first().copied()))
    }

    /// `o… call [args]`: into a known subroutine (or one of a file `<name>.ngc` beside
    /// the program), or read ahead to find its definition.
    fn o_call(&mut self, a: OArgs) -> Result<Step, FlowError> {
        let (o, label) = (a.o, &a.label);
        if a.depth >= MAX_CALL_DEPTH {
            return a.fail(format!("{label} call nests calls more than {MAX_CALL_DEPTH} deep (LinuxCNC's limit): a subroutine calls itself without end?"));
        }
        let sub = match self.subs.get(&o.name) {
            Some(sub) => Some(sub.clone()),
            None => {
                let bare = o.name.trim_start_matches('<').trim_end_matches('>');
                match o
                    .name
                    .starts_with('<')
                    .then(|| load(&self.path, bare))
                    .transpose()
                {
                    Err(m) => return a.fail(m),
                    Ok(found) => found.flatten().map(|sub| {
                        let sub = Arc::new(sub);
                        self.subs.insert(o.name.clone(), sub.clone());
                        sub
                    }),
                }
            }
        };
        match sub {
            Some(sub) => {
                self.push_call(o.name.clone(), sub, a.no);
                Ok(Step::Enter(a.values))
            }
            None => {
                self.ahead = Some(Ahead {
                    name: o.name.clone(),
                    args: a.values,
                    line: a.no,
                    inside: None,
                    found: None,
                });
                Ok(Step::Skip)
            }
        }
    }

    /// `o… if [c]`: runs on, or skips to its `elseif`, `else` or `endif`.
    fn o_if(&mut self, a: &OArgs) -> Result<Step, FlowError> {
        let c = a.one("if")?;
        self.levels[a.depth].blocks.push(Block::If {
            name: a.o.name.clone(),
            taken: c != 0.0,
            line: a.no,
        });
        if c == 0.0 {
            self.mode = a.skip(&[Kw::Elseif, Kw::Else, Kw::Endif], true);
        }
        Ok(Step::Skip)
    }

    /// `o… elseif [c]`, `o… else`, `o… endif`.
    fn o_else(&mut self, a: &OArgs) -> Result<Step, FlowError> {
        let (o, label, depth) = (a.o, &a.label, a.depth);
        let what = match o.kw {
            Kw::Elseif => "elseif",
            Kw::Else => "else",
            _ => "endif",
        };
        let blocks = &mut self.levels[depth].blocks;
        let Some(Block::If { name, taken, .. }) = blocks.last_mut() else {
            return a.fail(format!("{label} {what} without {label} if"));
        };
        if *name != o.name {
            return a.fail(format!(
                "{label} {what} inside o{name} if: close o{name} first"
            ));
        }
        match o.kw {
            Kw::Endif => {
                blocks.pop();
            }
            _ if *taken => self.mode = a.skip(&[Kw::Endif], true),
            Kw::Else => *taken = true,
            _ => {
                if a.one("elseif")? != 0.0 {
                    if let Some(Block::If { taken, .. }) = self.levels[depth].blocks.last_mut() {
                        *taken = true;
                    }
                } else {
                    self.mode = a.skip(&[Kw::Elseif, Kw::Else, Kw::Endif], true);
                }
            }
        }
        Ok(Step::Skip)
    }

    /// `o… while [c]`, `o… do`, `o… repeat [n]`: a loop opens (or, for `while`, a
    /// do-loop's test or a while-loop's test again).
    fn o_loop(&mut self, a: &OArgs) -> Result<Step, FlowError> {
        let (o, label, depth) = (a.o, &a.label, a.depth);
        let here = self.levels[depth].pc - 1;
        let max = self.max_iterations;
        if o.kw == Kw::While {
            if let Some(step) = self.o_while_again(a, here)? {
                return Ok(step);
            }
        }
        let (kind, count) = match o.kw {
            Kw::While => (
                LoopKind::While,
                if a.one("while")? != 0.0 { 1.0 } else { 0.0 },
            ),
            Kw::Do => {
                if !a.values.is_empty() {
                    return a.fail(format!(
                        "{label} do takes no value: the test goes on its {label} while line"
                    ));
                }
                (LoopKind::Do, 1.0)
            }
            _ => (LoopKind::Repeat, a.one("repeat")?.round()),
        };
        if count < 1.0 {
            let end: &'static [Kw] = if kind == LoopKind::While {
                &[Kw::Endwhile]
            } else {
                &[Kw::Endrepeat]
            };
            self.mode = a.skip(end, false);
            return Ok(Step::Skip);
        }
        if count > max as f64 {
            return a.fail(endless(label, "repeat", a.no, max));
        }
        self.levels[depth].blocks.push(Block::Loop {
            name: o.name.clone(),
            kind,
            opener: here,
            line: a.no,
            iterations: 1,
            left: count as u64 - 1,
        });
        Ok(Step::Skip)
    }

    /// A `while` line (at `here`) that tests an open loop of its name: a do-loop's test,
    /// or a while-loop's test again. None: it opens a new loop.
    fn o_while_again(&mut self, a: &OArgs, here: usize) -> Result<Option<Step>, FlowError> {
        let depth = a.depth;
        let max = self.max_iterations;
        let Some(Block::Loop {
            name,
            kind,
            opener,
            line,
            ..
        }) = self.levels[depth].blocks.last()
        else {
            return Ok(None);
        };
        if !(*name == a.o.name && (*kind == LoopKind::Do || *opener == here)) {
            return Ok(None);
        }
        let (l, began, at) = (*line, *kind == LoopKind::Do, *opener);
        if a.one("while")? == 0.0 {
            self.levels[depth].blocks.pop();
            if !began {
                self.mode = a.skip(&[Kw::Endwhile], false);
            }
            return Ok(Some(Step::Skip));
        }
        let Some(Block::Loop { iterations, .. }) = self.levels[depth].blocks.last_mut() else {
            return Ok(Some(Step::Skip));
        };
        *iterations += 1;
        if *iterations > max {
            return a.fail(endless(
                &a.label,
                if began { "do" } else { "while" },
                l,
                max,
            ));
        }
        if began {
            self.levels[depth].pc = at + 1;
        }
        Ok(Some(Step::Skip))
    }

    /// `o… endwhile`, `o… endrepeat`: back to the loop's top, or out of it.
    fn o_end_loop(&mut self, a: &OArgs) -> Result<Step, FlowError> {
        let (o, label) = (a.o, &a.label);
        let (want, what) = if o.kw == Kw::Endwhile {
            (LoopKind::While, "while")
        } else {
            (LoopKind::Repeat, "repeat")
        };
        let max = self.max_iterations;
        let level = &mut self.levels[a.depth];
        match level.blocks.last_mut() {
            Some(Block::Loop {
                name,
                kind,
                opener,
                line,
                iterations,
                left,
            }) if *name == o.name && *kind == want => {
                if want == LoopKind::While {
                    level.pc = *opener;
                } else if *left > 0 {
                    *left -= 1;
                    *iterations += 1;
                    if *iterations > max {
                        return a.fail(endless(label, what, *line, max));
                    }
                    level.pc = *opener + 1;
                } else {
                    level.blocks.pop();
                }
                Ok(Step::Skip)
            }
            _ => a.fail(format!("{label} end{what} without {label} {what}")),
        }
    }

    /// `o… break`, `o… continue` in a while or do loop.
    fn o_break(&mut self, a: &OArgs) -> Result<Step, FlowError> {
        let (o, label) = (a.o, &a.label);
        let what = if o.kw == Kw::Break {
            "break"
        } else {
            "continue"
        };
        let level = &mut self.levels[a.depth];
        let Some(k) = level.blocks.iter().rposition(|b| block_name(b) == o.name) else {
            return a.fail(format!("{label} {what} outside a loop named {label}"));
        };
        let Block::Loop { kind, opener, .. } = level.blocks[k] else {
            return a.fail(format!(
                "{label} {what} names an if, not a while or do loop"
            ));
        };
        if kind == LoopKind::Repeat {
            return a.fail(format!("{label} {what} in a repeat loop: LinuxCNC allows {what} only in while and do loops"));
        }
        if o.kw == Kw::Break {
            level.blocks.truncate(k);
            self.mode = a.skip(
                if kind == LoopKind::While {
                    &[Kw::Endwhile]
                } else {
                    &[Kw::While]
                },
                false,
            );
        } else {
            level.blocks.truncate(k + 1);
            if kind == LoopKind::While {
                level.pc = opener;
            } else {
                self.mode = a.skip(&[Kw::While], true);
            }
        }
        Ok(Step::Skip)
    }

    /// At the end of the input: what is still open is an error (its line and message).
    pub(crate) fn finish(&self) -> Result<(), (usize, String)> {
        if let Some(a) = &self.ahead {
            let bare = a.name.trim_start_matches('<').trim_end_matches('>');
            let hint = if a.name.starts_with('<') {
                if self.path.is_empty() {
                    format!(" (no --subroutine-path given to look for {bare}.ngc)")
                } else {
                    format!(" nor {bare}.ngc on the subroutine path")
                }
            } else {
                String::new()
            };
            return Err((a.line, format!("o{} call: no subroutine o{} in this file{hint}; define it with o{} sub ... o{} endsub", a.name, a.name, a.name, a.name)));
        }
        if let Mode::Define { name, .. } = &self.mode {
            return Err((
                0,
                format!("o{name} sub has no o{name} endsub before the end of the file"),
            ));
        }
        if let Mode::Skip { name, until, .. } = &self.mode {
            let what = KEYWORDS
                .iter()
                .find(|(_, k)| until.contains(k))
                .map_or("end", |(w, _)| *w);
            return Err((
                0,
                format!("o{name}: the file ends before its o{name} {what}"),
            ));
        }
        if let Some(b) = self.levels[0].blocks.last() {
            let (name, what, line) = match b {
                Block::If { name, line, .. } => (name, "if ... endif", *line),
                Block::Loop {
                    name, kind, line, ..
                } => (
                    name,
                    match kind {
                        LoopKind::While => "while ... endwhile",
                        LoopKind::Do => "do ... while",
                        LoopKind::Repeat => "repeat ... endrepeat",
                    },
                    *line,
                ),
            };
            return Err((
                line,
                format!("o{name}: the file ends inside its {what}: close it"),
            ));
        }
        Ok(())
    }
}

/// The message for a loop over the iteration cap.
/// An O-word line being run: its words, its `[values]`, the level it runs at.
struct OArgs<'a> {
    o: &'a OLine,
    /// `o<name>` or `o123`, as messages name it.
    label: String,
    values: Vec<f64>,
    depth: usize,
    /// Its line number.
    no: usize,
}

impl OArgs<'_> {
    /// The line's one value (`what`: the keyword, for the message).
    fn one(&self, what: &str) -> Result<f64, FlowError> {
        let label = &self.label;
        match self.values.as_slice() {
            [v] => Ok(*v),
            [] => self.fail(format!(
                "{label} {what} without a value: write it in brackets, e.g. {label} {what} [1]"
            )),
            _ => self.fail(format!(
                "{label} {what} takes one [value], not {}",
                self.values.len()
            )),
        }
    }

    /// Skip the lines up to one of `until` of this name at this level (`then_run`: and
    /// run that one).
    fn skip(&self, until: &'static [Kw], then_run: bool) -> Mode {
        Mode::Skip {
            name: self.o.name.clone(),
            level: self.depth,
            until,
            then_run,
        }
    }

    /// An error at the O word.
    fn fail<T>(&self, message: impl Into<String>) -> Result<T, FlowError> {
        fail(self.o.start, self.o.end, message)
    }
}

fn endless(label: &str, what: &str, line: usize, max: u64) -> String {
    format!(
        "{label} {what} (line {line}) ran more than {max} iterations: it looks endless; fix its condition, or raise the cap with --max-loop-iterations"
    )
}

/// The `[value]`s after an O-word's keyword; only a comment may follow them.
fn arguments(
    line: &[u8],
    mut i: usize,
    eval: &mut dyn FnMut(usize) -> Result<(f64, usize), FlowError>,
) -> Result<Vec<f64>, FlowError> {
    let mut values = Vec::new();
    loop {
        while i < line.len() && is_blank(line[i]) {
            i += 1;
        }
        match line.get(i) {
            None | Some(b';') => return Ok(values),
            Some(b'(') => {
                if !line[i..].contains(&b')') {
                    return fail(i, i + 1, "unclosed comment: '(' has no ')' on this line");
                }
                let k = line[i..].iter().position(|&b| b == b')').unwrap_or(0);
                i += k + 1;
            }
            Some(b'[') => {
                if values.len() >= super::expr::ARGS {
                    return fail(
                        i,
                        i + 1,
                        format!(
                            "more than {} arguments: a call passes at most #1 to #{}",
                            super::expr::ARGS,
                            super::expr::ARGS
                        ),
                    );
                }
                let (v, next) = eval(i)?;
                values.push(v);
                i = next;
            }
            Some(_) => {
                return fail(
                    i,
                    line.len(),
                    "unexpected text after the O-word: only [values] and comments may follow it",
                )
            }
        }
    }
}

fn block_name(b: &Block) -> &str {
    match b {
        Block::If { name, .. } | Block::Loop { name, .. } => name,
    }
}

/// Reads the subroutine `name` (without its `<>`) from `name.ngc` in the first folder of
/// `path` that has it: the lines between its `o<name> sub` and `o<name> endsub`.
pub(crate) fn load(path: &[PathBuf], name: &str) -> Result<Option<Sub>, String> {
    for dir in path {
        let file = dir.join(format!("{name}.ngc"));
        if !file.is_file() {
            continue;
        }
        return read_sub_file(&file, name).map(Some);
    }
    Ok(None)
}

fn read_sub_file(file: &Path, name: &str) -> Result<Sub, String> {
    let shown = file.display().to_string();
    let src =
        std::fs::read(file).map_err(|e| format!("cannot read subroutine file {shown}: {e}"))?;
    let src = src.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(&src);
    let mut lines = Vec::new();
    let mut inside = false;
    let mut pos = 0;
    let mut no = 0;
    let want = format!("<{name}>");
    while pos < src.len() {
        let (end, next) = super::lex::next_line(src, pos);
        no += 1;
        let text = &src[pos..end];
        pos = next;
        let o = scan(text).map_err(|e| format!("{shown}:{no}: {}", e.message))?;
        match o {
            Some(o) if o.name == want && o.kw == Kw::Sub && !inside => inside = true,
            Some(o) if o.name == want && o.kw == Kw::Endsub && inside => {
                return Ok(Sub {
                    file: Arc::from(shown.as_str()),
                    lines,
                    ahead: false,
                })
            }
            _ if inside => lines.push(SrcLine {
                no,
                text: text.into(),
            }),
            _ => {}
        }
    }
    Err(if inside {
        format!("subroutine file {shown}: o<{name}> sub has no o<{name}> endsub")
    } else {
        format!("subroutine file {shown} does not define o<{name}> sub")
    })
}
