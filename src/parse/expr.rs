//! Parameters (`#1`, `#<depth>`, `#<_safe>`) and expressions (`[1 + #2 * SIN[30]]`), as
//! LinuxCNC's RS274NGC interpreter reads them.
//!
//! The semantics, each checked against LinuxCNC's `rs274`:
//! * Binary operators, from the tightest: `**`; `*` `/` `MOD`; `+` `-`; `EQ` `NE` `GT` `GE`
//!   `LT` `LE`; `AND` `OR` `XOR` (one level: `[1 OR 0 AND 0]` is 0). Every level is left
//!   associative (`[2 ** 3 ** 2]` is 64). A unary `-` or `+` binds tighter than any of them
//!   (`[-2 ** 2]` is 4).
//! * `EQ` and `NE` compare within 0.0001; `GT` `GE` `LT` `LE` exactly. Comparisons and
//!   logic give 1 or 0; logic takes any non-zero value as true.
//! * `a MOD b` is `fmod(a, b)`, made non-negative by adding `|b|` (`[-7 MOD 3]` is 2).
//! * Functions: `ABS ACOS ASIN ATAN COS EXP FIX FUP LN ROUND SIN SQRT TAN`, each followed
//!   by `[expression]`, `ATAN[y]/[x]` (the angle of the point (x, y)) and
//!   `EXISTS[#<name>]`. Angles are in degrees. `FIX` rounds down, `FUP` up, `ROUND` to the
//!   nearest with halves away from zero.
//! * Blanks are ignored everywhere, also inside numbers, names and operators (`E Q`).
//! * `#n` reads a numbered parameter n = 1 ..= 5601 (n may itself be `#m` or `[ ]`, and
//!   its fraction at most 0.0001 or above 0.9999); an unset one reads 0. `#1`-`#5399` can be
//!   written; the higher ones are read-only.
//! * `#<name>` is a named parameter; blanks in the name are dropped and case does not
//!   matter. A name starting with `_` is global, others are local to the subroutine
//!   call (or to the main program). Reading a name never assigned is an error.
//! * `#... = value` on a line takes effect after the whole line is read: every read on
//!   the line sees the values from before it, and of two assignments to one parameter
//!   the last wins.

use std::collections::HashMap;

/// The parameters that are machine state (positions, offsets, modes), read from and
/// written to the interpreter that owns that state.
pub(crate) trait MachineParams {
    /// A numbered parameter that is machine state (e.g. 5420 = X of the current
    /// position), or None when `n` is an ordinary stored parameter.
    fn numbered(&self, n: u32) -> Option<f64>;
    /// A predefined named parameter (`name` lower-case, blanks removed, with its leading
    /// `_`), or None when the name is not predefined.
    fn named(&self, name: &str) -> Option<f64>;
    /// Offers the write of a machine-state numbered parameter (1 ..= 5399); true when the
    /// machine took it, false to store it as an ordinary parameter.
    fn write(&mut self, n: u32, value: f64) -> bool;
}

/// An error in an expression or a parameter: the byte range of the offending text in the
/// line and what to say.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ExprError {
    pub start: usize,
    pub end: usize,
    pub message: String,
}

fn fail<T>(start: usize, end: usize, message: impl Into<String>) -> Result<T, ExprError> {
    Err(ExprError {
        start,
        end,
        message: message.into(),
    })
}

/// Highest numbered parameter that can be read.
pub(crate) const MAX_READ: u32 = 5601;
/// Highest numbered parameter that can be written.
pub(crate) const MAX_WRITE: u32 = 5399;
/// How close to an integer a parameter number must be (LinuxCNC's tolerance, see [`index`]).
const INTEGER_TOLERANCE: f64 = 1e-4;
/// How close two values must be for `EQ` (LinuxCNC's tolerance).
const EQUAL_TOLERANCE: f64 = 1e-4;
/// Deepest nesting of brackets and parameter references in one value.
const MAX_DEPTH: usize = 200;

/// Where an assignment goes.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Target {
    Numbered(u32),
    Named(String),
}

/// A `(DEBUG,`, `(PRINT,` or `(MSG,` comment of the current line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum MessageKind {
    Debug,
    Print,
    Msg,
}

impl MessageKind {
    pub(crate) fn name(self) -> &'static str {
        match self {
            MessageKind::Debug => "DEBUG",
            MessageKind::Print => "PRINT",
            MessageKind::Msg => "MSG",
        }
    }
}

/// One subroutine call's own parameters.
#[derive(Debug, Default)]
struct Frame {
    /// The caller's `#1`-`#30`, put back on return.
    saved: Vec<f64>,
    locals: HashMap<String, f64>,
}

/// The parameter store: numbered, named local (per call) and named global parameters, and
/// what the current line assigns and prints.
#[derive(Debug)]
pub(crate) struct Params {
    numbered: Vec<f64>,
    globals: HashMap<String, f64>,
    frames: Vec<Frame>,
    /// Assignments read on the current line, applied by [`Params::commit`].
    pub pending: Vec<(Target, f64)>,
    /// Message comments on the current line: kind and byte range of the text after the
    /// comma.
    pub messages: Vec<(MessageKind, usize, usize)>,
}

impl Default for Params {
    fn default() -> Self {
        // The value a subroutine returned, and whether it returned one: set by calls.
        let globals = [("_value", 0.0), ("_value_returned", 0.0)]
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect();
        Params {
            numbered: vec![0.0; MAX_READ as usize + 1],
            globals,
            frames: vec![Frame::default()],
            pending: Vec::new(),
            messages: Vec::new(),
        }
    }
}

/// Number of argument parameters of a call (`#1`-`#30`).
pub(crate) const ARGS: usize = 30;

impl Params {
    /// The stored value of numbered parameter `n` (1 ..= [`MAX_READ`]).
    pub(crate) fn get(&self, n: u32) -> f64 {
        self.numbered[n as usize]
    }

    /// Sets numbered parameter `n` (1 ..= [`MAX_READ`]) in the store.
    pub(crate) fn set(&mut self, n: u32, v: f64) {
        self.numbered[n as usize] = v;
    }

    /// A named parameter as stored (local of the current call, or global), if set.
    fn named(&self, name: &str) -> Option<f64> {
        if name.starts_with('_') {
            self.globals.get(name).copied()
        } else {
            self.frames.last().and_then(|f| f.locals.get(name).copied())
        }
    }

    /// Sets a named parameter as stored.
    pub(crate) fn set_named(&mut self, name: &str, v: f64) {
        if name.starts_with('_') {
            self.globals.insert(name.to_string(), v);
        } else if let Some(f) = self.frames.last_mut() {
            f.locals.insert(name.to_string(), v);
        }
    }

    /// Enters a subroutine call: saves `#1`-`#30`, sets them to `args` (the rest 0) and
    /// opens a new scope of named locals.
    pub(crate) fn enter(&mut self, args: &[f64]) {
        let saved = self.numbered[1..=ARGS].to_vec();
        for (k, v) in self.numbered[1..=ARGS].iter_mut().enumerate() {
            *v = args.get(k).copied().unwrap_or(0.0);
        }
        self.frames.push(Frame {
            saved,
            locals: HashMap::new(),
        });
    }

    /// Leaves a subroutine call: puts the caller's `#1`-`#30` and locals back.
    pub(crate) fn leave(&mut self) {
        if self.frames.len() > 1 {
            if let Some(f) = self.frames.pop() {
                self.numbered[1..=ARGS].copy_from_slice(&f.saved);
            }
        }
    }

    /// Applies the current line's assignments, in order (so the last one to a parameter
    /// wins); numbered machine-state parameters are offered to `machine` first.
    pub(crate) fn commit(&mut self, machine: &mut dyn MachineParams) {
        let pending = std::mem::take(&mut self.pending);
        for (t, v) in &pending {
            match t {
                Target::Numbered(n) => {
                    if !machine.write(*n, *v) {
                        self.set(*n, *v);
                    }
                }
                Target::Named(name) => self.set_named(name, *v),
            }
        }
        self.pending = pending;
        self.pending.clear();
    }
}

/// What an expression reads: the store and the machine's state.
pub(crate) struct Ctx<'p> {
    pub params: &'p mut Params,
    pub machine: &'p dyn MachineParams,
}

/// A reader of one value over a line, skipping blanks.
struct Cursor<'l, 'c, 'p> {
    line: &'l [u8],
    i: usize,
    ctx: &'c Ctx<'p>,
    depth: usize,
}

#[inline]
fn is_blank(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | 0x0b | 0x0c)
}

/// A binary operator and its precedence (higher binds tighter).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Op {
    Pow,
    Mul,
    Div,
    Mod,
    Add,
    Sub,
    Eq,
    Ne,
    Gt,
    Ge,
    Lt,
    Le,
    And,
    Or,
    Xor,
}

impl Op {
    fn precedence(self) -> u8 {
        match self {
            Op::Pow => 6,
            Op::Mul | Op::Div | Op::Mod => 5,
            Op::Add | Op::Sub => 4,
            Op::Eq | Op::Ne | Op::Gt | Op::Ge | Op::Lt | Op::Le => 3,
            Op::And | Op::Or | Op::Xor => 2,
        }
    }
}

/// The functions of one argument.
const FUNCTIONS: [&str; 14] = [
    "ABS", "ACOS", "ASIN", "ATAN", "COS", "EXP", "EXISTS", "FIX", "FUP", "LN", "ROUND", "SIN",
    "SQRT", "TAN",
];

const OPERATOR_NAMES: &str = "** * / MOD + - EQ NE GT GE LT LE AND OR XOR";

impl<'l, 'c, 'p> Cursor<'l, 'c, 'p> {
    /// The next non-blank byte (the cursor moved onto it), if any.
    fn peek(&mut self) -> Option<u8> {
        while self.i < self.line.len() && is_blank(self.line[self.i]) {
            self.i += 1;
        }
        self.line.get(self.i).copied()
    }

    /// Reads the letters of a name (blanks inside skipped), upper-cased, with its byte range.
    fn letters(&mut self) -> (String, usize, usize) {
        let start = self.i;
        let mut s = String::new();
        let mut end = start;
        while let Some(b) = self.peek() {
            if !b.is_ascii_alphabetic() || s.len() > 16 {
                break;
            }
            s.push(b.to_ascii_uppercase() as char);
            self.i += 1;
            end = self.i;
        }
        (s, start, end)
    }

    fn deeper(&mut self, at: usize) -> Result<(), ExprError> {
        self.depth += 1;
        if self.depth > MAX_DEPTH {
            return fail(
                at,
                at + 1,
                format!("expression nested more than {MAX_DEPTH} deep: simplify it"),
            );
        }
        Ok(())
    }

    /// `[ expression ]`, the cursor on the `[`.
    fn bracketed(&mut self) -> Result<f64, ExprError> {
        let open = self.i;
        self.deeper(open)?;
        self.i += 1;
        let v = self.expression(open)?;
        match self.peek() {
            Some(b']') => {
                self.i += 1;
                self.depth -= 1;
                Ok(v)
            }
            Some(b) => fail(
                self.i,
                self.i + 1,
                format!(
                    "unexpected '{}' in an expression: expected an operator ({OPERATOR_NAMES}) or ']'",
                    printable(b)
                ),
            ),
            None => fail(
                open,
                self.line.len(),
                "unclosed expression: '[' has no matching ']' on this line",
            ),
        }
    }

    /// A whole expression up to (not including) its closing `]`.
    fn expression(&mut self, open: usize) -> Result<f64, ExprError> {
        // Operator-precedence parsing with a value stack and an operator stack; every
        // level is left associative, so an operator reduces all before it of at least its
        // precedence.
        let mut values: Vec<f64> = vec![self.value(open)?];
        let mut ops: Vec<(Op, usize, usize)> = Vec::new();
        while let Some(op) = self.operator()? {
            while let Some(&(top, s, e)) = ops.last() {
                if top.precedence() < op.0.precedence() {
                    break;
                }
                ops.pop();
                reduce(&mut values, top, s, e, self.line)?;
            }
            ops.push(op);
            values.push(self.value(open)?);
        }
        while let Some((top, s, e)) = ops.pop() {
            reduce(&mut values, top, s, e, self.line)?;
        }
        Ok(values.pop().unwrap_or(0.0))
    }

    /// The binary operator at the cursor, or None before `]` or the line's end.
    fn operator(&mut self) -> Result<Option<(Op, usize, usize)>, ExprError> {
        let start = self.i;
        let Some(b) = self.peek() else {
            return Ok(None);
        };
        let start = start.max(self.i);
        let one = |op| Ok(Some((op, start, start + 1)));
        match b {
            b']' => Ok(None),
            b'*' => {
                self.i += 1;
                if self.peek() == Some(b'*') {
                    self.i += 1;
                    return Ok(Some((Op::Pow, start, self.i)));
                }
                one(Op::Mul)
            }
            b'/' => {
                self.i += 1;
                one(Op::Div)
            }
            b'+' => {
                self.i += 1;
                one(Op::Add)
            }
            b'-' => {
                self.i += 1;
                one(Op::Sub)
            }
            b'a'..=b'z' | b'A'..=b'Z' => {
                let (name, s, e) = self.letters();
                let op = match name.as_str() {
                    "MOD" => Op::Mod,
                    "EQ" => Op::Eq,
                    "NE" => Op::Ne,
                    "GT" => Op::Gt,
                    "GE" => Op::Ge,
                    "LT" => Op::Lt,
                    "LE" => Op::Le,
                    "AND" => Op::And,
                    "OR" => Op::Or,
                    "XOR" => Op::Xor,
                    _ => {
                        return fail(
                            s,
                            e,
                            format!(
                                "unknown operator {name}: the binary operators are {OPERATOR_NAMES}"
                            ),
                        )
                    }
                };
                Ok(Some((op, s, e)))
            }
            _ => fail(
                self.i,
                self.i + 1,
                format!(
                    "unexpected '{}' in an expression: expected an operator ({OPERATOR_NAMES}) or ']'",
                    printable(b)
                ),
            ),
        }
    }

    /// One operand: a number, `[ ]`, `#` parameter, function, or a signed operand.
    fn value(&mut self, open: usize) -> Result<f64, ExprError> {
        let Some(b) = self.peek() else {
            return fail(
                open,
                self.line.len(),
                "unclosed expression: '[' has no matching ']' on this line",
            );
        };
        match b {
            b'[' => self.bracketed(),
            b'#' => self.parameter(),
            b'-' | b'+' => {
                let at = self.i;
                self.deeper(at)?;
                self.i += 1;
                let v = self.value(open)?;
                self.depth -= 1;
                Ok(if b == b'-' { -v } else { v })
            }
            b'0'..=b'9' | b'.' => self.number(),
            b'a'..=b'z' | b'A'..=b'Z' => self.function(),
            b']' => fail(
                self.i,
                self.i + 1,
                "missing value before ']': write a number, parameter or [expression] here",
            ),
            _ => fail(
                self.i,
                self.i + 1,
                format!(
                    "unexpected '{}' where a value is expected: write a number, #parameter, [expression] or function",
                    printable(b)
                ),
            ),
        }
    }

    /// Digits with at most one point, blanks allowed between them.
    fn number(&mut self) -> Result<f64, ExprError> {
        let start = self.i;
        let mut text = String::new();
        let mut end = start;
        while let Some(b) = self.peek() {
            if !(b.is_ascii_digit() || b == b'.') || text.len() > 400 {
                break;
            }
            text.push(b as char);
            self.i += 1;
            end = self.i;
        }
        let points = text.bytes().filter(|&b| b == b'.').count();
        if points > 1 || text == "." {
            return fail(
                start,
                end,
                format!("malformed number {text}: write digits with at most one decimal point"),
            );
        }
        match text.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => fail(start, end, format!("malformed number {text}")),
        }
    }

    /// A function name and its bracketed argument(s).
    fn function(&mut self) -> Result<f64, ExprError> {
        let (name, s, e) = self.letters();
        if !FUNCTIONS.contains(&name.as_str()) {
            return fail(
                s,
                e,
                format!(
                    "unknown function {name}: the functions are {} (each followed by [ ]), and ATAN[y]/[x]",
                    FUNCTIONS.join(" ")
                ),
            );
        }
        if self.peek() != Some(b'[') {
            return fail(
                s,
                self.i.max(e),
                format!("{name} without '[': write its argument in brackets, e.g. {name}[1]"),
            );
        }
        if name == "EXISTS" {
            return self.exists(s);
        }
        let arg_at = self.i;
        let x = self.bracketed()?;
        let arg_end = self.i;
        let span = |msg: String| fail::<f64>(s, arg_end, msg);
        let deg = std::f64::consts::PI / 180.0;
        let v = match name.as_str() {
            "ABS" => x.abs(),
            "ACOS" | "ASIN" => {
                if !(-1.0..=1.0).contains(&x) {
                    return span(format!(
                        "argument of {name} out of range: {} is not within -1 ..= 1",
                        fmt6(x)
                    ));
                }
                if name == "ACOS" {
                    x.acos() / deg
                } else {
                    x.asin() / deg
                }
            }
            "ATAN" => {
                if self.peek() != Some(b'/') {
                    return fail(
                        s,
                        self.i.max(arg_end),
                        "ATAN needs two arguments: write ATAN[y]/[x] (the angle of the point x, y, in degrees)",
                    );
                }
                self.i += 1;
                if self.peek() != Some(b'[') {
                    return fail(
                        s,
                        self.i.max(arg_end),
                        "ATAN[y]/ without '[': write the second argument in brackets, ATAN[y]/[x]",
                    );
                }
                let y = x;
                let x = self.bracketed()?;
                y.atan2(x) / deg
            }
            "COS" => (x * deg).cos(),
            "SIN" => (x * deg).sin(),
            "TAN" => (x * deg).tan(),
            "EXP" => x.exp(),
            "FIX" => x.floor(),
            "FUP" => x.ceil(),
            "ROUND" => x.round(),
            "LN" => {
                if x <= 0.0 {
                    return span(format!("argument of LN must be positive, is {}", fmt6(x)));
                }
                x.ln()
            }
            "SQRT" => {
                if x < 0.0 {
                    return span(format!(
                        "square root of a negative number: the argument of SQRT is {}",
                        fmt6(x)
                    ));
                }
                x.sqrt()
            }
            _ => return fail(s, arg_at, format!("unknown function {name}")),
        };
        let end = self.i;
        finite(v, s, end, &name)
    }

    /// `EXISTS[#<name>]`, the cursor on the `[`.
    fn exists(&mut self, s: usize) -> Result<f64, ExprError> {
        self.i += 1;
        if self.peek() != Some(b'#') {
            return fail(
                s,
                self.i + 1,
                "EXISTS takes a parameter: write EXISTS[#<name>]",
            );
        }
        self.i += 1;
        let v = if self.peek() == Some(b'<') {
            let (name, _, _) = self.name()?;
            name.starts_with('_') && self.ctx.machine.named(&name).is_some()
                || self.ctx.params.named(&name).is_some()
        } else {
            // A numbered parameter always exists (after checking its number).
            self.number_ref(s)?;
            true
        };
        if self.peek() != Some(b']') {
            return fail(s, self.i + 1, "EXISTS[#<name>] is missing its ']'");
        }
        self.i += 1;
        Ok(f64::from(u8::from(v)))
    }

    /// `#<name>`'s name, the cursor on the `<`: lower-cased, blanks removed.
    fn name(&mut self) -> Result<(String, usize, usize), ExprError> {
        let open = self.i;
        let Some(k) = self.line[open..].iter().position(|&b| b == b'>') else {
            return fail(
                open,
                self.line.len(),
                "unclosed parameter name: '#<' has no '>' on this line",
            );
        };
        let close = open + k;
        let raw = &self.line[open + 1..close];
        let mut name = String::with_capacity(raw.len());
        for &b in raw {
            if is_blank(b) {
                continue;
            }
            if !b.is_ascii_graphic() || b == b'<' || b == b'#' || b == b'[' || b == b']' {
                return fail(
                    open,
                    close + 1,
                    "invalid character in a parameter name: a name is letters, digits and _",
                );
            }
            name.push(b.to_ascii_lowercase() as char);
        }
        if name.is_empty() {
            return fail(
                open - 1,
                close + 1,
                "empty parameter name #<>: write a name",
            );
        }
        self.i = close + 1;
        Ok((name, open - 1, close + 1))
    }

    /// A `#` reference's number (after the `#`): an integer, `[ ]` or another `#`.
    fn number_ref(&mut self, hash: usize) -> Result<u32, ExprError> {
        self.deeper(hash)?;
        let v = match self.peek() {
            Some(b'[') => self.bracketed()?,
            Some(b'#') => self.parameter()?,
            Some(b'0'..=b'9' | b'.') => self.number()?,
            _ => {
                return fail(
                    hash,
                    self.i.max(hash + 1),
                    "'#' without a parameter: write #1, #<name> or #[expression]",
                )
            }
        };
        self.depth -= 1;
        let end = self.i;
        index(v, hash, end, MAX_READ)
    }

    /// A parameter's value, the cursor on the `#`.
    fn parameter(&mut self) -> Result<f64, ExprError> {
        let hash = self.i;
        self.i += 1;
        if self.peek() == Some(b'<') {
            let (name, s, e) = self.name()?;
            if name.starts_with('_') {
                if let Some(v) = self.ctx.machine.named(&name) {
                    return Ok(v);
                }
            }
            return match self.ctx.params.named(&name) {
                Some(v) => Ok(v),
                None => fail(
                    s,
                    e,
                    format!(
                        "named parameter #<{name}> is not defined: assign it first (#<{name}> = ...); a name without a leading _ is local to its subroutine"
                    ),
                ),
            };
        }
        let n = self.number_ref(hash)?;
        Ok(self
            .ctx
            .machine
            .numbered(n)
            .unwrap_or_else(|| self.ctx.params.get(n)))
    }
}

/// A parameter number from its value, as LinuxCNC rounds it: a fraction above 0.9999
/// rounds up, one of at most 0.0001 down, any other is an error; then 1 ..= `max`.
fn index(v: f64, start: usize, end: usize, max: u32) -> Result<u32, ExprError> {
    let floor = v.floor();
    let frac = v - floor;
    let r = if frac > 1.0 - INTEGER_TOLERANCE {
        floor + 1.0
    } else if frac > INTEGER_TOLERANCE {
        return fail(
            start,
            end,
            format!("parameter number {} is not an integer", fmt6(v)),
        );
    } else {
        floor
    };
    if !(1.0..=f64::from(max)).contains(&r) {
        return fail(
            start,
            end,
            format!(
                "parameter number {} out of range: numbered parameters are #1 to #{max}",
                fmt6(r)
            ),
        );
    }
    Ok(r as u32)
}

fn finite(v: f64, start: usize, end: usize, what: &str) -> Result<f64, ExprError> {
    if v.is_finite() {
        Ok(v)
    } else {
        fail(
            start,
            end,
            format!(
                "{what} gives {}: the result is not a finite number",
                if v.is_nan() {
                    "not a number"
                } else {
                    "infinity"
                }
            ),
        )
    }
}

fn truth(b: bool) -> f64 {
    f64::from(u8::from(b))
}

/// Applies `op` to the two top values.
fn reduce(values: &mut Vec<f64>, op: Op, s: usize, e: usize, line: &[u8]) -> Result<(), ExprError> {
    let (Some(b), Some(a)) = (values.pop(), values.pop()) else {
        return fail(s, e, "operator without operands");
    };
    let name = String::from_utf8_lossy(&line[s..e]).to_ascii_uppercase();
    let v = match op {
        Op::Pow => {
            if a < 0.0 && b.fract() != 0.0 {
                return fail(
                    s,
                    e,
                    format!(
                        "negative number {} raised to the non-integer power {}: the result is not real",
                        fmt6(a),
                        fmt6(b)
                    ),
                );
            }
            a.powf(b)
        }
        Op::Mul => a * b,
        Op::Div => {
            if b == 0.0 {
                return fail(s, e, "division by zero: the divisor of '/' is 0");
            }
            a / b
        }
        Op::Mod => {
            if b == 0.0 {
                return fail(s, e, "MOD by zero: the right operand of MOD is 0");
            }
            let r = a % b;
            if r < 0.0 {
                r + b.abs()
            } else {
                r
            }
        }
        Op::Add => a + b,
        Op::Sub => a - b,
        Op::Eq => truth((a - b).abs() < EQUAL_TOLERANCE),
        Op::Ne => truth((a - b).abs() >= EQUAL_TOLERANCE),
        Op::Gt => truth(a > b),
        Op::Ge => truth(a >= b),
        Op::Lt => truth(a < b),
        Op::Le => truth(a <= b),
        Op::And => truth(a != 0.0 && b != 0.0),
        Op::Or => truth(a != 0.0 || b != 0.0),
        Op::Xor => truth((a != 0.0) != (b != 0.0)),
    };
    values.push(finite(v, s, e, &name)?);
    Ok(())
}

fn printable(b: u8) -> char {
    if b.is_ascii_graphic() {
        b as char
    } else {
        '?'
    }
}

/// A value as LinuxCNC prints it in messages (`%f`: six decimals).
pub(crate) fn fmt6(v: f64) -> String {
    format!("{v:.6}")
}

/// Reads the value at `line[i]` (a `#` parameter, a `[ ]` expression, or either after
/// unary signs) and returns it with the index just past it.
pub(crate) fn value_at(line: &[u8], i: usize, ctx: &Ctx) -> Result<(f64, usize), ExprError> {
    let mut c = Cursor {
        line,
        i,
        ctx,
        depth: 0,
    };
    let v = c.value(i)?;
    Ok((v, c.i))
}

/// Reads the assignment `#... = value` at `line[i]` (the `#`), records it in
/// `ctx.params.pending` and returns the index just past it.
pub(crate) fn assignment_at(line: &[u8], i: usize, ctx: &mut Ctx) -> Result<usize, ExprError> {
    let (target, start, end, value_start) = {
        let mut c = Cursor {
            line,
            i: i + 1,
            ctx: &*ctx,
            depth: 0,
        };
        let target = if c.peek() == Some(b'<') {
            let (name, s, e) = c.name()?;
            if name.starts_with('_') && c.ctx.machine.named(&name).is_some() {
                return fail(
                    s,
                    e,
                    format!("#<{name}> is a read-only parameter of the machine's state: use another name"),
                );
            }
            Target::Named(name)
        } else {
            let n = c.number_ref(i)?;
            if n > MAX_WRITE {
                return fail(
                    i,
                    c.i,
                    format!("parameter #{n} is read-only: only #1 to #{MAX_WRITE} can be assigned"),
                );
            }
            Target::Numbered(n)
        };
        let end = c.i;
        if c.peek() != Some(b'=') {
            return fail(
                i,
                end,
                format!(
                    "parameter {} without '=': write {} = value to assign it",
                    String::from_utf8_lossy(&line[i..end]).trim(),
                    String::from_utf8_lossy(&line[i..end]).trim()
                ),
            );
        }
        c.i += 1;
        if c.peek().is_none() {
            return fail(
                i,
                c.i,
                "assignment without a value: write a value after '='",
            );
        }
        (target, i, end, c.i)
    };
    let _ = (start, end);
    let (v, next) = value_at(line, value_start, ctx)?;
    ctx.params.pending.push((target, v));
    Ok(next)
}

/// The kind of a message comment and the start of its text, for the comment whose text
/// (between the parentheses) is `text`: `DEBUG,` `PRINT,` or `MSG,` after blanks, any case.
pub(crate) fn message_kind(text: &[u8]) -> Option<(MessageKind, usize)> {
    let lead = text.iter().take_while(|&&b| is_blank(b)).count();
    let rest = &text[lead..];
    for (word, kind) in [
        (&b"DEBUG,"[..], MessageKind::Debug),
        (b"PRINT,", MessageKind::Print),
        (b"MSG,", MessageKind::Msg),
    ] {
        if rest.len() >= word.len() && rest[..word.len()].eq_ignore_ascii_case(word) {
            return Some((kind, lead + word.len()));
        }
    }
    None
}

/// A `DEBUG`/`PRINT` text with its parameters substituted, as LinuxCNC prints it: `#n`
/// (digits only) and `#<name>` become their values with six decimals, or `######` when
/// unset or out of range.
pub(crate) fn substitute(text: &[u8], ctx: &Ctx) -> String {
    let mut out = String::with_capacity(text.len() + 16);
    let mut i = 0;
    while i < text.len() {
        if text[i] == b'#' {
            let digits = text[i + 1..]
                .iter()
                .take_while(|b| b.is_ascii_digit())
                .count();
            if digits > 0 {
                let n: f64 = String::from_utf8_lossy(&text[i + 1..i + 1 + digits])
                    .parse()
                    .unwrap_or(0.0);
                if (1.0..=f64::from(MAX_READ)).contains(&n) {
                    let n = n as u32;
                    let v = ctx.machine.numbered(n).unwrap_or_else(|| ctx.params.get(n));
                    out.push_str(&fmt6(v));
                } else {
                    out.push_str("######");
                }
                i += 1 + digits;
                continue;
            }
            if text.get(i + 1) == Some(&b'<') {
                if let Some(k) = text[i + 2..].iter().position(|&b| b == b'>') {
                    let name: String = text[i + 2..i + 2 + k]
                        .iter()
                        .filter(|&&b| !is_blank(b))
                        .map(|&b| b.to_ascii_lowercase() as char)
                        .collect();
                    let v = if name.starts_with('_') {
                        ctx.machine.named(&name)
                    } else {
                        None
                    }
                    .or_else(|| ctx.params.named(&name));
                    match v {
                        Some(v) => out.push_str(&fmt6(v)),
                        None => out.push_str("######"),
                    }
                    i += 3 + k;
                    continue;
                }
            }
        }
        // Copy one character (the text may hold any bytes).
        let len = match text[i] {
            0xf0..=0xff => 4,
            0xe0..=0xef => 3,
            0xc0..=0xdf => 2,
            _ => 1,
        }
        .min(text.len() - i);
        out.push_str(&String::from_utf8_lossy(&text[i..i + len]));
        i += len;
    }
    out
}

/// Runs `f` with fresh parameters and no machine state (every machine parameter reads as
/// an ordinary one), for tests.
#[cfg(test)]
pub(crate) fn offline<T>(f: impl FnOnce(&mut Ctx) -> T) -> T {
    struct Offline;
    impl MachineParams for Offline {
        fn numbered(&self, _: u32) -> Option<f64> {
            None
        }
        fn named(&self, _: &str) -> Option<f64> {
            None
        }
        fn write(&mut self, _: u32, _: f64) -> bool {
            false
        }
    }
    let mut params = Params::default();
    f(&mut Ctx {
        params: &mut params,
        machine: &Offline,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A machine with X at 12.5 and nothing else.
    struct Machine;

    impl MachineParams for Machine {
        fn numbered(&self, n: u32) -> Option<f64> {
            (n == 5420).then_some(12.5)
        }
        fn named(&self, name: &str) -> Option<f64> {
            (name == "_x").then_some(12.5)
        }
        fn write(&mut self, _: u32, _: f64) -> bool {
            false
        }
    }

    fn eval_with(params: &mut Params, text: &str) -> Result<f64, ExprError> {
        let ctx = Ctx {
            params,
            machine: &Machine,
        };
        let (v, end) = value_at(text.as_bytes(), 0, &ctx)?;
        assert_eq!(end, text.len(), "{text}");
        Ok(v)
    }

    fn eval(text: &str) -> f64 {
        eval_with(&mut Params::default(), text).unwrap_or_else(|e| panic!("{text}: {e:?}"))
    }

    fn err(text: &str) -> ExprError {
        eval_with(&mut Params::default(), text).expect_err(text)
    }

    // Every expected value below is what LinuxCNC 2.9's rs274 printed for the same
    // expression (tests/data/ngc/expr-operators.ngc runs them through it).
    #[test]
    fn precedence_and_associativity_as_rs274() {
        assert_eq!(eval("[2 + 3 * 4 ** 2]"), 50.0);
        assert!((eval("[1 + 2 - 3 * 4 / 5 MOD 3]") - 0.6).abs() < 1e-12);
        assert_eq!(eval("[-2 ** 2]"), 4.0);
        assert_eq!(eval("[2 ** 3 ** 2]"), 64.0);
        assert_eq!(eval("[1 LT 2 AND 3 GT 2]"), 1.0);
        assert_eq!(eval("[1 + 2 EQ 3]"), 1.0);
        assert_eq!(eval("[5 - -3]"), 8.0);
        assert_eq!(eval("[2 * -3 ** 2]"), 18.0);
        assert_eq!(eval("[1 OR 0 AND 0]"), 0.0);
        assert_eq!(eval("[1 XOR 1 EQ 0]"), 1.0);
        assert_eq!(eval("[1 GT 2 + 3]"), 0.0);
        assert_eq!(eval("[3 EQ 3 EQ 1]"), 1.0);
        assert_eq!(eval("[- - 2]"), 2.0);
        assert_eq!(eval("[-[2]]"), -2.0);
        assert_eq!(eval("[+2]"), 2.0);
        assert_eq!(eval("[ 1 E Q 1]"), 1.0);
        assert_eq!(eval("[1 1]"), 11.0);
        assert_eq!(eval("[.5]"), 0.5);
        assert_eq!(eval("[1.]"), 1.0);
        assert_eq!(eval("[1 and 2]"), 1.0);
        assert_eq!(eval("[1 mod 2]"), 1.0);
    }

    #[test]
    fn modulo_and_rounding_as_rs274() {
        assert_eq!(eval("[7 MOD -3]"), 1.0);
        assert_eq!(eval("[-7 MOD 3]"), 2.0);
        assert!((eval("[2 MOD 0.7]") - 0.6).abs() < 1e-12);
        assert_eq!(eval("[FIX[-2.5]]"), -3.0);
        assert_eq!(eval("[FUP[-2.5]]"), -2.0);
        assert_eq!(eval("[ROUND[2.5]]"), 3.0);
        assert_eq!(eval("[ROUND[-2.5]]"), -3.0);
        assert_eq!(eval("[FIX[2.0000001]]"), 2.0);
        assert_eq!(eval("[0 ** 0]"), 1.0);
        assert_eq!(eval("[[0 - 2] ** 2]"), 4.0);
    }

    #[test]
    fn comparisons_use_linuxcnc_tolerances() {
        assert_eq!(eval("[1.5 EQ 1.5000000001]"), 1.0);
        assert_eq!(eval("[1 EQ 1.0001]"), 1.0);
        assert_eq!(eval("[1 EQ 0.9999]"), 1.0);
        assert_eq!(eval("[1 EQ 1.00011]"), 0.0);
        assert_eq!(eval("[1 NE 1.00001]"), 0.0);
        assert_eq!(eval("[1 GE 1.00001]"), 0.0);
        assert_eq!(eval("[1 LE 0.99999]"), 0.0);
        assert_eq!(eval("[1 GT 0.99999]"), 1.0);
        assert_eq!(eval("[1 LT 1.00001]"), 1.0);
    }

    #[test]
    fn functions_in_degrees() {
        let close = |a: f64, b: f64| (a - b).abs() < 1e-9;
        assert!(close(eval("[EXP[1]]"), std::f64::consts::E));
        assert!(close(eval("[LN[2]]"), std::f64::consts::LN_2));
        assert!(close(eval("[ACOS[0.5]]"), 60.0));
        assert!(close(eval("[ASIN[0.5]]"), 30.0));
        assert!(close(eval("[SIN[30]]"), 0.5));
        assert!(close(eval("[COS[60]]"), 0.5));
        assert!(close(eval("[TAN[45]]"), 1.0));
        assert!(close(eval("[ATAN[1]/[-1]]"), 135.0));
        assert!(close(eval("[ATAN[1]/[0]]"), 90.0));
        assert!(close(eval("[SQRT[2] * SQRT[2]]"), 2.0));
        assert_eq!(eval("[abs[-1]]"), 1.0);
        assert!(close(eval("[2 ** 0.5 * 2]"), 8f64.sqrt()));
    }

    #[test]
    fn parameters_numbered_named_and_machine() {
        let mut p = Params::default();
        p.set(2, 7.0);
        p.set_named("depth", -1.5);
        p.set_named("_safe", 5.0);
        assert_eq!(eval_with(&mut p, "#2").unwrap(), 7.0);
        assert_eq!(eval_with(&mut p, "#[1+1]").unwrap(), 7.0);
        assert_eq!(eval_with(&mut p, "#2.00001").unwrap(), 7.0);
        assert_eq!(eval_with(&mut p, "#1.99999").unwrap(), 7.0);
        assert_eq!(eval_with(&mut p, "#3").unwrap(), 0.0);
        assert_eq!(eval_with(&mut p, "#5601").unwrap(), 0.0);
        assert_eq!(eval_with(&mut p, "#5420").unwrap(), 12.5);
        assert_eq!(eval_with(&mut p, "#<_x>").unwrap(), 12.5);
        assert_eq!(eval_with(&mut p, "#<D e P t H>").unwrap(), -1.5);
        assert_eq!(eval_with(&mut p, "[#<_safe> + #<depth>]").unwrap(), 3.5);
        assert_eq!(eval_with(&mut p, "[EXISTS[#<depth>]]").unwrap(), 1.0);
        assert_eq!(eval_with(&mut p, "[EXISTS[#<nope>]]").unwrap(), 0.0);
        assert_eq!(eval_with(&mut p, "[EXISTS[#<_x>]]").unwrap(), 1.0);
        assert_eq!(eval_with(&mut p, "[EXISTS[#1]]").unwrap(), 1.0);
        assert_eq!(eval_with(&mut p, "-#2").unwrap(), -7.0);
        p.set(7, 2.0);
        assert_eq!(eval_with(&mut p, "##7").unwrap(), 7.0);
        // Locals belong to their call; globals do not.
        p.enter(&[4.0]);
        assert_eq!(eval_with(&mut p, "#1").unwrap(), 4.0);
        assert_eq!(eval_with(&mut p, "#2").unwrap(), 0.0);
        assert!(eval_with(&mut p, "#<depth>").is_err());
        assert_eq!(eval_with(&mut p, "#<_safe>").unwrap(), 5.0);
        p.leave();
        assert_eq!(eval_with(&mut p, "#2").unwrap(), 7.0);
        assert_eq!(eval_with(&mut p, "#<depth>").unwrap(), -1.5);
    }

    #[test]
    fn errors_name_the_text_and_the_fix() {
        let e = err("[1/0]");
        assert_eq!((e.start, e.end), (2, 3));
        assert!(e.message.contains("division by zero"), "{}", e.message);
        let e = err("[SQRT[-1]]");
        assert_eq!((e.start, e.end), (1, 9));
        assert!(e.message.contains("negative"), "{}", e.message);
        let e = err("[FOO[1]]");
        assert_eq!((e.start, e.end), (1, 4));
        assert!(e.message.contains("unknown function FOO"), "{}", e.message);
        assert!(err("#<nope>").message.contains("#<nope> is not defined"));
        assert!(err("#5602").message.contains("out of range"));
        assert!(err("#0").message.contains("out of range"));
        assert!(err("##2").message.contains("out of range"));
        assert!(err("#2.0001").message.contains("not an integer"));
        assert!(err("#1.9999").message.contains("not an integer"));
        assert!(err("[LN[0]]").message.contains("LN"));
        assert!(err("[ACOS[2]]").message.contains("ACOS"));
        assert!(err("[1 MOD 0]").message.contains("MOD"));
        assert!(err("[[0-1]**0.5]").message.contains("non-integer power"));
        assert!(err("[0**-1]").message.contains("infinity"));
        assert!(err("[EXP[1000]]").message.contains("infinity"));
        assert!(err("[ATAN[1]]").message.contains("ATAN[y]/[x]"));
        assert!(err("[ATAN[1]/1]").message.contains("brackets"));
        assert!(err("[ABS-2]").message.contains("without '['"));
        assert!(err("[1.e2]").message.contains("unknown operator E"));
        assert!(err("[1..]").message.contains("malformed"));
        assert!(err("[.]").message.contains("malformed"));
        assert!(err("[1 ** ]").message.contains("missing value"));
        assert!(err("[]").message.contains("missing value"));
        assert!(err("[#1").message.contains("unclosed expression"));
        assert!(err("[1 +").message.contains("unclosed expression"));
        assert!(err("#<a").message.contains("unclosed parameter name"));
        assert!(err("#<>").message.contains("empty parameter name"));
        assert!(err("[EXISTS[1]]").message.contains("EXISTS[#<name>]"));
        let deep = format!("{}1{}", "[".repeat(500), "]".repeat(500));
        assert!(err(&deep).message.contains("nested"));
    }

    fn assign(p: &mut Params, text: &str) -> Result<usize, ExprError> {
        let mut ctx = Ctx {
            params: p,
            machine: &Machine,
        };
        assignment_at(text.as_bytes(), 0, &mut ctx)
    }

    fn assign_err(p: &mut Params, text: &str) -> String {
        assign(p, text).expect_err(text).message
    }

    #[test]
    fn assignments_wait_for_commit() {
        let mut p = Params::default();
        assert_eq!(assign(&mut p, "#1 = [2 + 3]").unwrap(), 12);
        assert_eq!(assign(&mut p, "#2=[#1 + 1]").unwrap(), 11);
        assert_eq!(assign(&mut p, "#1 = 7 ").unwrap(), 7);
        assert_eq!(assign(&mut p, "#<My Var>=-2").unwrap(), 12);
        assert_eq!(p.get(1), 0.0);
        p.commit(&mut Machine);
        assert_eq!(p.get(1), 7.0);
        assert_eq!(p.get(2), 1.0);
        assert_eq!(p.named("myvar"), Some(-2.0));
        assert!(assign_err(&mut p, "#5400=1").contains("read-only"));
        assert!(assign(&mut p, "#5399=1").is_ok());
        assert!(assign_err(&mut p, "#<_x>=1").contains("read-only"));
        assert!(assign(&mut p, "#<_g>=1").is_ok());
        assert!(assign_err(&mut p, "#0=1").contains("out of range"));
        assert!(assign_err(&mut p, "#1").contains("without '='"));
        assert!(assign_err(&mut p, "#1 2").contains("without '='"));
        assert!(assign_err(&mut p, "#1=").contains("without a value"));
        assert!(assign_err(&mut p, "#1.5=2").contains("not an integer"));
    }

    #[test]
    fn messages_substitute_as_rs274() {
        let mut p = Params::default();
        p.set(1, 3.0);
        p.set(2, 7.0);
        p.set_named("a", 1.0);
        let ctx = Ctx {
            params: &mut p,
            machine: &Machine,
        };
        let s = |t: &str| substitute(t.as_bytes(), &ctx);
        assert_eq!(s(" a=#1 x=#<_x>"), " a=3.000000 x=12.500000");
        assert_eq!(s("#[1+1] #2.6"), "#[1+1] 7.000000.6");
        assert_eq!(s("#<A> #<b>"), "1.000000 ######");
        assert_eq!(s("#1#1"), "3.0000003.000000");
        assert_eq!(s("#00001 #0"), "3.000000 ######");
        assert_eq!(s("caf\u{e9} #"), "caf\u{e9} #");
        assert_eq!(message_kind(b" DEBUG, x"), Some((MessageKind::Debug, 7)));
        assert_eq!(message_kind(b"print,x"), Some((MessageKind::Print, 6)));
        assert_eq!(message_kind(b"Msg,x"), Some((MessageKind::Msg, 4)));
        assert_eq!(message_kind(b"debug ,x"), None);
        assert_eq!(message_kind(b"debugx"), None);
    }

    proptest::proptest! {
        #[test]
        fn never_panics(text in "([-+*/\\[\\]#<>=.0-9 ]|MOD|EQ|AND|SIN|ATAN|EXISTS|SQRT|LN|x|\\*\\*){0,40}") {
            let mut p = Params::default();
            let _ = eval_with_any(&mut p, &text);
        }

        #[test]
        fn never_panics_on_bytes(bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..60)) {
            let mut p = Params::default();
            let mut ctx = Ctx { params: &mut p, machine: &Machine };
            let _ = value_at(&bytes, 0, &ctx);
            let _ = assignment_at(&bytes, 0, &mut ctx);
            let _ = substitute(&bytes, &ctx);
        }
    }

    fn eval_with_any(p: &mut Params, text: &str) -> Result<(f64, usize), ExprError> {
        let ctx = Ctx {
            params: p,
            machine: &Machine,
        };
        value_at(text.as_bytes(), 0, &ctx)
    }
}
