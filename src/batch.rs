//! Batch runs: which files a set of inputs names, where each one's output goes, the
//! summary of a run and its exit code.
//!
//! Everything here is a pure function of its arguments except [`discover`], which only
//! lists folders. Planning the files and writing the outputs is the binary's job.

use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io;
use std::path::{Path, PathBuf};

/// File name extensions taken as G-code when walking a folder (compared without case).
pub const EXTENSIONS: [&str; 5] = ["nc", "ngc", "gcode", "tap", "cnc"];

/// One file to plan.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Job {
    /// The file as found (the given folder joined with the relative path).
    pub input: PathBuf,
    /// Its path relative to the folder it was found in (just its name for a given file).
    pub rel: PathBuf,
    /// A folder that could not be listed: the job fails with this message.
    pub problem: Option<String>,
}

impl Job {
    /// The name used in messages and in the summary.
    pub fn display(&self) -> String {
        self.input.display().to_string()
    }
}

/// Why a set of inputs cannot be run at all (a usage error).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DiscoverError {
    #[error(
        "{first} and {second} would both be written to {output}: give them in separate runs or rename one"
    )]
    SameOutput {
        first: String,
        second: String,
        output: String,
    },
    #[error("no G-code files (.nc .ngc .gcode .tap .cnc) found in {inputs}")]
    Nothing { inputs: String },
}

/// Whether `path` has one of the G-code [`EXTENSIONS`].
pub fn is_gcode(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| EXTENSIONS.iter().any(|x| e.eq_ignore_ascii_case(x)))
}

/// The output path of a job, relative to the output folder: its relative path with the
/// extension replaced by `ext` (`part/a.ngc` → `part/a.csv`).
pub fn output_rel(rel: &Path, ext: &str) -> PathBuf {
    rel.with_extension(ext)
}

/// The files that `inputs` name, in a fixed order: inputs as given; inside a folder,
/// depth first with entries sorted by name. A given file is taken whatever its
/// extension; inside folders only G-code extensions count. Names starting with `.` and
/// symbolic links to folders are skipped (no hidden files, no link loops). A G-code name
/// that is not a regular file (a FIFO, a device), a dangling link or a link loop becomes a
/// job with a problem: reported, never opened. A given path that does not exist is kept
/// as a file, so that it fails on its own.
pub fn discover(inputs: &[PathBuf]) -> Vec<Job> {
    let mut jobs = Vec::new();
    for input in inputs {
        if input.is_dir() {
            walk(input, Path::new(""), &mut jobs);
        } else {
            let rel = input
                .file_name()
                .map_or_else(|| PathBuf::from("input"), PathBuf::from);
            jobs.push(Job {
                input: input.clone(),
                rel,
                problem: None,
            });
        }
    }
    jobs
}

fn walk(root: &Path, rel: &Path, jobs: &mut Vec<Job>) {
    let dir = root.join(rel);
    let entries = match std::fs::read_dir(&dir).and_then(|rd| rd.collect::<io::Result<Vec<_>>>()) {
        Ok(e) => e,
        Err(e) => {
            jobs.push(Job {
                input: dir.clone(),
                rel: rel.to_path_buf(),
                problem: Some(format!("cannot list folder {}: {e}", dir.display())),
            });
            return;
        }
    };
    let mut entries: Vec<(std::ffi::OsString, Entry)> = entries
        .into_iter()
        .filter(|e| !e.file_name().to_string_lossy().starts_with('.'))
        .filter_map(|e| Some((e.file_name(), classify(&e)?)))
        .collect();
    entries.sort_by(|a, b| a.0.cmp(&b.0));
    for (name, entry) in entries {
        let child = rel.join(&name);
        match entry {
            Entry::Dir => walk(root, &child, jobs),
            _ if !is_gcode(&child) => {}
            Entry::File => jobs.push(Job {
                input: root.join(&child),
                rel: child,
                problem: None,
            }),
            Entry::Bad(why) => {
                let input = root.join(&child);
                let problem = Some(format!("{}: {why}", input.display()));
                jobs.push(Job {
                    input,
                    rel: child,
                    problem,
                })
            }
        }
    }
}

/// What a folder entry is to the walk.
enum Entry {
    Dir,
    File,
    /// Not planned, reported: why.
    Bad(String),
}

/// A folder entry: a folder to walk, a regular file (or a link to one), or something
/// that is reported rather than opened: a FIFO (opening it would wait for a writer), a
/// socket or a device, a dangling link or a link loop. Links to folders are skipped
/// (None), so that a link cannot make the walk go round.
fn classify(e: &std::fs::DirEntry) -> Option<Entry> {
    let ft = e.file_type().ok()?;
    if ft.is_dir() {
        return Some(Entry::Dir);
    }
    if ft.is_file() {
        return Some(Entry::File);
    }
    if !ft.is_symlink() {
        return Some(Entry::Bad(special(&ft)));
    }
    match std::fs::metadata(e.path()) {
        Ok(m) if m.is_dir() => None,
        Ok(m) if m.is_file() => Some(Entry::File),
        Ok(m) => Some(Entry::Bad(format!("a link to {}", special(&m.file_type())))),
        Err(err) => {
            let target = std::fs::read_link(e.path())
                .map(|t| t.display().to_string())
                .unwrap_or_default();
            Some(Entry::Bad(if is_loop(&err) {
                format!("a symbolic link loop (through {target}): skipped; fix or remove the link")
            } else if err.kind() == io::ErrorKind::NotFound {
                format!("a dangling symbolic link (its target {target} does not exist): skipped; fix or remove the link")
            } else {
                format!("cannot follow the symbolic link to {target}: {err}")
            }))
        }
    }
}

fn is_loop(err: &io::Error) -> bool {
    // ELOOP is 40 on Linux, 62 on the BSDs and macOS.
    let eloop = if cfg!(target_os = "linux") { 40 } else { 62 };
    err.raw_os_error() == Some(eloop)
}

/// What a file that is not regular is, with what the walk does about it.
fn special(ft: &std::fs::FileType) -> String {
    #[cfg(unix)]
    let kind = {
        use std::os::unix::fs::FileTypeExt;
        if ft.is_fifo() {
            "a FIFO (named pipe)"
        } else if ft.is_socket() {
            "a socket"
        } else if ft.is_block_device() || ft.is_char_device() {
            "a device"
        } else {
            "not a regular file"
        }
    };
    #[cfg(not(unix))]
    let kind = {
        let _ = ft;
        "not a regular file"
    };
    format!("{kind}, not a regular file: skipped (give it on the command line to read it)")
}

/// Checks that no two jobs write the same output (`ext` is the output extension) and
/// that there is something to do.
pub fn check_jobs(jobs: &[Job], inputs: &[PathBuf], ext: &str) -> Result<(), DiscoverError> {
    if jobs.is_empty() {
        return Err(DiscoverError::Nothing {
            inputs: inputs
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
        });
    }
    let mut seen: BTreeMap<PathBuf, &Job> = BTreeMap::new();
    for job in jobs.iter().filter(|j| j.problem.is_none()) {
        let out = output_rel(&job.rel, ext);
        if let Some(first) = seen.get(&out) {
            return Err(DiscoverError::SameOutput {
                first: first.display(),
                second: job.display(),
                output: out.display().to_string(),
            });
        }
        seen.insert(out, job);
    }
    Ok(())
}

/// Whether a file was planned.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Status {
    #[serde(rename = "ok")]
    Ok,
    #[serde(rename = "FAILED")]
    Failed,
}

/// One line of the summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    pub file: String,
    pub status: Status,
    /// Straight blocks planned (arcs count as their chords).
    pub blocks: Option<usize>,
    /// Rows of the written command.
    pub samples: Option<usize>,
    /// Programmed cycle time, s (t = 0 to the end of the last block).
    pub cycle_time_s: Option<f64>,
    /// Largest junction δ̂ = Σₐ δ̂ₐ², mm².
    pub max_delta_mm2: Option<f64>,
    /// Parser and planner warnings.
    pub warnings: usize,
    /// For a failure: the first line of its message (`file:line:col: what`).
    pub error: Option<String>,
}

impl Row {
    pub fn ok(
        file: String,
        blocks: usize,
        samples: usize,
        cycle_time_s: f64,
        max_delta_mm2: f64,
        warnings: usize,
    ) -> Row {
        Row {
            file,
            status: Status::Ok,
            blocks: Some(blocks),
            samples: Some(samples),
            cycle_time_s: Some(cycle_time_s),
            max_delta_mm2: Some(max_delta_mm2),
            warnings,
            error: None,
        }
    }

    /// A failed file; only the first line of `message` is kept.
    pub fn failed(file: String, message: &str, warnings: usize) -> Row {
        Row {
            file,
            status: Status::Failed,
            blocks: None,
            samples: None,
            cycle_time_s: None,
            max_delta_mm2: None,
            warnings,
            error: Some(message.lines().next().unwrap_or("").to_string()),
        }
    }
}

/// Formats of the `--summary` file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SummaryFormat {
    Json,
    Csv,
}

impl SummaryFormat {
    /// The format a file name asks for by its extension (`.json`, `.csv`).
    pub fn from_path(path: &Path) -> Option<SummaryFormat> {
        let ext = path.extension()?.to_str()?;
        if ext.eq_ignore_ascii_case("json") {
            Some(SummaryFormat::Json)
        } else if ext.eq_ignore_ascii_case("csv") {
            Some(SummaryFormat::Csv)
        } else {
            None
        }
    }
}

#[derive(Serialize)]
struct JsonSummary<'a> {
    files: usize,
    ok: usize,
    failed: usize,
    rows: &'a [Row],
}

/// The summary as JSON: `{"files", "ok", "failed", "rows": [Row...]}`, numbers as
/// shortest round-trip decimals.
pub fn write_json(w: &mut dyn io::Write, rows: &[Row]) -> io::Result<()> {
    let ok = rows.iter().filter(|r| r.status == Status::Ok).count();
    let s = JsonSummary {
        files: rows.len(),
        ok,
        failed: rows.len() - ok,
        rows,
    };
    serde_json::to_writer_pretty(&mut *w, &s)?;
    w.write_all(b"\n")
}

/// The summary as CSV with a header; missing numbers of failed files are empty fields.
pub fn write_csv(w: &mut dyn io::Write, rows: &[Row]) -> io::Result<()> {
    let mut out = csv::Writer::from_writer(w);
    for r in rows {
        out.serialize(r).map_err(io::Error::other)?;
    }
    if rows.is_empty() {
        out.write_record([
            "file",
            "status",
            "blocks",
            "samples",
            "cycle_time_s",
            "max_delta_mm2",
            "warnings",
            "error",
        ])
        .map_err(io::Error::other)?;
    }
    out.flush()
}

/// The summary as a text table for a terminal: one line per file and a totals line.
pub fn table(rows: &[Row]) -> String {
    let header = [
        "file",
        "status",
        "blocks",
        "samples",
        "cycle s",
        "max δ̂ mm²",
        "warnings",
    ];
    let num = |v: Option<String>| v.unwrap_or_else(|| "-".to_string());
    let cells: Vec<[String; 7]> = rows
        .iter()
        .map(|r| {
            [
                r.file.clone(),
                match r.status {
                    Status::Ok => "ok".to_string(),
                    Status::Failed => "FAILED".to_string(),
                },
                num(r.blocks.map(|v| v.to_string())),
                num(r.samples.map(|v| v.to_string())),
                num(r.cycle_time_s.map(|v| format!("{v:.3}"))),
                num(r.max_delta_mm2.map(|v| format!("{v:.3}"))),
                r.warnings.to_string(),
            ]
        })
        .collect();
    let mut width = header.map(|h| h.chars().count());
    for c in &cells {
        for (w, s) in width.iter_mut().zip(c) {
            *w = (*w).max(s.chars().count());
        }
    }
    let mut out = String::new();
    let line = |out: &mut String, c: &[String; 7], extra: Option<&str>| {
        for (i, (s, w)) in c.iter().zip(width).enumerate() {
            let pad = w - s.chars().count();
            if i < 2 {
                out.push_str(s);
                out.extend(std::iter::repeat_n(' ', pad));
            } else {
                out.extend(std::iter::repeat_n(' ', pad));
                out.push_str(s);
            }
            if i < 6 {
                out.push_str("  ");
            }
        }
        if let Some(e) = extra {
            out.push_str("  ");
            out.push_str(e);
        }
        let trimmed = out.trim_end().len();
        out.truncate(trimmed);
        out.push('\n');
    };
    line(&mut out, &header.map(String::from), None);
    for (c, r) in cells.iter().zip(rows) {
        line(&mut out, c, r.error.as_deref());
    }
    let ok = rows.iter().filter(|r| r.status == Status::Ok).count();
    let _ = writeln!(
        out,
        "{} files: {ok} ok, {} failed",
        rows.len(),
        rows.len() - ok
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows() -> Vec<Row> {
        vec![
            Row::ok("a/b.nc".into(), 12, 3456, 1.25, 2.5, 1),
            Row::failed(
                "c.ngc".into(),
                "c.ngc:3:5: unsupported word G41\nG1 G41\n    ^^^",
                0,
            ),
        ]
    }

    #[test]
    fn output_names_replace_the_extension() {
        assert_eq!(
            output_rel(Path::new("part/a.ngc"), "csv"),
            PathBuf::from("part/a.csv")
        );
        assert_eq!(
            output_rel(Path::new("noext"), "csv"),
            PathBuf::from("noext.csv")
        );
        assert_eq!(
            output_rel(Path::new("a.b.nc"), "json"),
            PathBuf::from("a.b.json")
        );
        assert!(is_gcode(Path::new("x/A.NGC")));
        assert!(is_gcode(Path::new("x.tap")));
        assert!(!is_gcode(Path::new("x.csv")));
        assert!(!is_gcode(Path::new("nc")));
    }

    #[test]
    fn two_jobs_with_one_output_are_refused() {
        let job = |input: &str, rel: &str| Job {
            input: input.into(),
            rel: rel.into(),
            problem: None,
        };
        let jobs = [job("d1/a.nc", "a.nc"), job("d2/a.ngc", "a.ngc")];
        let e = check_jobs(&jobs, &[], "csv").unwrap_err();
        assert_eq!(
            e.to_string(),
            "d1/a.nc and d2/a.ngc would both be written to a.csv: give them in separate runs or rename one"
        );
        assert!(check_jobs(&jobs[..1], &[], "csv").is_ok());
        assert!(matches!(
            check_jobs(&[], &["empty".into()], "csv"),
            Err(DiscoverError::Nothing { .. })
        ));
    }

    #[test]
    fn discovery_walks_sorted_and_keeps_the_layout() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path();
        for f in [
            "b.nc",
            "a.ngc",
            "sub/c.gcode",
            "sub/z/d.TAP",
            "notes.txt",
            ".hidden.nc",
        ] {
            let p = root.join(f);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(p, "G0 X1\n").unwrap();
        }
        let jobs = discover(&[root.to_path_buf(), root.join("notes.txt")]);
        let rels: Vec<String> = jobs.iter().map(|j| j.rel.display().to_string()).collect();
        assert_eq!(
            rels,
            ["a.ngc", "b.nc", "sub/c.gcode", "sub/z/d.TAP", "notes.txt"]
        );
        assert_eq!(jobs[2].input, root.join("sub/c.gcode"));
        assert!(jobs.iter().all(|j| j.problem.is_none()));
    }

    #[test]
    fn summary_serializes_to_json_csv_and_a_table() {
        let mut json = Vec::new();
        write_json(&mut json, &rows()).unwrap();
        let v: serde_json::Value = serde_json::from_slice(&json).unwrap();
        assert_eq!(v["files"], 2);
        assert_eq!(v["failed"], 1);
        assert_eq!(v["rows"][0]["status"], "ok");
        assert_eq!(v["rows"][0]["max_delta_mm2"], 2.5);
        assert_eq!(v["rows"][1]["status"], "FAILED");
        assert_eq!(v["rows"][1]["error"], "c.ngc:3:5: unsupported word G41");
        assert!(v["rows"][1]["blocks"].is_null());

        let mut csv = Vec::new();
        write_csv(&mut csv, &rows()).unwrap();
        assert_eq!(
            String::from_utf8(csv).unwrap(),
            "file,status,blocks,samples,cycle_time_s,max_delta_mm2,warnings,error\n\
             a/b.nc,ok,12,3456,1.25,2.5,1,\n\
             c.ngc,FAILED,,,,,0,c.ngc:3:5: unsupported word G41\n"
        );

        let t = table(&rows());
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(
            lines,
            [
                "file    status  blocks  samples  cycle s  max δ̂ mm²  warnings",
                "a/b.nc  ok          12     3456    1.250       2.500         1",
                "c.ngc   FAILED       -        -        -           -         0  c.ngc:3:5: unsupported word G41",
                "2 files: 1 ok, 1 failed",
            ]
        );
    }
}
