//! Helpers shared by the integration tests.

use cornerplan::machine::{Machine, ShaperMode};
use cornerplan::parse::ParseOptions;
use cornerplan::pipeline::{self, Output};
use std::path::{Path, PathBuf};

/// A tiny deterministic generator (xorshift64*), so tests need no rand crate.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
}

/// A random walk of `n` short G1 segments (0.2–3 mm, turning up to ±`max_turn_deg`).
pub fn random_path(seed: u64, n: usize, max_turn_deg: f64) -> String {
    let mut rng = Rng(seed.max(1));
    let mut s = String::from("G21 G90 G17 G94\nG0 X0 Y0\nG1 F6000\n");
    let (mut x, mut y, mut heading) = (0.0f64, 0.0f64, 0.0f64);
    for _ in 0..n {
        heading += rng.range(-max_turn_deg, max_turn_deg).to_radians();
        let len = rng.range(0.2, 3.0);
        x += len * heading.cos();
        y += len * heading.sin();
        s.push_str(&format!("G1 X{x:.4} Y{y:.4}\n"));
    }
    s.push_str("M2\n");
    s
}

/// Plans G-code text on a machine.
pub fn plan_text(text: &str, machine: &Machine) -> Output {
    pipeline::run(
        text.as_bytes(),
        "test.nc",
        machine,
        &ParseOptions::default(),
    )
    .expect("plans")
}

pub fn paper_with(mode: ShaperMode, tolerance: f64) -> Machine {
    let mut m = Machine::paper();
    m.shaper_mode = mode;
    m.tolerance_mm2 = tolerance;
    m
}

/// The crate's folder.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn shipped_path(name: &str) -> PathBuf {
    root().join("data/paths").join(name)
}

pub fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Makes a FIFO at `path`; false where `mkfifo` is missing or fails.
pub fn make_fifo(path: &Path) -> bool {
    std::process::Command::new("mkfifo")
        .arg(path)
        .status()
        .is_ok_and(|s| s.success())
}
