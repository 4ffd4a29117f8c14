//! The G-code reader alone, and the reader with the block cutter, over one program: the
//! part of `bench_large --child plan` that runs before the junction speeds, so that its
//! instruction count can be read on its own.
//!
//! Run (release):
//!   bench_large --gen 100000 /tmp/p.nc
//!   valgrind --tool=callgrind parse_only read /tmp/p.nc    (Reader::read_into only)
//!   valgrind --tool=callgrind parse_only cut /tmp/p.nc     (and PathBuilder, as streamed)
//!
//! Prints the command, block and line counts and a checksum of the commands, so that two
//! builds can be compared on the same file.

use cornerplan::machine::Machine;
use cornerplan::parse::{Command, ParseOptions, Reader};
use cornerplan::plan::PathBuilder;
use cornerplan::shape::AxisShaping;
use std::fs::File;
use std::io::BufReader;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (mode, input) = match args.as_slice() {
        [m, p] if m == "read" || m == "cut" => (m.as_str(), p.as_str()),
        _ => {
            eprintln!("usage: parse_only read|cut PROGRAM.nc");
            std::process::exit(2);
        }
    };
    let opts = ParseOptions::default();
    let machine = Machine::paper();
    let shaping = AxisShaping::for_machine(&machine);
    let src = BufReader::with_capacity(1 << 20, File::open(input).expect("open the program"));
    let t0 = Instant::now();
    let mut reader = Reader::new(src, "bench.nc", &opts).expect("options");
    let mut builder = PathBuilder::new(opts.start_mm, &machine, shaping.safety_pause_s());
    let mut commands = Vec::new();
    let (mut n_commands, mut n_blocks) = (0usize, 0usize);
    let mut check = 0.0;
    loop {
        commands.clear();
        let more = reader
            .read_into(&mut commands, 2048)
            .expect("a valid program");
        n_commands += commands.len();
        for c in &commands {
            if let Command::Move { end_mm, .. } = c {
                check += end_mm[0] + end_mm[1] + end_mm[2];
            }
            if mode == "cut" && !builder.push(c) {
                break;
            }
        }
        if mode == "cut" {
            n_blocks += builder.take().0.len();
        }
        if !more || builder.ended() {
            break;
        }
    }
    let dt = t0.elapsed().as_secs_f64();
    println!(
        "commands={n_commands} blocks={n_blocks} lines={} secs={dt:.3} lines_per_s={:.0} check={check:.6}",
        reader.lines(),
        reader.lines() as f64 / dt
    );
}
