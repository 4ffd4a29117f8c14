//! LinuxCNC's interpreter as the oracle (issue 12): every program of `tests/data/ngc/` and
//! of `../shared/corpus/` is run through `rs274` (the standalone RS274NGC interpreter of
//! Debian's linuxcnc-uspace package) and through cornerplan with `--shaper none`.
//!
//! * rs274 accepts the program: cornerplan must plan it, every output sample must lie
//!   within [`PATH_TOL_MM`] of rs274's canonical path (arcs and helices flattened here from
//!   the ARC_FEED arguments, offsets applied so both are in machine coordinates), the last
//!   sample within [`END_TOL_MM`] of its end, and the samples must traverse the path in
//!   order: each sample may only advance along the polyline by about the distance it moved,
//!   so a skipped segment, a reversed stretch or an early end fails.
//! * rs274 rejects it: cornerplan must refuse it with `file:line:column` (on the line
//!   rs274 names, when that line can be found in the file) and a non-zero exit, unless all
//!   rs274 rejects are other controllers' non-motion words (an M code LinuxCNC does not
//!   know, such as Haas M31, or a grbl `$` line): those are removed for rs274, which then
//!   gives the reference path, and cornerplan must plan the program and warn about each.
//!
//! rs274 is looked for under `CORNERPLAN_RS274_ROOT` (default `/opt/rs274`, where `.ci/run`
//! installs it); when it is not there the test says "skipped" and passes.
//!
//! A program may carry directives for this harness in comments, which both interpreters
//! ignore: `(oracle-args: FLAGS)` adds cornerplan flags (paths relative to the program's
//! folder), `(oracle-tool: T1 P1 Z10 D0)` adds a tool-table line for rs274, and
//! `(oracle-strip: E)` removes that axis letter's words before rs274 reads the program (a
//! printer's extruder, which cornerplan drops or carries), and `(oracle-expect: refused
//! G41)` marks a construct LinuxCNC runs but cornerplan refuses by design (issue 12 item
//! 7): cornerplan must then refuse it at that word with `file:line:column`. rs274 needs
//! M2/M30 or `%` at the end; a file without (grbl's) gets an M2 appended for rs274 only.
//! Subroutine files belong in a subfolder (`(oracle-args: --subroutine-path subs)`, which
//! also becomes rs274's SUBROUTINE_PATH); only the folder's own files are run as programs.
//! rs274 always gets tools 1–99 with zero offsets in its tool table (its standalone build
//! reads the table in inches: `Z1` is 25.4 mm).
//!
//! Every program gets a verdict; the test lists every failure with its reason, and fails
//! unless the failures are exactly the programs of [`KNOWN_FAILURES`] (so that list is
//! kept true both ways: a program that starts to pass must leave it).

use super::common::root;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Largest distance of an output sample from rs274's path (issue 12's "Done when").
pub const PATH_TOL_MM: f64 = 0.01;
/// Largest distance of the last output sample from rs274's end point.
pub const END_TOL_MM: f64 = 0.005;
/// Sagitta of the chords this harness cuts rs274's arcs into (well below `PATH_TOL_MM`,
/// so the reference's own flattening error does not matter).
const REF_SAGITTA_MM: f64 = 0.0002;
/// rs274 prints 4 decimals: in an inch program that is up to 0.00005 in = 0.00127 mm.
const INCH_MM: f64 = 25.4;
/// A hung interpreter (an endless loop) is stopped after this long.
const RS274_TIMEOUT: Duration = Duration::from_secs(120);

/// Programs that do not yet plan as rs274 does, with a word of their failure's reason.
/// The lead edits this list at merge; the test fails both when a program not listed here
/// fails and when a listed one passes.
/// Today (before issue 12's dialect is merged) these are main's failures.
pub const KNOWN_FAILURES: &[(&str, &str)] = &[
    // rs274 prints NURBS_FEED without control points for G5/G5.1, so the path of a
    // spline cannot be checked against it (the spline is checked against its closed form
    // in src/parse/spline.rs instead).
    ("state-splines.ngc", "NURBS_FEED"),
];

/// Corpus files need these cornerplan flags, and for rs274 these axis letters stripped,
/// these G codes replaced (another dialect's word by LinuxCNC's equivalent) and these
/// lines put before the program (as `(oracle-…)` directives do for tests/data/ngc).
const CORPUS_SETUP: &[CorpusSetup] = &[
    CorpusSetup {
        name: "asyncgcode-slic3r-3dprint.gcode",
        args: &["--ignore-extra-axes"],
        strip: &['E'],
        replace: &[],
        prepend: "",
    },
    // Heidenhain/Fagor/old Fanuc G71 = metric: LinuxCNC's G21.
    CorpusSetup {
        name: "gcoders-tweakie-nospace.gcode",
        args: &["--g70-g71-units"],
        strip: &[],
        replace: &[(71, "G21")],
        prepend: "",
    },
    // Moves before any F: the default feed is an F at the start.
    CorpusSetup {
        name: "grblplotter-abs-rel-g91.nc",
        args: &["--default-feed", "600"],
        strip: &[],
        replace: &[],
        prepend: "F600\n",
    },
];

/// What a corpus file needs (see [`CORPUS_SETUP`]).
struct CorpusSetup {
    name: &'static str,
    args: &'static [&'static str],
    strip: &'static [char],
    /// G code numbers and what rs274 reads instead.
    replace: &'static [(u32, &'static str)],
    prepend: &'static str,
}

// ---------------------------------------------------------------------------------------
// Finding and running rs274

/// The extracted packages' root.
pub fn rs274_root() -> PathBuf {
    std::env::var_os("CORNERPLAN_RS274_ROOT")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/opt/rs274"))
}

pub struct Rs274 {
    root: PathBuf,
}

/// What rs274 made of a program.
#[derive(Debug)]
pub enum Verdict {
    /// Its canonical calls.
    Accepted(String),
    /// Its message and the text of the line it names.
    Rejected { message: String, line: String },
}

impl Rs274 {
    /// rs274 when it is there and runs, else why not.
    pub fn find() -> Result<Rs274, String> {
        let root = rs274_root();
        let me = Rs274 { root };
        match me.run(b"G0 X1\nM2\n", &[], None) {
            Ok(Verdict::Accepted(_)) => Ok(me),
            Ok(v) => Err(format!(
                "rs274 at {} rejects a trivial program: {v:?}",
                me.bin().display()
            )),
            Err(e) => Err(format!("rs274 not found at {}: {e}", me.bin().display())),
        }
    }

    fn bin(&self) -> PathBuf {
        self.root.join("usr/bin/rs274")
    }

    /// Runs one program in a fresh temporary folder (rs274 writes its parameter file back,
    /// so each run needs an empty one). `tools` are extra tool-table lines; tools 1–99 with
    /// no offsets are always there (a program asking for a tool is not a program error).
    pub fn run(
        &self,
        program: &[u8],
        tools: &[String],
        subroutine_dir: Option<&Path>,
    ) -> Result<Verdict, String> {
        let dir = TempDir::new("rs274")?;
        let mut table = String::new();
        for t in tools {
            table.push_str(t);
            table.push('\n');
        }
        let given: Vec<u32> = tools
            .iter()
            .filter_map(|t| t.trim().strip_prefix(['T', 't']))
            .filter_map(|t| t.split_whitespace().next()?.parse().ok())
            .collect();
        for n in (1..100).filter(|n| !given.contains(n)) {
            let _ = writeln!(table, "T{n} P{n} Z0 D0");
        }
        let w = |name: &str, data: &[u8]| {
            std::fs::write(dir.0.join(name), data).map_err(|e| format!("{name}: {e}"))
        };
        w("tool.tbl", table.as_bytes())?;
        w("params.var", b"")?;
        w("prog.ngc", program)?;
        let mut cmd = Command::new(self.bin());
        cmd.current_dir(&dir.0)
            .env(
                "LD_LIBRARY_PATH",
                format!(
                    "{0}/usr/lib:{0}/usr/lib/x86_64-linux-gnu",
                    self.root.display()
                ),
            )
            .args(["-t", "tool.tbl", "-v", "params.var"]);
        if let Some(sub) = subroutine_dir {
            let ini = format!("[RS274NGC]\nSUBROUTINE_PATH = {}\n", sub.display());
            w("oracle.ini", ini.as_bytes())?;
            cmd.args(["-i", "oracle.ini"]);
        }
        cmd.args(["-g", "prog.ngc", "out.txt"])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        let mut child = cmd.spawn().map_err(|e| e.to_string())?;
        let started = Instant::now();
        let status = loop {
            if let Some(s) = child.try_wait().map_err(|e| e.to_string())? {
                break s;
            }
            if started.elapsed() > RS274_TIMEOUT {
                let _ = child.kill();
                let _ = child.wait();
                return Err(format!("rs274 ran longer than {RS274_TIMEOUT:?}"));
            }
            std::thread::sleep(Duration::from_millis(5));
        };
        let out = child.wait_with_output().map_err(|e| e.to_string())?;
        let text = String::from_utf8_lossy(&out.stdout).into_owned()
            + &String::from_utf8_lossy(&out.stderr);
        if status.success() {
            let canon = std::fs::read_to_string(dir.0.join("out.txt"))
                .map_err(|e| format!("rs274's output: {e}"))?;
            Ok(Verdict::Accepted(canon))
        } else if status.code() == Some(1) {
            // "executing", the message, then the offending line's text.
            let lines: Vec<&str> = text
                .lines()
                .map(str::trim)
                .filter(|l| !l.is_empty() && *l != "executing")
                .collect();
            let line = if lines.len() >= 2 {
                lines[lines.len() - 1].to_string()
            } else {
                String::new()
            };
            let message = if lines.len() >= 2 {
                lines[..lines.len() - 1].join(" / ")
            } else {
                lines.join(" / ")
            };
            Ok(Verdict::Rejected { message, line })
        } else {
            Err(format!("rs274 exited with {status}: {}", text.trim()))
        }
    }
}

/// A temporary folder removed when dropped.
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> Result<TempDir, String> {
        use std::sync::atomic::{AtomicU64, Ordering};
        static N: AtomicU64 = AtomicU64::new(0);
        let p = std::env::temp_dir().join(format!(
            "cornerplan-{tag}-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&p).map_err(|e| format!("{}: {e}", p.display()))?;
        Ok(TempDir(p))
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

// ---------------------------------------------------------------------------------------
// rs274's canonical output → a polyline in machine coordinates (mm)

/// rs274's path: vertices in machine coordinates, mm, starting at the machine's start
/// point (0, 0, 0), each with the number of the canonical line that reached it.
#[derive(Debug, Default)]
pub struct RefPath {
    pub points: Vec<[f64; 3]>,
    pub canon_lines: Vec<usize>,
    /// Sum of the DWELL times, s.
    pub dwell_s: f64,
}

/// The offsets in force: machine = rotate(canon + G92, R) + G5x + tool, all in mm
/// (LinuxCNC's canonical layer applies them in this order).
#[derive(Clone, Copy, Debug, Default)]
struct Frame {
    g5x: [f64; 3],
    g92: [f64; 3],
    tool: [f64; 3],
    rot_deg: f64,
}

impl Frame {
    fn to_machine(self, c: [f64; 3]) -> [f64; 3] {
        let (s, co) = self.rot_deg.to_radians().sin_cos();
        let x = c[0] + self.g92[0];
        let y = c[1] + self.g92[1];
        [
            x * co - y * s + self.g5x[0] + self.tool[0],
            x * s + y * co + self.g5x[1] + self.tool[1],
            c[2] + self.g92[2] + self.g5x[2] + self.tool[2],
        ]
    }

    fn to_canon(self, m: [f64; 3]) -> [f64; 3] {
        let (s, co) = self.rot_deg.to_radians().sin_cos();
        let x = m[0] - self.g5x[0] - self.tool[0];
        let y = m[1] - self.g5x[1] - self.tool[1];
        [
            x * co + y * s - self.g92[0],
            -x * s + y * co - self.g92[1],
            m[2] - self.g5x[2] - self.tool[2] - self.g92[2],
        ]
    }
}

/// The numbers of a call's argument list (`1.0000, 2.0000` or `0.0000 0.0000 10.0000`).
fn numbers(args: &str) -> Result<Vec<f64>, String> {
    args.split(|c: char| c == ',' || c.is_whitespace())
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().map_err(|_| format!("not a number: {s:?}")))
        .collect()
}

/// Parses rs274's canonical calls into the path it commands, flattening arcs with chords
/// of sagitta at most `sagitta_mm`.
pub fn parse_canon(text: &str, sagitta_mm: f64) -> Result<RefPath, String> {
    let mut path = RefPath {
        points: vec![[0.0; 3]],
        canon_lines: vec![0],
        dwell_s: 0.0,
    };
    let mut unit = 1.0;
    let mut frame = Frame::default();
    // Indices (first, second, normal) of the active plane, as ARC_FEED orders them.
    let mut plane = [0usize, 1, 2];
    for (i, line) in text.lines().enumerate() {
        let ln = i + 1;
        let err = |m: String| format!("canonical line {ln} ({}): {m}", line.trim());
        // "   12 N..... CALL(args)": skip the sequence number and the N field.
        let mut rest = line.trim_start();
        rest = rest
            .trim_start_matches(|c: char| c.is_ascii_digit())
            .trim_start();
        if let Some(r) = rest.strip_prefix('N') {
            rest = r.trim_start_matches(|c: char| c != ' ').trim_start();
        }
        let Some(open) = rest.find('(') else { continue };
        let name = &rest[..open];
        let args = rest[open + 1..].trim_end().trim_end_matches(')');
        let num = || numbers(args).map_err(err);
        let last = *path.points.last().unwrap();
        match name {
            "USE_LENGTH_UNITS" => {
                unit = match args {
                    "CANON_UNITS_MM" => 1.0,
                    "CANON_UNITS_INCHES" => INCH_MM,
                    "CANON_UNITS_CM" => 10.0,
                    _ => return Err(err("unknown units".into())),
                }
            }
            "SET_G5X_OFFSET" => {
                let v = num()?;
                frame.g5x = [v[1] * unit, v[2] * unit, v[3] * unit];
            }
            "SET_G92_OFFSET" => {
                let v = num()?;
                frame.g92 = [v[0] * unit, v[1] * unit, v[2] * unit];
            }
            "USE_TOOL_LENGTH_OFFSET" => {
                let v = num()?;
                frame.tool = [v[0] * unit, v[1] * unit, v[2] * unit];
            }
            "SET_XY_ROTATION" => frame.rot_deg = num()?[0],
            "SELECT_PLANE" => {
                plane = match args {
                    "CANON_PLANE_XY" => [0, 1, 2],
                    "CANON_PLANE_XZ" => [2, 0, 1],
                    "CANON_PLANE_YZ" => [1, 2, 0],
                    other => return Err(err(format!("plane {other} has no X Y Z arcs"))),
                }
            }
            "STRAIGHT_TRAVERSE" | "STRAIGHT_FEED" => {
                let v = num()?;
                let c = [v[0] * unit, v[1] * unit, v[2] * unit];
                path.points.push(frame.to_machine(c));
                path.canon_lines.push(ln);
            }
            "ARC_FEED" => {
                let v = num()?;
                let start = frame.to_canon(last);
                let mut end = [0.0; 3];
                end[plane[0]] = v[0] * unit;
                end[plane[1]] = v[1] * unit;
                end[plane[2]] = v[5] * unit;
                let centre = [v[2] * unit, v[3] * unit];
                let turns = v[4];
                for p in flatten_arc(start, end, centre, turns, plane, sagitta_mm) {
                    path.points.push(frame.to_machine(p));
                    path.canon_lines.push(ln);
                }
            }
            "DWELL" => path.dwell_s += num()?[0],
            "NURBS_FEED" => {
                return Err(err(
                    "rs274 prints no control points for G5/G5.1/G5.2 splines, so this \
                     program's path cannot be checked"
                        .into(),
                ))
            }
            "STRAIGHT_PROBE" | "RIGID_TAP" | "START_SPEED_FEED_SYNCH" => {
                return Err(err("probing and spindle-synchronized motion have no \
                                 offline path"
                    .into()))
            }
            _ => {}
        }
    }
    Ok(path)
}

/// The points (after the start, up to and including the end) of an arc in the canonical
/// frame: `centre` holds the (first, second) coordinates of the centre in `plane`;
/// `turns` is ARC_FEED's rotation (positive counter-clockwise about the plane's normal,
/// |turns| − 1 extra full circles). The radius and the normal coordinate change linearly
/// with the angle (a helix; a spiral when the end radius differs).
pub fn flatten_arc(
    start: [f64; 3],
    end: [f64; 3],
    centre: [f64; 2],
    turns: f64,
    plane: [usize; 3],
    sagitta_mm: f64,
) -> Vec<[f64; 3]> {
    let [a, b, n] = plane;
    let (sa, sb) = (start[a] - centre[0], start[b] - centre[1]);
    let (ea, eb) = (end[a] - centre[0], end[b] - centre[1]);
    let (r0, r1) = (sa.hypot(sb), ea.hypot(eb));
    let (t0, t1) = (sb.atan2(sa), eb.atan2(ea));
    let tau = std::f64::consts::TAU;
    let extra = (turns.abs() - 1.0).max(0.0).round() * tau;
    let sweep = if turns > 0.0 {
        let mut d = (t1 - t0).rem_euclid(tau);
        if d < 1e-12 {
            d = tau;
        }
        d + extra
    } else {
        let mut d = (t0 - t1).rem_euclid(tau);
        if d < 1e-12 {
            d = tau;
        }
        -(d + extra)
    };
    let r = r0.max(r1).max(1e-9);
    let step = if sagitta_mm >= r {
        std::f64::consts::FRAC_PI_2
    } else {
        2.0 * (1.0 - sagitta_mm / r).acos()
    };
    let count = ((sweep.abs() / step).ceil() as usize).clamp(1, 2_000_000);
    (1..=count)
        .map(|k| {
            let f = k as f64 / count as f64;
            if k == count {
                return end;
            }
            let t = t0 + sweep * f;
            let rad = r0 + (r1 - r0) * f;
            let mut p = [0.0; 3];
            p[a] = centre[0] + rad * t.cos();
            p[b] = centre[1] + rad * t.sin();
            p[n] = start[n] + (end[n] - start[n]) * f;
            p
        })
        .collect()
}

// ---------------------------------------------------------------------------------------
// Following: do the samples traverse the reference polyline, in order, within tolerance?

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// Distance from `q` to segment `p0`–`p1` restricted to parameters ≥ `u_min`, and the
/// parameter of the nearest point.
fn seg_dist(q: [f64; 3], p0: [f64; 3], p1: [f64; 3], u_min: f64) -> (f64, f64) {
    let d = sub(p1, p0);
    let l2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    let u = if l2 == 0.0 {
        1.0
    } else {
        let w = sub(q, p0);
        ((w[0] * d[0] + w[1] * d[1] + w[2] * d[2]) / l2).clamp(u_min, 1.0)
    };
    let p = [p0[0] + u * d[0], p0[1] + u * d[1], p0[2] + u * d[2]];
    (norm(sub(q, p)), u)
}

/// Why the samples do not follow the path, or None. Each sample may advance along the
/// path by at most the distance it moved plus twice the tolerance, which is what makes a
/// skipped segment, a stretch run backwards or an early stop fail.
pub fn follow(path: &[[f64; 3]], samples: &[[f64; 3]], tol: f64, end_tol: f64) -> Option<String> {
    let n = path.len();
    if n == 0 || samples.is_empty() {
        return Some("empty path or output".into());
    }
    let mut cum = vec![0.0; n];
    for i in 1..n {
        cum[i] = cum[i - 1] + norm(sub(path[i], path[i - 1]));
    }
    let total = cum[n - 1];
    // Progress: on segment `seg` (path[seg] → path[seg + 1]) at parameter `u`.
    let (mut seg, mut u) = (0usize, 0.0f64);
    let at = |seg: usize, u: f64| -> f64 {
        if seg + 1 >= n {
            total
        } else {
            cum[seg] + u * (cum[seg + 1] - cum[seg])
        }
    };
    let d0 = norm(sub(samples[0], path[0]));
    if d0 > tol {
        return Some(format!(
            "the first sample {:?} is {d0:.4} mm from rs274's start {:?}",
            samples[0], path[0]
        ));
    }
    for k in 1..samples.len() {
        let q = samples[k];
        let budget = norm(sub(q, samples[k - 1])) + 2.0 * tol;
        let s_now = at(seg, u);
        // The first reachable point within the tolerance: progress never runs ahead of
        // the samples, which matters where the path doubles back on itself (a Z retract
        // then a plunge, a drilling cycle) and the way out and the way back coincide.
        let mut best: Option<(f64, usize, f64)> = None;
        let mut j = seg;
        while j + 1 < n && cum[j] - s_now <= budget {
            let u_min = if j == seg { u } else { 0.0 };
            let (d, uj) = seg_dist(q, path[j], path[j + 1], u_min);
            if best.is_none_or(|(bd, _, _)| d < bd) {
                best = Some((d, j, uj));
            }
            if d <= tol {
                break;
            }
            j += 1;
        }
        let Some((d, j, uj)) = best else {
            // At the path's end: only staying there is allowed.
            let d = norm(sub(q, path[n - 1]));
            if d > tol {
                return Some(format!(
                    "sample {k} {q:?} is {d:.4} mm past rs274's end {:?}",
                    path[n - 1]
                ));
            }
            continue;
        };
        if d > tol {
            let (gd, gj) = (0..n - 1)
                .map(|j| (seg_dist(q, path[j], path[j + 1], 0.0).0, j))
                .fold((f64::INFINITY, 0), |a, b| if b.0 < a.0 { b } else { a });
            return Some(format!(
                "sample {k} {q:?} is {d:.4} mm from the stretch of rs274's path it can \
                 reach (segment {seg} of {}, {:.3} mm along); the nearest point of the \
                 whole path is {gd:.4} mm away on segment {gj}",
                n - 1,
                s_now
            ));
        }
        (seg, u) = (j, uj);
    }
    let last = *samples.last().unwrap();
    let d_end = norm(sub(last, path[n - 1]));
    if d_end > end_tol {
        return Some(format!(
            "the last sample {last:?} is {d_end:.4} mm from rs274's end {:?} (limit {end_tol} mm)",
            path[n - 1]
        ));
    }
    let s_end = at(seg, u);
    // Progress stays behind the samples by up to the tolerance at most.
    if total - s_end > end_tol + 2.0 * tol {
        return Some(format!(
            "the output ends {:.4} mm before the end of rs274's path ({total:.3} mm long): \
             it stops at the right point without having run the rest",
            total - s_end
        ));
    }
    None
}

// ---------------------------------------------------------------------------------------
// The cases

/// One program to compare, with what it needs.
pub struct Case {
    pub name: String,
    pub path: PathBuf,
    pub args: Vec<String>,
    pub tools: Vec<String>,
    pub strip: Vec<char>,
    /// `(oracle-rs274-replace: G71 G21)`: G codes rs274 reads as another word (the
    /// equivalent of a cornerplan dialect flag).
    pub replace: Vec<(u32, String)>,
    /// `(oracle-rs274-prepend: F600)`: lines rs274 reads before the program.
    pub prepend: String,
    pub subroutine_dir: Option<PathBuf>,
    /// `(oracle-expect: refused WORD)`: a construct LinuxCNC runs that cornerplan refuses
    /// by design (issue 12 item 7: cutter compensation, threading, lathe modes).
    pub refused_word: Option<String>,
}

impl Case {
    /// Reads the `(oracle-…: …)` directives of a program of tests/data/ngc.
    fn from_file(path: &Path, setup: Option<&CorpusSetup>) -> Case {
        let text = String::from_utf8_lossy(&std::fs::read(path).unwrap()).into_owned();
        let dir = path.parent().unwrap();
        let mut case = Case {
            name: path.file_name().unwrap().to_string_lossy().into_owned(),
            path: path.to_path_buf(),
            args: setup.map_or_else(Vec::new, |s| s.args.iter().map(|a| a.to_string()).collect()),
            tools: Vec::new(),
            strip: setup.map_or_else(Vec::new, |s| s.strip.to_vec()),
            replace: setup.map_or_else(Vec::new, |s| {
                s.replace.iter().map(|(g, w)| (*g, w.to_string())).collect()
            }),
            prepend: setup.map_or_else(String::new, |s| s.prepend.to_string()),
            subroutine_dir: None,
            refused_word: None,
        };
        for line in text.lines() {
            let Some(open) = line.find("(oracle-") else {
                continue;
            };
            let body = &line[open + 8..];
            let Some(close) = body.find(')') else {
                continue;
            };
            let body = &body[..close];
            let Some((key, value)) = body.split_once(':') else {
                continue;
            };
            let value = value.trim();
            match key.trim() {
                "args" => {
                    let mut words = value.split_whitespace().peekable();
                    while let Some(w) = words.next() {
                        case.args.push(w.to_string());
                        let takes_path = matches!(w, "--machine" | "--subroutine-path");
                        if let (true, Some(p)) = (takes_path, words.peek()) {
                            let full = dir.join(p);
                            if w == "--subroutine-path" {
                                case.subroutine_dir = Some(full.clone());
                            }
                            case.args.push(full.to_string_lossy().into_owned());
                            words.next();
                        }
                    }
                }
                "tool" => case.tools.push(value.to_string()),
                "expect" => {
                    let word = value.strip_prefix("refused").map(str::trim);
                    let word = word.filter(|w| !w.is_empty());
                    let word = word.unwrap_or_else(|| {
                        panic!("{}: write (oracle-expect: refused WORD)", case.name)
                    });
                    case.refused_word = Some(word.to_string());
                }
                "strip" => case
                    .strip
                    .extend(value.chars().filter(char::is_ascii_alphabetic)),
                "rs274-replace" => {
                    let (from, to) = value
                        .split_once(' ')
                        .and_then(|(f, t)| Some((f.strip_prefix(['G', 'g'])?.parse().ok()?, t)))
                        .unwrap_or_else(|| {
                            panic!("{}: write (oracle-rs274-replace: G71 G21)", case.name)
                        });
                    case.replace.push((from, to.trim().to_string()));
                }
                "rs274-prepend" => {
                    case.prepend.push_str(value);
                    case.prepend.push('\n');
                }
                other => panic!("{}: unknown directive (oracle-{other}:", case.name),
            }
        }
        case
    }
}

/// ../shared/corpus beside the clone (or beside the folder of worktrees).
pub fn corpus_dir() -> PathBuf {
    let beside = root().join("../shared/corpus");
    let above = root().join("../../shared/corpus");
    if !beside.is_dir() && above.is_dir() {
        above
    } else {
        beside
    }
}

/// Every case: tests/data/ngc/*.ngc, then the corpus when it is there.
pub fn cases() -> Vec<Case> {
    let mut out = Vec::new();
    let mut add_dir = |dir: &Path, corpus: bool| {
        let Ok(rd) = std::fs::read_dir(dir) else {
            eprintln!(
                "{}: not found, its programs are not compared",
                dir.display()
            );
            return;
        };
        let mut files: Vec<PathBuf> = rd
            .map(|e| e.unwrap().path())
            .filter(|p| p.is_file() && cornerplan::batch::is_gcode(p))
            .collect();
        files.sort();
        for f in files {
            let name = f.file_name().unwrap().to_string_lossy().into_owned();
            let setup = CORPUS_SETUP.iter().find(|s| corpus && s.name == name);
            out.push(Case::from_file(&f, setup));
        }
    };
    add_dir(&root().join("tests/data/ngc"), false);
    add_dir(&corpus_dir(), true);
    out
}

/// Removes the words of `letters` (outside comments) from a program, and drops a G92 left
/// with no axis word.
pub fn strip_words(text: &str, letters: &[char]) -> String {
    let mut out = String::with_capacity(text.len());
    for line in text.split_inclusive('\n') {
        let mut kept = String::new();
        let mut chars = line.chars().peekable();
        let mut depth = 0;
        while let Some(c) = chars.next() {
            if depth > 0 || c == ';' {
                if c == ';' && depth == 0 {
                    kept.push(c);
                    kept.extend(chars.by_ref());
                    break;
                }
                if c == ')' {
                    depth -= 1;
                }
                kept.push(c);
                continue;
            }
            if c == '(' {
                depth += 1;
                kept.push(c);
                continue;
            }
            if letters.contains(&c.to_ascii_uppercase()) {
                while chars
                    .peek()
                    .is_some_and(|d| d.is_ascii_digit() || matches!(d, '.' | '-' | '+' | ' '))
                {
                    chars.next();
                }
                continue;
            }
            kept.push(c);
        }
        let code: String = kept
            .split(['(', ';'])
            .next()
            .unwrap_or("")
            .to_ascii_uppercase()
            .split_whitespace()
            .collect();
        let has_axis = code.chars().any(|c| "XYZABCUVW".contains(c));
        if code.contains("G92") && !code.contains("G92.") && !has_axis {
            out.push_str(if line.ends_with('\n') { "\n" } else { "" });
        } else {
            out.push_str(&kept);
        }
    }
    out
}

/// An M code LinuxCNC does not have (another controller's non-motion word), from rs274's
/// message, e.g. "Unknown m code used: M31" → 31.
fn foreign_m_code(message: &str) -> Option<u32> {
    let rest = message.split("Unknown m code used: M").nth(1)?;
    let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
    // M100–M199 are LinuxCNC's user codes, and rs274 rejects one whose program file is
    // missing: cornerplan stops there with a warning (issue 12 item 6), which does not
    // change the path either, so they count with the foreign codes (a printer's M104).
    digits.parse().ok()
}

/// Blanks `M<m>` words (any leading zeros, outside comments).
fn strip_m_code(text: &str, m: u32) -> String {
    strip_code(text, b'M', m)
}

/// Whether rs274 rejected the line for a G69 (Fanuc's cancel rotation: another
/// controller's non-motion word, which cornerplan plans with a warning).
fn rejects_g69(message: &str, line: &str) -> bool {
    message.contains("Unknown g code used") && strip_code(line, b'G', 69) != line
}

/// Blanks `<letter><code>` words (any leading zeros, outside comments).
fn strip_code(text: &str, letter: u8, m: u32) -> String {
    replace_code(text, letter, m, "")
}

/// Writes `with` for every `<letter><code>` word (any leading zeros, outside comments).
fn replace_code(text: &str, letter: u8, m: u32, with: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for line in text.split_inclusive('\n') {
        let code_end = line.find(['(', ';']).unwrap_or(line.len());
        let (code, tail) = line.split_at(code_end);
        let b = code.as_bytes();
        let mut kept = String::new();
        let mut i = 0;
        while i < b.len() {
            if b[i].eq_ignore_ascii_case(&letter) {
                let mut j = i + 1;
                while j < b.len() && b[j] == b' ' {
                    j += 1;
                }
                let k0 = j;
                while j < b.len() && b[j].is_ascii_digit() {
                    j += 1;
                }
                if j > k0 && (j == b.len() || b[j] != b'.') && code[k0..j].parse::<u32>() == Ok(m) {
                    kept.push_str(with);
                    i = j;
                    continue;
                }
            }
            kept.push(b[i] as char);
            i += 1;
        }
        out.push_str(&kept);
        out.push_str(tail);
    }
    out
}

/// Blanks grbl `$` lines.
fn strip_dollar_lines(text: &str) -> String {
    text.split_inclusive('\n')
        .map(|l| {
            if l.trim_start().starts_with('$') {
                if l.ends_with('\n') {
                    "\n"
                } else {
                    ""
                }
            } else {
                l
            }
        })
        .collect()
}

/// The 1-based numbers of the lines of `text` whose text is `line` (as rs274 prints it:
/// trimmed).
fn lines_with_text(text: &str, line: &str) -> Vec<usize> {
    let want = line.trim();
    text.split('\n')
        .enumerate()
        .filter(|(_, l)| l.trim() == want)
        .map(|(i, _)| i + 1)
        .collect()
}

/// What cornerplan did.
struct Run {
    ok: bool,
    stderr: String,
    rows: Vec<[f64; 3]>,
    duration_s: f64,
}

fn run_cornerplan(case: &Case, tmp: &Path) -> Result<Run, String> {
    let out = tmp.join("out.csv");
    let res = Command::new(env!("CARGO_BIN_EXE_cornerplan"))
        .arg(&case.path)
        .args(["--shaper", "none", "-o"])
        .arg(&out)
        .args(&case.args)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("cornerplan did not start: {e}"))?;
    let stderr = String::from_utf8_lossy(&res.stderr).into_owned();
    if !res.status.success() {
        if out.exists() {
            return Err("cornerplan failed but left an output file".into());
        }
        return Ok(Run {
            ok: false,
            stderr,
            rows: Vec::new(),
            duration_s: 0.0,
        });
    }
    let csv = std::fs::read_to_string(&out).map_err(|e| format!("cornerplan's output: {e}"))?;
    let mut lines = csv.lines();
    let header = lines.next().unwrap_or("");
    let cols: Vec<&str> = header.split(',').collect();
    let find = |n: &str| cols.iter().position(|c| *c == n);
    let (Some(it), Some(ix), Some(iy)) = (find("t"), find("x"), find("y")) else {
        return Err(format!("unexpected output header {header:?}"));
    };
    let iz = find("z");
    let mut rows = Vec::new();
    let mut duration_s = 0.0;
    for l in lines {
        let v: Vec<f64> = l
            .split(',')
            .map(|s| s.parse().map_err(|_| format!("output row {l:?}")))
            .collect::<Result<_, _>>()?;
        duration_s = v[it];
        rows.push([v[ix], v[iy], iz.map_or(0.0, |i| v[i])]);
    }
    Ok(Run {
        ok: true,
        stderr,
        rows,
        duration_s,
    })
}

/// The verdict on one program: Ok(what held) or Err(why it fails).
pub fn check(rs274: &Rs274, case: &Case) -> Result<String, String> {
    let raw = std::fs::read(&case.path).map_err(|e| e.to_string())?;
    let mut text = String::from_utf8_lossy(&raw).into_owned();
    if !case.strip.is_empty() {
        text = strip_words(&text, &case.strip);
    }
    for (g, with) in &case.replace {
        text = replace_code(&text, b'G', *g, with);
    }
    text.insert_str(0, &case.prepend);
    // rs274 until it accepts, removing other controllers' non-motion words on the way.
    let mut foreign: Vec<String> = Vec::new();
    let mut ended = false;
    let canon = loop {
        match rs274.run(text.as_bytes(), &case.tools, case.subroutine_dir.as_deref())? {
            Verdict::Accepted(c) => break Some(c),
            Verdict::Rejected { message, line } => {
                if let Some(m) = foreign_m_code(&message).filter(|_| foreign.len() < 64) {
                    foreign.push(format!("M{m}"));
                    text = strip_m_code(&text, m);
                } else if rejects_g69(&message, &line) && !foreign.iter().any(|f| f == "G69") {
                    foreign.push("G69".to_string());
                    text = strip_code(&text, b'G', 69);
                } else if line.starts_with('$') && !foreign.iter().any(|f| f.starts_with('$')) {
                    foreign.push(line.split_whitespace().next().unwrap_or("$").to_string());
                    text = strip_dollar_lines(&text);
                } else if message.contains("File ended with no percent sign or program end")
                    && !ended
                {
                    // LinuxCNC wants M2/M30 (or `%`); grbl files often have none. The
                    // end of the file ends the program just the same.
                    ended = true;
                    if !text.ends_with('\n') {
                        text.push('\n');
                    }
                    text.push_str("M2\n");
                } else {
                    let tmp = TempDir::new("plan")?;
                    let run = run_cornerplan(case, &tmp.0)?;
                    return refused_as_rs274(case, &raw, &run, &message, &line);
                }
            }
        }
    };
    let canon = canon.unwrap();
    let tmp = TempDir::new("plan")?;
    let run = run_cornerplan(case, &tmp.0)?;
    if let Some(word) = &case.refused_word {
        return refused_by_design(case, &run, word);
    }
    let reference = parse_canon(&canon, REF_SAGITTA_MM)?;
    if !run.ok {
        return Err(format!(
            "rs274 accepts it{} but cornerplan refuses: {}",
            if foreign.is_empty() {
                String::new()
            } else {
                format!(" (without {})", foreign.join(" "))
            },
            first_line(&run.stderr)
        ));
    }
    for f in &foreign {
        let word = f.as_str();
        if !run.stderr.contains(word) {
            return Err(format!(
                "cornerplan plans it but does not warn about {word} (rs274 rejects that word)"
            ));
        }
    }
    if let Some(why) = follow(&reference.points, &run.rows, PATH_TOL_MM, END_TOL_MM) {
        return Err(why);
    }
    if run.duration_s + 1e-9 < reference.dwell_s {
        return Err(format!(
            "the output lasts {} s, less than the program's dwells ({} s)",
            run.duration_s, reference.dwell_s
        ));
    }
    Ok(format!(
        "follows rs274's path: {} samples, {} reference vertices{}",
        run.rows.len(),
        reference.points.len(),
        if foreign.is_empty() {
            String::new()
        } else {
            format!(", warned about {}", foreign.join(" "))
        }
    ))
}

fn first_line(s: &str) -> &str {
    s.lines()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("")
        .trim()
}

/// The `file:line:column` of cornerplan's error, and the error's line.
fn error_position(case: &Case, run: &Run) -> Result<(usize, usize, String), String> {
    let shown = case.path.display().to_string();
    run.stderr
        .lines()
        .find_map(|l| {
            let rest = l.trim().strip_prefix(&shown)?.strip_prefix(':')?;
            let mut it = rest.splitn(3, ':');
            let ln: usize = it.next()?.parse().ok()?;
            let col: usize = it.next()?.parse().ok()?;
            Some((ln, col, l.trim().to_string()))
        })
        .ok_or_else(|| {
            format!(
                "cornerplan refuses it but without {shown}:line:column: {}",
                first_line(&run.stderr)
            )
        })
}

/// LinuxCNC runs it, cornerplan must refuse it at the word, naming it.
fn refused_by_design(case: &Case, run: &Run, word: &str) -> Result<String, String> {
    if run.ok {
        return Err(format!("cornerplan plans it but must refuse {word}"));
    }
    let (ln, col, msg) = error_position(case, run)?;
    let text = String::from_utf8_lossy(&std::fs::read(&case.path).unwrap()).into_owned();
    let line = text
        .split('\n')
        .nth(ln - 1)
        .unwrap_or("")
        .to_ascii_uppercase();
    let at_word = line
        .chars()
        .skip(col - 1)
        .collect::<String>()
        .starts_with(&word.to_ascii_uppercase());
    if !msg.contains(word) || !at_word {
        return Err(format!(
            "cornerplan must refuse {word} at its word, but says: {msg}"
        ));
    }
    Ok(format!("refused by design: {msg}"))
}

/// rs274 rejects the program: cornerplan must refuse it, at `file:line:column`, on the
/// line rs274 names when it can be found.
fn refused_as_rs274(
    case: &Case,
    raw: &[u8],
    run: &Run,
    message: &str,
    line: &str,
) -> Result<String, String> {
    if run.ok {
        return Err(format!(
            "rs274 rejects it ({message}: {line:?}) but cornerplan plans it"
        ));
    }
    let err = error_position(case, run)?;
    let expected = lines_with_text(&String::from_utf8_lossy(raw), line);
    if !expected.is_empty() && !expected.contains(&err.0) {
        return Err(format!(
            "rs274 rejects line {expected:?} ({message}) but cornerplan refuses line {}: {}",
            err.0, err.2
        ));
    }
    Ok(format!(
        "refused as rs274 refuses it ({message}): {}",
        err.2
    ))
}

#[test]
fn every_program_follows_linuxcncs_path_or_is_refused_as_rs274_refuses_it() {
    let rs274 = match Rs274::find() {
        Ok(r) => r,
        Err(why) => {
            eprintln!("skipped: {why}");
            return;
        }
    };
    let cases = cases();
    assert!(!cases.is_empty(), "no programs found under tests/data/ngc");
    let mut report = String::new();
    let mut unexpected = Vec::new();
    for case in &cases {
        let known = KNOWN_FAILURES.iter().find(|(n, _)| *n == case.name);
        let verdict = check(&rs274, case);
        let _ = match &verdict {
            Ok(what) => writeln!(report, "  ok    {}: {what}", case.name),
            Err(why) => writeln!(report, "  FAIL  {}: {why}", case.name),
        };
        match (&verdict, known) {
            (Err(why), None) => unexpected.push(format!("{}: {why}", case.name)),
            (Err(why), Some((_, word))) if !why.contains(word) => unexpected.push(format!(
                "{}: fails for another reason than the listed {word:?}: {why}",
                case.name
            )),
            (Ok(_), Some(_)) => unexpected.push(format!(
                "{}: now follows rs274, remove it from KNOWN_FAILURES",
                case.name
            )),
            _ => {}
        }
    }
    eprintln!("rs274 comparison, {} programs:\n{report}", cases.len());
    assert!(
        unexpected.is_empty(),
        "{} of {} programs:\n{}",
        unexpected.len(),
        cases.len(),
        unexpected.join("\n")
    );
}

// ---------------------------------------------------------------------------------------
// The harness's own parts, against hand-computed values.

#[test]
fn canonical_output_parses_into_machine_coordinates() {
    // A G20 program: inch coordinates, a G5x offset of 1 in X, a G92 offset of -0.5 in Y,
    // a tool length offset of 0.1 in, a 90° CCW arc in XY and a dwell.
    let text = "\
    1 N..... USE_LENGTH_UNITS(CANON_UNITS_INCHES)
    2 N..... SET_G5X_OFFSET(1, 1.0000, 0.0000, 0.0000, 0.0000, 0.0000, 0.0000)
    3 N..... SET_G92_OFFSET(0.0000, -0.5000, 0.0000, 0.0000, 0.0000, 0.0000)
    4 N..... STRAIGHT_TRAVERSE(1.0000, 0.0000, 2.0000, 0.0000, 0.0000, 0.0000)
    5 N..... USE_TOOL_LENGTH_OFFSET(0.0000 0.0000 0.1000, 0.0000 0.0000 0.0000, 0.0000 0.0000 0.0000)
    6 N..... STRAIGHT_FEED(2.0000, 0.0000, 2.0000, 0.0000, 0.0000, 0.0000)
    7 N..... ARC_FEED(1.0000, 1.0000, 1.0000, 0.0000, 1, 1.0000, 0.0000, 0.0000, 0.0000)
    8 N..... DWELL(0.5000)
    9 N..... COMMENT(\"interpreter: continuing\")
";
    let p = parse_canon(text, 0.001).unwrap();
    let mm = |v: [f64; 3]| v.map(|c| c * 25.4);
    // Machine = canonical + G92 + G5x (+ tool length from line 5 on).
    assert_eq!(p.points[0], [0.0; 3]);
    assert_eq!(p.points[1], mm([2.0, -0.5, 2.0]));
    assert_eq!(p.points[2], mm([3.0, -0.5, 2.1]));
    let end = *p.points.last().unwrap();
    for (a, b) in end.iter().zip(mm([2.0, 0.5, 1.1])) {
        assert!((a - b).abs() < 1e-12, "{end:?}");
    }
    // The arc: centre canonical (1, 0), radius 1 in, from angle 0 to 90° CCW, Z from 2 to 1:
    // every chord point on the cylinder of radius 25.4 mm about machine (2, -0.5) in.
    let arc = &p.points[3..];
    assert!(arc.len() > 10);
    for q in arc {
        let r = (q[0] - 2.0 * 25.4).hypot(q[1] + 0.5 * 25.4);
        assert!((r - 25.4).abs() < 1e-9, "{q:?}");
        assert!(q[0] <= 3.0 * 25.4 + 1e-9 && q[1] >= -0.5 * 25.4 - 1e-9);
    }
    // The helix: Z falls linearly with the angle, from 2.1 in at 0° to 1.1 in at 90°.
    for q in arc {
        let angle = (q[1] + 0.5 * 25.4).atan2(q[0] - 2.0 * 25.4);
        let z = (2.1 - angle / std::f64::consts::FRAC_PI_2) * 25.4;
        assert!((q[2] - z).abs() < 1e-9, "{q:?}: z {z}");
    }
    assert_eq!(p.dwell_s, 0.5);
}

#[test]
fn arc_feed_argument_order_in_each_plane() {
    // rs274 prints, for `G17 G0 X10 Y2 Z3` then `G2 X20 Y2 I5 J0`:
    // ARC_FEED(20, 2, 15, 2, -1, 3, ...): first end, second end, first centre, second
    // centre, turns (−1 = clockwise), the normal axis's end. The half circle passes
    // (15, 7) (clockwise from (10, 2) about (15, 2) goes through +Y).
    let pts = flatten_arc(
        [10.0, 2.0, 3.0],
        [20.0, 2.0, 3.0],
        [15.0, 2.0],
        -1.0,
        [0, 1, 2],
        1e-4,
    );
    let top = pts.iter().map(|p| p[1]).fold(f64::MIN, f64::max);
    assert!((top - 7.0).abs() < 1e-3, "{top}");
    // G18 (`G18 G2 X30 Z-1 I5 K0` from X20 Y2 Z-1) prints ARC_FEED(-1, 30, -1, 25, -1, 2):
    // first = Z, second = X, normal = Y (Z × X = Y). −1 is clockwise about +Y, i.e. seen
    // from +Y, as LinuxCNC's G2 in G18: from X20 about (X25, Z-1) through Z = −6.
    let pts = flatten_arc(
        [20.0, 2.0, -1.0],
        [30.0, 2.0, -1.0],
        [-1.0, 25.0],
        -1.0,
        [2, 0, 1],
        1e-4,
    );
    let zmin = pts.iter().map(|p| p[2]).fold(f64::MAX, f64::min);
    let zmax = pts.iter().map(|p| p[2]).fold(f64::MIN, f64::max);
    assert!(pts.iter().all(|p| p[1] == 2.0));
    assert!(
        (zmin + 6.0).abs() < 1e-3 && zmax <= -1.0 + 1e-9,
        "{zmin} {zmax}"
    );
    // G19 `G2 Y10 Z-1 J4 K0` from Y2: ARC_FEED(10, -1, 6, -1, -1, 30): first = Y,
    // second = Z, normal = X; clockwise about +X from Y2 about (Y6, Z-1) passes Z = +3.
    let pts = flatten_arc(
        [30.0, 2.0, -1.0],
        [30.0, 10.0, -1.0],
        [6.0, -1.0],
        -1.0,
        [1, 2, 0],
        1e-4,
    );
    let zmax = pts.iter().map(|p| p[2]).fold(f64::MIN, f64::max);
    assert!((zmax - 3.0).abs() < 1e-3, "{zmax}");
    // Two full turns of a helix: P2, start = end.
    let pts = flatten_arc(
        [1.0, 0.0, 0.0],
        [1.0, 0.0, -2.0],
        [0.0, 0.0],
        2.0,
        [0, 1, 2],
        1e-4,
    );
    let len: f64 = std::iter::once([1.0, 0.0, 0.0])
        .chain(pts.iter().copied())
        .collect::<Vec<_>>()
        .windows(2)
        .map(|w| norm(sub(w[1], w[0])))
        .sum();
    let exact = (2.0 * std::f64::consts::TAU).hypot(2.0);
    assert!((len - exact).abs() < 1e-3, "{len} vs {exact}");
}

#[test]
fn following_fails_on_a_skipped_segment_and_an_early_end() {
    // A spike out to (0, 5) and back, between two long stretches.
    let path = [
        [0.0, 0.0, 0.0],
        [10.0, 0.0, 0.0],
        [10.0, 5.0, 0.0],
        [10.0, 0.0, 0.0],
        [20.0, 0.0, 0.0],
    ];
    let walk = |pts: &[[f64; 3]]| -> Vec<[f64; 3]> {
        let mut out = vec![pts[0]];
        for w in pts.windows(2) {
            let steps = (norm(sub(w[1], w[0])) / 0.05).ceil().max(1.0) as usize;
            for k in 1..=steps {
                let f = k as f64 / steps as f64;
                out.push([
                    w[0][0] + f * (w[1][0] - w[0][0]),
                    w[0][1] + f * (w[1][1] - w[0][1]),
                    0.0,
                ]);
            }
        }
        out
    };
    assert_eq!(follow(&path, &walk(&path), 0.01, 0.005), None);
    // Skipping the spike: every sample is on the path, but progress jumps 10 mm.
    let skipped = walk(&[path[0], path[1], path[4]]);
    let why = follow(&path, &skipped, 0.01, 0.005).expect("a skipped spike fails");
    assert!(why.contains("mm from the stretch"), "{why}");
    // A closed square run only halfway and back: ends at the right point too early.
    let square = [
        [0.0, 0.0, 0.0],
        [5.0, 0.0, 0.0],
        [5.0, 5.0, 0.0],
        [0.0, 5.0, 0.0],
        [0.0, 0.0, 0.0],
    ];
    let back = walk(&[square[0], square[1], square[0]]);
    assert!(follow(&square, &back, 0.01, 0.005).is_some());
    // Every sample but the last 0.008 mm off the path passes, 0.012 mm fails; the last
    // one 0.004 mm from the end passes, 0.006 mm fails.
    let off = |d: f64, d_end: f64| {
        let mut v = walk(&path);
        let n = v.len();
        for p in &mut v[..n - 1] {
            p[2] += d;
        }
        v[n - 1][2] += d_end;
        v
    };
    assert_eq!(follow(&path, &off(0.008, 0.004), 0.01, 0.005), None);
    let why = follow(&path, &off(0.012, 0.0), 0.01, 0.005).unwrap();
    assert!(why.contains("0.0120 mm"), "{why}");
    let why = follow(&path, &off(0.0, 0.006), 0.01, 0.005).unwrap();
    assert!(why.contains("the last sample"), "{why}");
}

#[test]
fn words_are_stripped_outside_comments_only() {
    let src = "G92 E0 (E is extrusion)\nG1 X1 E0.5 F100 ; E here stays\nM107\nM31 G0 X1\n";
    assert_eq!(
        strip_words(src, &['E']),
        "\nG1 X1 F100 ; E here stays\nM107\nM31 G0 X1\n"
    );
    assert_eq!(
        strip_m_code("M107\nM31 G0 X1 (M31)\nM310\n", 31),
        "M107\n G0 X1 (M31)\nM310\n"
    );
    assert_eq!(foreign_m_code("Unknown m code used: M31"), Some(31));
    assert_eq!(foreign_m_code("Unknown m code used: M104"), Some(104));
    assert_eq!(foreign_m_code("Unknown g code used"), None);
}

/// The G and M codes a program uses (comments removed), as "G1", "G91.1", "M30".
fn codes_used(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for line in text.lines() {
        let mut code = String::new();
        let mut depth = 0;
        for c in line.chars() {
            match c {
                '(' => depth += 1,
                ')' if depth > 0 => depth -= 1,
                ';' if depth == 0 => break,
                c if depth == 0 && !c.is_whitespace() => code.push(c.to_ascii_uppercase()),
                _ => {}
            }
        }
        let b = code.as_bytes();
        for i in 0..b.len() {
            if b[i] != b'G' && b[i] != b'M' {
                continue;
            }
            let num: String = code[i + 1..]
                .chars()
                .take_while(|c| c.is_ascii_digit() || *c == '.')
                .collect();
            if let Ok(v) = num.parse::<f64>() {
                out.push(format!("{}{v}", b[i] as char));
            }
        }
    }
    out
}

#[test]
fn gcode_table_names_programs_that_use_the_code() {
    let doc = super::common::read(&root().join("docs/gcode.md"));
    let dir = root().join("tests/data/ngc");
    let mut checked = 0;
    for row in doc.lines().filter(|l| l.starts_with('|')) {
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        if cells.len() < 6
            || cells[1] == "code"
            || cells[1] == "word"
            || cells[1].starts_with("---")
        {
            continue;
        }
        // The row's codes: "G2, G3" → G2 G3; a range "G54–G59" by its first code.
        let wanted: Vec<String> = cells[1]
            .split(',')
            .filter_map(|t| {
                let t = t.trim().split('–').next()?.split(' ').next()?;
                let (letter, num) = t.split_at(1);
                let v: f64 = num.parse().ok()?;
                matches!(letter, "G" | "M").then(|| format!("{letter}{v}"))
            })
            .collect();
        for prog in cells[4].split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let path = dir.join(prog);
            assert!(
                path.is_file(),
                "docs/gcode.md names {prog}, not in tests/data/ngc"
            );
            if wanted.is_empty() {
                continue;
            }
            let used = codes_used(&super::common::read(&path));
            assert!(
                wanted.iter().any(|w| used.contains(w)),
                "docs/gcode.md: {prog} is said to verify {} but uses none of {wanted:?}",
                cells[1]
            );
            checked += 1;
        }
    }
    assert!(checked > 20, "only {checked} table entries checked");
}
