//! Output safety: files that appear whole or not at all, temporary files that never
//! outlive the run (signals, panics, failed renames, an abort), outputs that never
//! overwrite an input or each other, and standard output written without panicking.
//!
//! A file output is written to an *unnamed* temporary file in the target's folder
//! (Linux `O_TMPFILE`): it has no name until [`Staged::commit`] links it under a short
//! temporary name and renames that over the target, so a run killed at any point before
//! (SIGKILL, an out-of-memory abort) leaves nothing; the kernel frees the file when the
//! process ends. Where unnamed files are not available (another OS, a file system
//! without them, no /proc), the temporary file is named from the start. Every named
//! temporary file is in a registry that the signal handler (SIGINT, SIGTERM, SIGHUP)
//! and the panic hook empty before the process ends; only SIGKILL or an abort between
//! the link and the rename (two system calls) can leave one behind.

use anyhow::{bail, Context, Result};
use cornerplan::batch::{self, Job, Row};
use std::collections::hash_map::DefaultHasher;
use std::ffi::OsString;
use std::fs::File;
use std::hash::{Hash, Hasher};
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

/// Named temporary files alive now (removed on a signal or a panic).
static LIVE: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());
/// Standard output was closed when the process started (`>&-`).
static STDOUT_CLOSED: AtomicBool = AtomicBool::new(false);
/// A batch catches panics per file: the panic hook then leaves the temporary files to
/// the unwinding (each job removes its own), as other jobs are still writing theirs.
static PANICS_CAUGHT: AtomicBool = AtomicBool::new(false);
/// Makes the temporary names of one process distinct.
static SERIAL: AtomicUsize = AtomicUsize::new(0);

fn live() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    LIVE.lock().unwrap_or_else(|e| e.into_inner())
}

fn register(path: &Path) {
    live().push(path.to_path_buf());
}

fn unregister(path: &Path) {
    live().retain(|p| p != path);
}

/// Removes every named temporary file still registered.
pub fn remove_temporaries() {
    for p in live().drain(..) {
        let _ = std::fs::remove_file(p);
    }
}

/// Exit status of a run ended by signal `sig`: 128 + its number (SIGHUP 129, SIGINT 130,
/// SIGTERM 143), as a shell reports it.
pub fn signal_exit_code(sig: i32) -> i32 {
    128 + sig
}

/// Sets up what every run needs before it opens a file: standard streams that a file
/// cannot take the place of, the panic hook and the signal handler.
pub fn install_guards() {
    reserve_standard_streams();
    std::panic::set_hook(Box::new(|info| {
        let payload = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown cause".to_string());
        let place = info
            .location()
            .map(|l| format!(" at {}:{}", l.file(), l.line()))
            .unwrap_or_default();
        eprintln!(
            "cornerplan: internal error: {payload}{place}. This is a bug in cornerplan; \
             please report it with the command and input that caused it."
        );
        if std::env::var_os("RUST_BACKTRACE").is_some() {
            eprintln!("{}", std::backtrace::Backtrace::force_capture());
        }
        if !PANICS_CAUGHT.load(Ordering::SeqCst) {
            remove_temporaries();
        }
    }));
    #[cfg(unix)]
    {
        use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
        match signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP]) {
            Ok(mut signals) => {
                let spawned = std::thread::Builder::new()
                    .name("signals".into())
                    .spawn(move || {
                        if let Some(sig) = signals.forever().next() {
                            remove_temporaries();
                            std::process::exit(signal_exit_code(sig));
                        }
                    });
                if let Err(e) = spawned {
                    eprintln!("cornerplan: warning: no signal handler ({e}): an interrupted run may leave a temporary file");
                }
            }
            Err(e) => eprintln!(
                "cornerplan: warning: no signal handler ({e}): an interrupted run may leave a temporary file"
            ),
        }
    }
}

/// Panics are caught per file from now on (batch mode): see [`PANICS_CAUGHT`].
pub fn panics_are_caught() {
    PANICS_CAUGHT.store(true, Ordering::SeqCst);
}

/// Notes a standard output that was closed when the process started (`>&-`), which is
/// then an error to write to. Rust's runtime gives a closed standard stream /dev/null
/// opened for reading and writing before `main` (so that no file opened later becomes
/// it); a shell's `>/dev/null` opens it for writing only. Standard output being
/// /dev/null opened read-write is therefore taken as closed.
fn reserve_standard_streams() {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        // SAFETY: fcntl(F_GETFL) only queries the descriptor.
        let flags = unsafe { libc::fcntl(1, libc::F_GETFL) };
        let closed = if flags == -1 {
            true
        } else if flags & libc::O_ACCMODE == libc::O_RDWR {
            // SAFETY: fstat fills the zeroed struct for descriptor 1.
            let mut st: libc::stat = unsafe { std::mem::zeroed() };
            let ok = unsafe { libc::fstat(1, &mut st) } == 0;
            ok && std::fs::metadata("/dev/null")
                .is_ok_and(|m| m.dev() == st.st_dev as u64 && m.ino() == st.st_ino as u64)
        } else {
            false
        };
        if closed {
            STDOUT_CLOSED.store(true, Ordering::SeqCst);
        }
    }
}

/// The error of writing to a standard output that was closed when the run started.
fn stdout_closed_error() -> io::Error {
    io::Error::other(
        "standard output is closed (the command was started with >&-): nowhere to write; \
         redirect it to a file, a pipe or /dev/null",
    )
}

/// Whether standard output can take the run's product; an error if it was closed.
pub fn check_stdout() -> io::Result<()> {
    if STDOUT_CLOSED.load(Ordering::SeqCst) {
        return Err(stdout_closed_error());
    }
    Ok(())
}

/// Writes `bytes` to standard output and flushes; an error instead of a panic when it
/// cannot (closed pipe, full device, closed at start).
pub fn print_bytes(bytes: &[u8]) -> io::Result<()> {
    check_stdout()?;
    let mut out = io::stdout().lock();
    out.write_all(bytes)
        .and_then(|_| out.flush())
        .map_err(|e| io::Error::new(e.kind(), format!("cannot write to standard output: {e}")))
}

/// [`print_bytes`] of text.
pub fn print(text: &str) -> io::Result<()> {
    print_bytes(text.as_bytes())
}

/// `println!` that returns the error instead of panicking.
#[macro_export]
macro_rules! outln {
    () => { $crate::cli::output::print("\n") };
    ($($arg:tt)*) => { $crate::cli::output::print(&format!("{}\n", format_args!($($arg)*))) };
}

/// Whether an error is standard output (or a FIFO) closed by its reader (`| head`):
/// the run then ends quietly with exit 0.
pub fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<io::Error>()
            .is_some_and(|io| io.kind() == io::ErrorKind::BrokenPipe)
    })
}

/// Whether a path names standard input or output.
pub fn is_std(path: &Path) -> bool {
    path.as_os_str() == "-"
}

/// What identifies a file on disk: device and inode when it exists (links, hard links
/// and different spellings of one file agree), else the canonical folder and the name.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Identity {
    Inode(u64, u64),
    Path(PathBuf),
}

/// The identity of `path` (following symbolic links).
pub fn identity(path: &Path) -> Identity {
    #[cfg(unix)]
    if let Ok(m) = std::fs::metadata(path) {
        use std::os::unix::fs::MetadataExt;
        return Identity::Inode(m.dev(), m.ino());
    }
    Identity::Path(canonical_target(path))
}

/// The absolute path that writing to `path` would create: the canonical form of its
/// folder joined with its name (through a dangling link, the path as given).
fn canonical_target(path: &Path) -> PathBuf {
    if let Ok(p) = std::fs::canonicalize(path) {
        return p;
    }
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let dir = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
    match path.file_name() {
        Some(n) => dir.join(n),
        None => dir,
    }
}

/// Refuses a set of named outputs where one is an input or two are one file. `inputs`
/// and `outputs` are (what, path) pairs such as ("-o", out.csv); `-` is skipped (two
/// outputs on standard output are refused by the caller).
pub fn check_distinct(inputs: &[(&str, &Path)], outputs: &[(&str, &Path)]) -> Result<()> {
    use std::collections::HashMap;
    let ids: HashMap<Identity, &Path> = inputs
        .iter()
        .filter(|(_, p)| !is_std(p))
        .map(|&(_, p)| (identity(p), p))
        .collect();
    let mut seen: HashMap<Identity, (&str, &Path)> = HashMap::new();
    for &(what, path) in outputs.iter().filter(|(_, p)| !is_std(p)) {
        let id = identity(path);
        if let Some(input) = ids.get(&id) {
            bail!(
                "{what} {} is the input {}{}: writing it would destroy the program; give another name",
                path.display(),
                input.display(),
                if path == *input { "" } else { " (the same file through a link)" }
            );
        }
        if let Some((other, other_path)) = seen.get(&id) {
            bail!(
                "{what} {} and {other} {} are the same file: each output needs its own name",
                path.display(),
                other_path.display()
            );
        }
        seen.insert(id, (what, path));
    }
    Ok(())
}

/// The temporary name of `name` in its folder: `.NAME.PID.N.tmp`, with a long NAME cut
/// and completed by a hash so that the whole stays within NAME_MAX (255 bytes).
fn temp_name(name: &std::ffi::OsStr) -> OsString {
    let text = name.to_string_lossy();
    let serial = SERIAL.fetch_add(1, Ordering::Relaxed);
    let suffix = format!(".{}.{serial}.tmp", std::process::id());
    const KEEP: usize = 96;
    let stem = if text.len() + suffix.len() + 1 > KEEP + 18 {
        let mut cut = KEEP;
        while !text.is_char_boundary(cut) {
            cut -= 1;
        }
        let mut h = DefaultHasher::new();
        name.hash(&mut h);
        format!("{}~{:016x}", &text[..cut], h.finish())
    } else {
        text.into_owned()
    };
    OsString::from(format!(".{stem}{suffix}"))
}

/// How the bytes of a [`Staged`] output are held until the commit.
enum Temp {
    /// The target itself (a FIFO or a device, which cannot be replaced).
    InPlace,
    /// An unnamed file (Linux `O_TMPFILE`); the handle is kept to link it by.
    Unnamed(File),
    /// A named temporary file, registered for removal.
    Named(PathBuf),
}

/// A file output being written: an unnamed or named temporary file in the target's
/// folder, put in place over it by [`Staged::commit`] (through a symbolic link, the
/// file it names is replaced and the link stays), or the target itself when it is not a
/// regular file (a FIFO, a device such as /dev/null), written in place. Dropped without
/// a commit, nothing is left.
pub struct Staged {
    target: PathBuf,
    dir: PathBuf,
    temp: Temp,
}

impl Staged {
    /// Opens where `target` is written.
    pub fn open(target: &Path) -> Result<(File, Staged)> {
        if target.is_dir() {
            bail!(
                "output {} is a directory; give a file name (for example {}/out.csv)",
                target.display(),
                target.display()
            );
        }
        if target.as_os_str().to_string_lossy().ends_with('/') {
            bail!(
                "output {} ends in '/', which names a folder; give a file name (for example {}out.csv)",
                target.display(),
                target.display()
            );
        }
        if std::fs::metadata(target).is_ok_and(|m| !m.is_file()) {
            let file = File::create(target)
                .with_context(|| format!("cannot open {} for writing", target.display()))?;
            let staged = Staged {
                target: target.to_path_buf(),
                dir: PathBuf::new(),
                temp: Temp::InPlace,
            };
            return Ok((file, staged));
        }
        let real = canonical_target(target);
        let dir = match real.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        if !dir.is_dir() {
            let why = if dir.exists() {
                "is a file, not a folder"
            } else {
                "does not exist; create it first"
            };
            bail!("cannot write {}: {} {why}", target.display(), dir.display());
        }
        if let Some(file) = unnamed_file(&dir) {
            let handle = file
                .try_clone()
                .with_context(|| format!("cannot write in {}", dir.display()))?;
            let staged = Staged {
                target: real,
                dir,
                temp: Temp::Unnamed(handle),
            };
            return Ok((file, staged));
        }
        let tmp = dir.join(temp_name(real.file_name().unwrap_or_default()));
        register(&tmp);
        let file = File::options()
            .write(true)
            .read(true)
            .create_new(true)
            .open(&tmp);
        let file = match file {
            Ok(f) => f,
            Err(e) => {
                unregister(&tmp);
                return Err(e).with_context(|| {
                    format!("cannot create {} (is the folder writable?)", tmp.display())
                });
            }
        };
        Ok((
            file,
            Staged {
                target: real,
                dir,
                temp: Temp::Named(tmp),
            },
        ))
    }

    /// Puts the finished file in place (not fsync'd, as cp does not: waiting for the disk
    /// would double the time of a large output). On failure nothing is left but the
    /// target as it was.
    pub fn commit(mut self) -> Result<()> {
        let tmp = match std::mem::replace(&mut self.temp, Temp::InPlace) {
            Temp::InPlace => return Ok(()),
            Temp::Named(tmp) => tmp,
            Temp::Unnamed(file) => {
                let tmp = self
                    .dir
                    .join(temp_name(self.target.file_name().unwrap_or_default()));
                register(&tmp);
                if let Err(e) = link_unnamed(&file, &tmp) {
                    unregister(&tmp);
                    return Err(e).with_context(|| {
                        format!("cannot give the output {} its name", self.target.display())
                    });
                }
                tmp
            }
        };
        let moved = std::fs::rename(&tmp, &self.target);
        if moved.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        unregister(&tmp);
        moved.with_context(|| format!("cannot write {}", self.target.display()))
    }

    /// Removes the temporary file of a failed run (a special file keeps what reached it).
    pub fn abandon(self) {}
}

impl Drop for Staged {
    fn drop(&mut self) {
        if let Temp::Named(tmp) = &self.temp {
            let _ = std::fs::remove_file(tmp);
            unregister(tmp);
        }
    }
}

/// An unnamed file in `dir` (Linux, where /proc lets it be linked later), else None.
#[cfg(target_os = "linux")]
fn unnamed_file(dir: &Path) -> Option<File> {
    use std::os::unix::ffi::OsStrExt;
    use std::os::unix::io::FromRawFd;
    if !Path::new("/proc/self/fd").is_dir() {
        return None;
    }
    let c = std::ffi::CString::new(dir.as_os_str().as_bytes()).ok()?;
    // SAFETY: a valid C string; the returned descriptor is owned by the File.
    let fd = unsafe {
        libc::open(
            c.as_ptr(),
            libc::O_TMPFILE | libc::O_RDWR | libc::O_CLOEXEC,
            0o666 as libc::c_uint,
        )
    };
    // SAFETY: fd is a fresh descriptor of this process.
    (fd >= 0).then(|| unsafe { File::from_raw_fd(fd) })
}

#[cfg(not(target_os = "linux"))]
fn unnamed_file(_dir: &Path) -> Option<File> {
    None
}

#[cfg(target_os = "linux")]
fn link_unnamed(file: &File, to: &Path) -> io::Result<()> {
    use std::os::unix::ffi::OsStrExt;
    use std::os::unix::io::AsRawFd;
    let from = std::ffi::CString::new(format!("/proc/self/fd/{}", file.as_raw_fd()))?;
    let to = std::ffi::CString::new(to.as_os_str().as_bytes())?;
    // SAFETY: two valid C strings.
    let r = unsafe {
        libc::linkat(
            libc::AT_FDCWD,
            from.as_ptr(),
            libc::AT_FDCWD,
            to.as_ptr(),
            libc::AT_SYMLINK_FOLLOW,
        )
    };
    if r == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

#[cfg(not(target_os = "linux"))]
fn link_unnamed(_file: &File, _to: &Path) -> io::Result<()> {
    Err(io::Error::other("unnamed files are not supported here"))
}

/// Writes `target` through [`Staged`], so that a failed run never leaves a partial file;
/// `-` writes to standard output.
pub fn write_atomically(
    target: &Path,
    fill: impl FnOnce(&mut dyn Write) -> io::Result<()>,
) -> Result<()> {
    if is_std(target) {
        check_stdout().context("cannot write to standard output")?;
        let mut w = io::BufWriter::with_capacity(1 << 20, io::stdout().lock());
        return fill(&mut w)
            .and_then(|_| w.flush())
            .context("cannot write to standard output");
    }
    let (file, staged) = Staged::open(target)?;
    let mut w = io::BufWriter::with_capacity(1 << 20, file);
    injected_fault("write", target);
    let written = fill(&mut w)
        .and_then(|_| w.flush())
        .with_context(|| format!("cannot write {}", target.display()));
    drop(w);
    match written {
        Ok(()) => staged.commit(),
        Err(e) => Err(e),
    }
}

/// Prints the batch table: not with `-q`; to standard error when `--summary -` has
/// standard output.
pub fn print_table(rows: &[Row], quiet: bool, summary: Option<&Path>) -> io::Result<()> {
    if quiet {
        return Ok(());
    }
    let table = batch::table(rows);
    if summary.is_some_and(is_std) {
        let mut err = io::stderr().lock();
        return err.write_all(table.as_bytes()).and_then(|_| err.flush());
    }
    print(&table)
}

/// Refuses a batch where a file's output (samples under `out_dir`, report under
/// `report_dir`) or the summary is one of the inputs, or the summary is one of the
/// outputs (also through links).
pub fn check_batch(
    jobs: &[Job],
    out_dir: &Path,
    report_dir: Option<&Path>,
    summary: Option<&Path>,
) -> Result<(), String> {
    let inputs: Vec<(&str, &Path)> = jobs
        .iter()
        .filter(|j| j.problem.is_none())
        .map(|j| ("input", j.input.as_path()))
        .collect();
    let mut paths = Vec::new();
    for j in jobs.iter().filter(|j| j.problem.is_none()) {
        paths.push(("-o", out_dir.join(batch::output_rel(&j.rel, "csv"))));
        if let Some(dir) = report_dir {
            paths.push(("--report", dir.join(batch::output_rel(&j.rel, "json"))));
        }
    }
    if let Some(s) = summary {
        paths.push(("--summary", s.to_path_buf()));
    }
    let outputs: Vec<(&str, &Path)> = paths.iter().map(|(w, p)| (*w, p.as_path())).collect();
    check_distinct(&inputs, &outputs).map_err(|e| e.to_string())
}

/// Runs `f`, turning a panic into the message of an internal error (the panic hook has
/// printed where it happened; the temporary files of `f` are removed by the unwinding).
pub fn catch_panic<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    panics_are_caught();
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).map_err(|p| {
        let what = p
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| p.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown cause".into());
        format!("internal error: {what} (a bug in cornerplan; the other files go on)")
    })
}

/// Fault injection for the tests of the panic paths (no input is known to panic):
/// with `CORNERPLAN_FAULT=POINT:NAME` in the environment, a write of a file named NAME
/// at POINT panics.
pub fn injected_fault(point: &str, target: &Path) {
    let Some(spec) = std::env::var_os("CORNERPLAN_FAULT") else {
        return;
    };
    let name = target.file_name().map(|n| n.to_string_lossy().into_owned());
    if let (Some(spec), Some(name)) = (spec.to_str(), name) {
        if spec.strip_prefix(point).and_then(|r| r.strip_prefix(':')) == Some(name.as_str()) {
            panic!("injected fault at {point} of {name}");
        }
    }
}

/// Inputs that cannot be read twice (standard input, a FIFO, a device) are read once into
/// an unnamed temporary file, which every later open reads again from the start.
static SPOOLED: Mutex<Vec<(PathBuf, File)>> = Mutex::new(Vec::new());

/// Opens a G-code input for reading: `-` is standard input; a FIFO or another file that
/// is not regular is read once to its end and then served from a copy (the planner reads
/// a program twice: once to look, once to plan).
pub fn open_input(path: &Path) -> io::Result<File> {
    let regular = !is_std(path) && std::fs::metadata(path).is_ok_and(|m| m.is_file());
    if regular {
        return File::open(path);
    }
    let mut spooled = SPOOLED.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, f)) = spooled.iter().find(|(p, _)| p == path) {
        return reopen(f);
    }
    let mut copy = anonymous_file()?;
    if is_std(path) {
        io::copy(&mut io::stdin().lock(), &mut copy)?;
    } else {
        io::copy(&mut File::open(path)?, &mut copy)?;
    }
    let f = reopen(&copy)?;
    spooled.push((path.to_path_buf(), copy));
    Ok(f)
}

/// An independent read handle on `f` from its start.
fn reopen(f: &File) -> io::Result<File> {
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::io::AsRawFd;
        if let Ok(g) = File::open(format!("/proc/self/fd/{}", f.as_raw_fd())) {
            return Ok(g);
        }
    }
    use std::io::{Seek, SeekFrom};
    let mut g = f.try_clone()?;
    g.seek(SeekFrom::Start(0))?;
    Ok(g)
}

/// A temporary file without a name (unnamed, or named and unlinked at once).
fn anonymous_file() -> io::Result<File> {
    let dir = std::env::temp_dir();
    if let Some(f) = unnamed_file(&dir) {
        return Ok(f);
    }
    let path = dir.join(temp_name(std::ffi::OsStr::new("cornerplan-input")));
    let f = File::options()
        .read(true)
        .write(true)
        .create_new(true)
        .open(&path)?;
    std::fs::remove_file(&path)?;
    Ok(f)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temporary_names_fit_name_max() {
        for len in [1, 50, 200, 249, 255] {
            let name = "é".repeat(len / 2) + &"a".repeat(len % 2);
            let t = temp_name(std::ffi::OsStr::new(&name));
            assert!(t.len() <= 255, "{len}: {} bytes", t.len());
            assert!(t.to_string_lossy().starts_with('.'));
        }
        // Short names stay readable.
        let t = temp_name(std::ffi::OsStr::new("out.csv"));
        assert!(t.to_string_lossy().starts_with(".out.csv."), "{t:?}");
    }

    #[test]
    fn signal_codes_are_the_shells() {
        assert_eq!(signal_exit_code(libc::SIGHUP), 129);
        assert_eq!(signal_exit_code(libc::SIGINT), 130);
        assert_eq!(signal_exit_code(libc::SIGTERM), 143);
    }

    #[test]
    fn outputs_equal_to_inputs_are_refused_through_links() {
        let dir = tempfile::tempdir().unwrap();
        let prog = dir.path().join("prog.nc");
        std::fs::write(&prog, "G1 X1\n").unwrap();
        let hard = dir.path().join("hard.nc");
        std::fs::hard_link(&prog, &hard).unwrap();
        #[cfg(unix)]
        std::os::unix::fs::symlink(&prog, dir.path().join("soft.nc")).unwrap();
        let input = [("input", prog.as_path())];
        for out in ["prog.nc", "hard.nc", "soft.nc", "./prog.nc"] {
            let p = dir.path().join(out);
            let e = check_distinct(&input, &[("-o", &p)]).unwrap_err();
            assert!(e.to_string().contains("is the input"), "{out}: {e}");
        }
        let a = dir.path().join("a.csv");
        let b = dir.path().join("sub/../a.csv");
        std::fs::create_dir(dir.path().join("sub")).unwrap();
        let e = check_distinct(&input, &[("-o", &a), ("--report", &b)]).unwrap_err();
        assert!(e.to_string().contains("are the same file"), "{e}");
        let ok = dir.path().join("b.json");
        assert!(check_distinct(&input, &[("-o", &a), ("--report", &ok)]).is_ok());
        assert!(check_distinct(&input, &[("-o", Path::new("-"))]).is_ok());
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
        /// Refusals against an oracle that looks at the files themselves: an output is an
        /// input when reading it gives that input's marker; two absent outputs are one
        /// file when creating the first makes the second exist.
        #[test]
        fn refusals_match_what_the_files_say(
            kinds in proptest::collection::vec(0u8..4, 4),
            inputs in proptest::collection::vec(0usize..4, 1..3),
            outputs in proptest::collection::vec((0usize..4, 0u8..3), 1..4),
        ) {
            let dir = tempfile::tempdir().unwrap();
            let d = dir.path();
            std::fs::create_dir(d.join("sub")).unwrap();
            let name = |i: usize| format!("f{i}");
            // Kind of f_i: 0 a file of its own, 1 a symbolic link to f0, 2 a hard link to
            // f0, 3 absent (f0 is always a file).
            for (i, &k) in kinds.iter().enumerate() {
                let p = d.join(name(i));
                match if i == 0 { 0 } else { k } {
                    0 => std::fs::write(&p, format!("marker {i}")).unwrap(),
                    1 => std::os::unix::fs::symlink(d.join("f0"), &p).unwrap(),
                    2 => std::fs::hard_link(d.join("f0"), &p).unwrap(),
                    _ => {}
                }
            }
            let spell = |i: usize, s: u8| match s {
                0 => d.join(name(i)),
                1 => d.join("sub/..").join(name(i)),
                _ => d.join(".").join(name(i)),
            };
            let ins: Vec<PathBuf> = inputs.iter().filter(|&&i| d.join(name(i)).exists()).map(|&i| d.join(name(i))).collect();
            let outs: Vec<PathBuf> = outputs.iter().map(|&(i, s)| spell(i, s)).collect();
            let read = |p: &Path| std::fs::read_to_string(p).ok();
            let mut conflict = outs.iter().any(|o| {
                read(o).is_some_and(|m| ins.iter().any(|i| read(i) == Some(m.clone())))
            });
            for (a, o1) in outs.iter().enumerate() {
                for o2 in &outs[a + 1..] {
                    conflict |= match (read(o1), read(o2)) {
                        (Some(m1), Some(m2)) => m1 == m2,
                        (None, None) => {
                            std::fs::write(o1, "probe").unwrap();
                            let same = o2.exists();
                            std::fs::remove_file(o1).unwrap();
                            same
                        }
                        _ => false,
                    };
                }
            }
            let in_pairs: Vec<(&str, &Path)> = ins.iter().map(|p| ("input", p.as_path())).collect();
            let out_pairs: Vec<(&str, &Path)> = outs.iter().map(|p| ("-o", p.as_path())).collect();
            let got = check_distinct(&in_pairs, &out_pairs);
            proptest::prop_assert_eq!(got.is_err(), conflict, "{:?} {:?} {:?}: {:?}", kinds, ins, outs, got.err());
        }
    }

    #[test]
    fn a_staged_file_appears_only_on_commit_and_leaves_nothing_when_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out.csv");
        let (mut f, staged) = Staged::open(&target).unwrap();
        f.write_all(b"t,x,y\n").unwrap();
        assert!(!target.exists());
        drop(staged);
        drop(f);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        let (mut f, staged) = Staged::open(&target).unwrap();
        f.write_all(b"t,x,y\n").unwrap();
        drop(f);
        staged.commit().unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"t,x,y\n");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        assert!(live().is_empty());
    }
}
