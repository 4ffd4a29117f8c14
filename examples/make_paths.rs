//! Generates the G-code test tool paths in `data/paths/` (std only, no crates).
//!
//! Run:  cargo run --release --example make_paths -- data/paths
//!   or: cargo run --release --example make_paths -- --dense collinear|nearly|zigzag|arcs N FILE
//!       (the dense programs of docs/performance.md, "Many pieces inside one window")
//!   or: rustc --edition 2021 -O examples/make_paths.rs -o /tmp/make_paths && /tmp/make_paths data/paths
//!
//! Writes:
//! * `star.nc` - five-point star, 10-vertex outline (R = 50 mm, r = 19.1 mm), 10 long G1 lines.
//! * `pi.nc`   - Greek letter pi engraved as one continuous stroke of short segments.
//! * `mu.nc`   - Greek letter mu engraved as one continuous stroke of short segments.
//! * `spiral.nc` - Archimedean spiral, 500 equal-angle chords (6 turns, r = 5 .. 38 mm).
//! * `random.nc` - random walk of 2000 segments (0.2 .. 3 mm, turning up to +-30 deg).
//!
//! The letter paths imitate CAM output: curves are linearised with chords chosen from a
//! chord-error tolerance (clamped to 0.3..1.0 mm, with +-15 % jitter), straight strokes are
//! split into (collinear) pieces of at most ~2.7 mm. Every G1 segment of `pi.nc` and `mu.nc`
//! is asserted to be within [0.2, 3.0] mm, measured on the 4-decimal coordinates written.
//! All paths are 2-axis XY (no Z), cut at F6000 (100 mm/s). Output is deterministic.

use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

const FEED: u32 = 6000; // mm/min = 100 mm/s
const SEG_MIN: f64 = 0.2;
const SEG_MAX: f64 = 3.0;
/// Chord-error tolerance used to pick chord lengths on curves (mm).
const CHORD_TOL: f64 = 0.004;

#[derive(Clone, Copy, Debug, PartialEq)]
struct P {
    x: f64,
    y: f64,
}

fn p(x: f64, y: f64) -> P {
    P { x, y }
}

impl P {
    fn add(self, o: P) -> P {
        p(self.x + o.x, self.y + o.y)
    }
    fn sub(self, o: P) -> P {
        p(self.x - o.x, self.y - o.y)
    }
    fn scale(self, k: f64) -> P {
        p(self.x * k, self.y * k)
    }
    fn norm(self) -> f64 {
        self.x.hypot(self.y)
    }
    fn dist(self, o: P) -> f64 {
        self.sub(o).norm()
    }
}

/// Small deterministic PRNG (xorshift64*), so the files are reproducible.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in [-1, 1].
    fn sym(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

#[derive(Clone, Copy, Debug)]
enum Curve {
    /// Cubic Bezier with control points p0..p3.
    Cubic([P; 4]),
    /// Circular arc: centre, radius, start and end angle (radians; a1 > a0 is CCW).
    Arc { c: P, r: f64, a0: f64, a1: f64 },
}

impl Curve {
    fn point(&self, t: f64) -> P {
        match *self {
            Curve::Cubic([p0, p1, p2, p3]) => {
                let u = 1.0 - t;
                p0.scale(u * u * u)
                    .add(p1.scale(3.0 * u * u * t))
                    .add(p2.scale(3.0 * u * t * t))
                    .add(p3.scale(t * t * t))
            }
            Curve::Arc { c, r, a0, a1 } => {
                let a = a0 + t * (a1 - a0);
                p(c.x + r * a.cos(), c.y + r * a.sin())
            }
        }
    }
    fn d1(&self, t: f64) -> P {
        match *self {
            Curve::Cubic([p0, p1, p2, p3]) => {
                let u = 1.0 - t;
                p1.sub(p0)
                    .scale(3.0 * u * u)
                    .add(p2.sub(p1).scale(6.0 * u * t))
                    .add(p3.sub(p2).scale(3.0 * t * t))
            }
            Curve::Arc { r, a0, a1, .. } => {
                let a = a0 + t * (a1 - a0);
                let w = a1 - a0;
                p(-r * w * a.sin(), r * w * a.cos())
            }
        }
    }
    fn d2(&self, t: f64) -> P {
        match *self {
            Curve::Cubic([p0, p1, p2, p3]) => {
                let u = 1.0 - t;
                p2.sub(p1.scale(2.0))
                    .add(p0)
                    .scale(6.0 * u)
                    .add(p3.sub(p2.scale(2.0)).add(p1).scale(6.0 * t))
            }
            Curve::Arc { r, a0, a1, .. } => {
                let a = a0 + t * (a1 - a0);
                let w = a1 - a0;
                p(-r * w * w * a.cos(), -r * w * w * a.sin())
            }
        }
    }
    fn curvature(&self, t: f64) -> f64 {
        let d = self.d1(t);
        let dd = self.d2(t);
        let v = d.norm();
        if v < 1e-12 {
            return 0.0;
        }
        (d.x * dd.y - d.y * dd.x).abs() / (v * v * v)
    }
}

/// One continuous tool path under construction.
struct Stroke {
    pts: Vec<P>,
    rng: Rng,
}

impl Stroke {
    fn new(start: P, seed: u64) -> Self {
        Stroke {
            pts: vec![start],
            rng: Rng(seed),
        }
    }
    fn cur(&self) -> P {
        *self.pts.last().unwrap()
    }
    /// Index of the current point (to retrace back to later).
    fn mark(&self) -> usize {
        self.pts.len() - 1
    }
    /// Straight stroke to `to`, split into nearly equal collinear pieces of about 2.2 mm
    /// (each jittered by +-10 %, so every piece stays below ~2.7 mm).
    fn line(&mut self, to: P) {
        let a = self.cur();
        let len = a.dist(to);
        assert!(len >= SEG_MIN, "line too short: {len}");
        let n = (len / 2.2).ceil().max(1.0) as usize;
        let w: Vec<f64> = (0..n).map(|_| 1.0 + 0.10 * self.rng.sym()).collect();
        let total: f64 = w.iter().sum();
        let mut acc = 0.0;
        for (i, wi) in w.iter().enumerate() {
            acc += wi;
            let q = if i + 1 == n {
                to
            } else {
                a.add(to.sub(a).scale(acc / total))
            };
            self.pts.push(q);
        }
    }
    /// Curve linearised like a CAM post: chord from the chord-error tolerance at the local
    /// radius of curvature, clamped to 0.3..1.0 mm, jittered +-15 %; points lie on the curve.
    fn curve(&mut self, c: Curve) {
        let start = c.point(0.0);
        assert!(
            start.dist(self.cur()) < 1e-9,
            "curve does not start at the current point"
        );
        const N: usize = 4000;
        let mut s_tab = Vec::with_capacity(N + 1);
        s_tab.push(0.0);
        let mut prev = start;
        for i in 1..=N {
            let q = c.point(i as f64 / N as f64);
            s_tab.push(s_tab[i - 1] + q.dist(prev));
            prev = q;
        }
        let len = s_tab[N];
        let t_at = |s: f64| -> f64 {
            let i = s_tab.partition_point(|&v| v < s).clamp(1, N);
            let (s0, s1) = (s_tab[i - 1], s_tab[i]);
            let f = if s1 > s0 { (s - s0) / (s1 - s0) } else { 0.0 };
            ((i - 1) as f64 + f) / N as f64
        };
        let mut s = 0.0;
        let mut stations = Vec::new();
        loop {
            let k = c.curvature(t_at(s));
            let h0 = if k > 1e-9 {
                (8.0 * CHORD_TOL / k).sqrt()
            } else {
                1.0
            };
            let h = h0.clamp(0.3, 1.0) * (1.0 + 0.15 * self.rng.sym());
            let rest = len - s;
            if rest < 2.0 * h {
                if rest > 1.2 * h {
                    stations.push(s + rest / 2.0);
                }
                stations.push(len);
                break;
            }
            s += h;
            stations.push(s);
        }
        for (i, &st) in stations.iter().enumerate() {
            let q = if i + 1 == stations.len() {
                c.point(1.0)
            } else {
                c.point(t_at(st))
            };
            self.pts.push(q);
        }
    }
    /// Go back over the path, point for point, to the point with index `m` (a reversal).
    fn retrace_to(&mut self, m: usize) {
        let n = self.pts.len();
        let back: Vec<P> = self.pts[m..n - 1].iter().rev().copied().collect();
        self.pts.extend(back);
    }
}

fn round4(v: f64) -> f64 {
    let r = (v * 1e4).round() / 1e4;
    if r == 0.0 {
        0.0
    } else {
        r
    }
}

fn fmt4(v: f64) -> String {
    format!("{:.4}", round4(v))
}

/// Turning angle (degrees, 0 = straight on, 180 = reversal) at the vertex b of a->b->c.
fn turn_deg(a: P, b: P, c: P) -> f64 {
    let u = b.sub(a);
    let v = c.sub(b);
    let cr = u.x * v.y - u.y * v.x;
    let dt = u.x * v.x + u.y * v.y;
    cr.abs().atan2(dt).to_degrees()
}

pub struct Stats {
    text: String,
}

fn stats(name: &str, pts: &[P], check_len: bool) -> Stats {
    let segs: Vec<f64> = pts.windows(2).map(|w| w[0].dist(w[1])).collect();
    if check_len {
        for (i, &l) in segs.iter().enumerate() {
            assert!(
                (SEG_MIN..=SEG_MAX).contains(&l),
                "{name}: segment {} has length {l:.4} mm outside [{SEG_MIN}, {SEG_MAX}]",
                i + 1
            );
        }
    }
    let mut sorted = segs.clone();
    sorted.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let n = sorted.len();
    let median = if n % 2 == 1 {
        sorted[n / 2]
    } else {
        0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
    };
    let total: f64 = segs.iter().sum();
    let turns: Vec<(usize, f64)> = (1..pts.len() - 1)
        .map(|i| (i, turn_deg(pts[i - 1], pts[i], pts[i + 1])))
        .collect();
    let n30 = turns.iter().filter(|t| t.1 > 30.0).count();
    let nrev = turns.iter().filter(|t| t.1 > 179.0).count();
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for q in pts {
        x0 = x0.min(q.x);
        x1 = x1.max(q.x);
        y0 = y0.min(q.y);
        y1 = y1.max(q.y);
    }
    let mut t = String::new();
    writeln!(t, "{name}: {n} G1 segments, total length {total:.1} mm").unwrap();
    writeln!(
        t,
        "  segment length min/median/max = {:.4} / {:.4} / {:.4} mm",
        sorted[0],
        median,
        sorted[n - 1]
    )
    .unwrap();
    writeln!(
        t,
        "  junctions with turning angle > 30 deg: {n30} (of {}), reversals (> 179 deg): {nrev}",
        turns.len()
    )
    .unwrap();
    writeln!(
        t,
        "  bounding box X {x0:.4} .. {x1:.4}, Y {y0:.4} .. {y1:.4} mm"
    )
    .unwrap();
    let sharp: Vec<String> = turns
        .iter()
        .filter(|t| t.1 > 60.0)
        .map(|&(i, a)| {
            format!(
                "{a:.1} deg at ({}, {}) [after G1 #{i}]",
                fmt4(pts[i].x),
                fmt4(pts[i].y)
            )
        })
        .collect();
    if !sharp.is_empty() {
        writeln!(t, "  corners > 60 deg: {}", sharp.join("; ")).unwrap();
    }
    Stats { text: t }
}

fn write_nc(dir: &Path, file: &str, header: &[&str], pts: &[P], check_len: bool) -> Stats {
    // Round first: the statistics and assertions apply to what is written.
    let pts: Vec<P> = pts.iter().map(|q| p(round4(q.x), round4(q.y))).collect();
    for w in pts.windows(2) {
        assert!(w[0] != w[1], "{file}: zero-length move");
    }
    let st = stats(file, &pts, check_len);
    let mut s = String::new();
    for h in header {
        writeln!(s, "({h})").unwrap();
    }
    writeln!(
        s,
        "(generated by examples/make_paths.rs - do not edit by hand)"
    )
    .unwrap();
    writeln!(s, "(2-axis XY only, units mm, feed F{FEED} = 100 mm/s)").unwrap();
    writeln!(s, "G21 G90 G17 G94").unwrap();
    writeln!(s, "G0 X{} Y{}", fmt4(pts[0].x), fmt4(pts[0].y)).unwrap();
    for (i, q) in pts.iter().enumerate().skip(1) {
        if i == 1 {
            writeln!(s, "G1 X{} Y{} F{FEED}", fmt4(q.x), fmt4(q.y)).unwrap();
        } else {
            writeln!(s, "G1 X{} Y{}", fmt4(q.x), fmt4(q.y)).unwrap();
        }
    }
    writeln!(s, "M2").unwrap();
    fs::write(dir.join(file), s).unwrap_or_else(|e| panic!("cannot write {file}: {e}"));
    st
}

/// Archimedean spiral r = 5 + (33 / 12 pi) theta over 6 turns, cut into 500 chords of equal
/// angle (4.32 deg each, 0.38 .. 2.9 mm long).
fn spiral() -> Vec<P> {
    let (n, r0, r1) = (500, 5.0, 38.0);
    let end = 12.0 * std::f64::consts::PI;
    (0..=n)
        .map(|k| {
            let a = end * k as f64 / n as f64;
            let r = r0 + (r1 - r0) * a / end;
            p(r * a.cos(), r * a.sin())
        })
        .collect()
}

/// A random walk from the origin: 2000 segments of length uniform in [0.2, 3] mm, each
/// turning by an angle uniform in [-30, 30] deg.
fn random_walk() -> Vec<P> {
    let mut rng = Rng(0x5EED_0003);
    let (mut q, mut heading) = (p(0.0, 0.0), 0.0f64);
    let mut v = vec![q];
    for _ in 0..2000 {
        heading += 30f64.to_radians() * rng.sym();
        let len = SEG_MIN + 0.5 * (rng.sym() + 1.0) * (SEG_MAX - SEG_MIN);
        q = q.add(p(heading.cos(), heading.sin()).scale(len));
        v.push(q);
    }
    v
}

fn star() -> Vec<P> {
    let mut v = Vec::new();
    for k in 0..=10 {
        let r = if k % 2 == 0 { 50.0 } else { 19.1 };
        let a = (90.0 + 36.0 * k as f64).to_radians();
        v.push(p(r * a.cos(), r * a.sin()));
    }
    v
}

/// Greek pi: start at the tip of the left foot, up the left leg, left along the bar into the
/// left curl (reversal 1), back along the whole bar into the right curl (reversal 2), back to
/// the right leg and down it, the foot curving out to the right.
fn pi() -> Vec<P> {
    let mut s = Stroke::new(p(11.0, 5.0), 0x5EED_0001);
    // left foot: small curve into the (slightly slanted) left leg, tangent-continuous
    let leg_dir = p(2.2, 38.0).scale(1.0 / p(2.2, 38.0).norm());
    let l0 = p(17.8, 10.0);
    s.curve(Curve::Cubic([
        p(11.0, 5.0),
        p(14.0, 4.0),
        l0.sub(leg_dir.scale(4.0)),
        l0,
    ]));
    s.line(p(20.0, 48.0)); // left leg (straight)
    let j1 = s.mark(); // ~94 deg corner follows
    s.line(p(10.0, 48.0)); // bar, left part
    s.curve(Curve::Cubic([
        p(10.0, 48.0),
        p(7.0, 48.0),
        p(5.0, 47.0),
        p(4.5, 44.5),
    ])); // left curl down
    s.retrace_to(j1); // reversal at the curl tip, back to the left leg junction
    s.line(p(40.0, 48.0)); // bar, middle (collinear with the retraced part)
    let j2 = s.mark();
    s.line(p(50.0, 48.0)); // bar, right part
    s.curve(Curve::Cubic([
        p(50.0, 48.0),
        p(53.0, 48.0),
        p(55.0, 49.0),
        p(56.5, 51.5),
    ])); // right curl up
    s.retrace_to(j2); // reversal at the curl tip, back to the right leg junction
                      // right leg: slightly leaning right, then curving out at the foot (~92 deg corner at the top)
    let r0 = p(41.0, 22.0);
    s.line(r0);
    let rd = p(1.0, -26.0).scale(1.0 / p(1.0, -26.0).norm());
    s.curve(Curve::Cubic([
        r0,
        r0.add(rd.scale(8.0)),
        p(44.0, 5.0),
        p(50.0, 6.5),
    ]));
    s.pts
}

/// Greek mu: start with a short entry tick into the top of the left stem (~121 deg turn), down the stem to the descender tip (reversal 1),
/// back up to the bowl junction, sharp turn into the bowl (round bottom, circular right half),
/// up into the right stem to its top (reversal 2), down the right stem and a sharp turn into
/// the small hook at the foot.
fn mu() -> Vec<P> {
    let mut s = Stroke::new(p(11.6, 48.6), 0x5EED_0002);
    s.line(p(14.0, 50.0)); // entry tick (collinear pieces)
    let b = p(14.0, 32.0);
    s.line(b); // left stem, upper part
    let jb = s.mark();
    s.line(p(14.0, 4.0)); // descender (collinear continuation)
    s.retrace_to(jb); // reversal at the descender tip, back up to the bowl junction
                      // bowl: leaves the stem down-right (~153 deg turn), round bottom at y = 20
    s.curve(Curve::Cubic([
        b,
        b.add(p(0.45, -0.893).scale(6.0)),
        p(19.5, 20.0),
        p(27.0, 20.0),
    ]));
    let h = std::f64::consts::FRAC_PI_2;
    s.curve(Curve::Arc {
        c: p(27.0, 33.0),
        r: 13.0,
        a0: -h,
        a1: 0.0,
    }); // to (40, 33), heading up
    let jr = s.mark();
    s.line(p(40.0, 50.0)); // right stem, upper part
    s.retrace_to(jr); // reversal at the top of the right stem
    let f = p(40.0, 20.0);
    s.line(f); // right stem, lower part (collinear)
               // hook: sharp (~107 deg) turn at the foot, flicking up to the right
    s.curve(Curve::Cubic([
        f,
        f.add(p(0.958, 0.287).scale(1.7)),
        p(44.5, 21.5),
        p(46.5, 23.5),
    ]));
    s.pts
}

/// The dense programs of docs/performance.md ("Many pieces inside one window"): `n`
/// pieces at F3000 of one kind: `collinear` (1 nm), `nearly` (1 µm, each turning 1e-7 rad
/// more), `zigzag` (1 µm) or `arcs` (1 µm half circles).
fn dense_program(kind: &str, n: usize) -> Option<String> {
    let mut s = String::from("G21 G90 G94\nG1 F3000\n");
    let (mut x, mut y, mut h) = (0.0f64, 0.0f64, 0.0f64);
    for i in 1..=n {
        let line = match kind {
            "collinear" => format!("G1 X{:.6}\n", i as f64 * 1e-6),
            "nearly" => {
                h += 1e-7;
                x += 1e-3 * h.cos();
                y += 1e-3 * h.sin();
                format!("G1 X{x:.12} Y{y:.15}\n")
            }
            "zigzag" => format!("G1 X{:.6} Y{:.6}\n", i as f64 * 1e-3, (i % 2) as f64 * 1e-3),
            "arcs" => format!("G2 X{:.6} Y0 I0.001 J0\n", i as f64 * 2e-3),
            _ => return None,
        };
        s.push_str(&line);
    }
    Some(s + "M2\n")
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("--dense") {
        let usage = "usage: make_paths --dense collinear|nearly|zigzag|arcs N FILE";
        let (Some(kind), Some(n), Some(out)) = (args.get(2), args.get(3), args.get(4)) else {
            eprintln!("{usage}");
            std::process::exit(2);
        };
        let text = n.parse().ok().and_then(|n| dense_program(kind, n));
        let Some(text) = text else {
            eprintln!("{usage}");
            std::process::exit(2);
        };
        fs::write(out, text).unwrap_or_else(|e| panic!("cannot write {out}: {e}"));
        return;
    }
    let dir = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "data/paths".to_string()),
    );
    for st in &write_all(&dir) {
        print!("{}", st.text);
    }
    println!(
        "wrote star.nc, pi.nc, mu.nc, spiral.nc, random.nc to {}",
        dir.display()
    );
}

/// Writes the five paths into `dir` and returns their statistics (the test suite calls
/// this to check that data/paths/ is exactly what the generator makes).
pub fn write_all(dir: &Path) -> Vec<Stats> {
    fs::create_dir_all(dir).unwrap_or_else(|e| panic!("cannot create {}: {e}", dir.display()));
    vec![
        write_nc(
            dir,
            "star.nc",
            &[
                "cornerplan test path: five-point star, 10-vertex outline",
                "outer radius 50 mm, inner radius 19.1 mm, centre 0,0, first outer vertex at 0,50",
            ],
            &star(),
            false,
        ),
        write_nc(
            dir,
            "pi.nc",
            &[
                "cornerplan test path: Greek letter pi, centre-line engraving as one stroke",
                "CAM-style short segments 0.2..3 mm, two reversals at the curl tips of the bar",
            ],
            &pi(),
            true,
        ),
        write_nc(
            dir,
            "mu.nc",
            &[
                "cornerplan test path: Greek letter mu, centre-line engraving as one stroke",
                "CAM-style short segments 0.2..3 mm, reversals at the descender tip and right stem top",
            ],
            &mu(),
            true,
        ),
        write_nc(
            dir,
            "spiral.nc",
            &[
                "cornerplan test path: Archimedean spiral, 6 turns from r = 5 to 38 mm",
                "500 chords of equal angle, 4.32 deg each, 0.38..2.9 mm",
            ],
            &spiral(),
            true,
        ),
        write_nc(
            dir,
            "random.nc",
            &[
                "cornerplan test path: random walk of 2000 segments",
                "lengths uniform in 0.2..3 mm, each turning by up to +-30 deg, xorshift64* seeded",
            ],
            &random_walk(),
            true,
        ),
    ]
}
