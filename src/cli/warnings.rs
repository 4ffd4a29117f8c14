//! Warnings as a person reads them: one kind repeated over many lines is shown a few
//! times and then counted, with a hint where one helps.

use cornerplan::plan::PlanWarning;
use std::sync::OnceLock;

/// The δ̂ tolerance given with `--tolerance`, if it was.
static TOLERANCE_FLAG: OnceLock<f64> = OnceLock::new();

/// Remembers the `--tolerance` of this run (for [`tolerance_flag`]).
pub fn note_tolerance_flag(v: Option<f64>) {
    if let Some(v) = v {
        let _ = TOLERANCE_FLAG.set(v);
    }
}

/// The `--tolerance` of this run, if it was given: a program whose own `G64 P` sets a
/// corner tolerance in mm gets a note at the first junction under it saying which one
/// wins there (`tolerance_mm::streamed::flag_note`).
pub fn tolerance_flag() -> Option<f64> {
    TOLERANCE_FLAG.get().copied()
}

/// Warnings of one kind shown before the rest are counted.
pub const SHOWN_PER_KIND: usize = 3;

/// A warning's kind: its message with every number replaced by `#` (the same complaint
/// about different junctions is one kind). A number right after a capital letter is a
/// code word (M104, G69, T4) and stays: two codes are two kinds, each warned about.
fn kind(message: &str) -> String {
    let mut out = String::with_capacity(message.len());
    let mut in_number = false;
    let mut in_code = false;
    let mut prev = ' ';
    for c in message.chars() {
        let digit = c.is_ascii_digit();
        in_code = digit && (in_code || prev.is_ascii_uppercase()) || (in_code && c == '.');
        prev = c;
        if in_code {
            out.push(c);
            continue;
        }
        let continues = in_number && (c == '.' || c == 'e' || c == '-' || c == '+');
        if digit || continues {
            if !in_number {
                out.push('#');
            }
            in_number = true;
        } else {
            in_number = false;
            out.push(c);
        }
    }
    out
}

/// The hint that goes with a kind of warning, if one exists.
fn hint(kind: &str) -> Option<&'static str> {
    if kind.contains("exceeds the tolerance") && kind.contains("even at rest") {
        return Some(
            "no speed brings these corners within the δ̂ tolerance (δ̂ = Σₐ δ̂ₐ², mm², grows \
             with the corner angle, not only the speed); raise --tolerance, or bound the \
             deviation in mm with --tolerance-mm MM (LinuxCNC's G64 P meaning)",
        );
    }
    None
}

/// `n` with its thousands set apart by a space (11 330).
fn grouped(n: usize) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i) % 3 == 0 {
            out.push(' ');
        }
        out.push(c);
    }
    out
}

/// The text of `warnings` of `file`: each kind's first [`SHOWN_PER_KIND`] as
/// `file:line: warning: ...`, then one line counting the rest of that kind with their
/// line range, and its hint.
pub fn render(file: &str, warnings: &[PlanWarning]) -> String {
    struct Kind {
        key: String,
        shown: usize,
        more: usize,
        first_more: usize,
        last_more: usize,
    }
    let mut kinds: Vec<Kind> = Vec::new();
    let mut text = String::new();
    for w in warnings {
        let key = kind(&w.message);
        let k = match kinds.iter().position(|k| k.key == key) {
            Some(i) => &mut kinds[i],
            None => {
                kinds.push(Kind {
                    key,
                    shown: 0,
                    more: 0,
                    first_more: 0,
                    last_more: 0,
                });
                kinds.last_mut().expect("just pushed")
            }
        };
        if k.shown < SHOWN_PER_KIND {
            k.shown += 1;
            text.push_str(&format!("{file}:{}: warning: {}\n", w.line, w.message));
        } else {
            if k.more == 0 {
                k.first_more = w.line;
            }
            k.more += 1;
            k.last_more = w.line;
        }
    }
    for k in &kinds {
        if k.more > 0 {
            let lines = if k.first_more == k.last_more {
                format!("line {}", k.first_more)
            } else {
                format!("lines {}–{}", k.first_more, k.last_more)
            };
            text.push_str(&format!(
                "{file}:{}: warning: … and {} more like it ({lines}): {}\n",
                k.first_more,
                grouped(k.more),
                k.key
            ));
        }
        if let Some(h) = hint(&k.key) {
            text.push_str(&format!("{file}: hint: {h}\n"));
        }
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    fn w(line: usize, message: &str) -> PlanWarning {
        PlanWarning {
            line,
            message: message.to_string(),
        }
    }

    #[test]
    fn code_words_are_part_of_the_kind() {
        assert_ne!(
            kind("M104 is a printer code"),
            kind("M107 is a printer code")
        );
        assert_eq!(kind("corner 12 at 0.5 mm"), kind("corner 13 at 0.7 mm"));
    }

    #[test]
    fn one_kind_is_shown_three_times_then_counted() {
        let mut ws: Vec<PlanWarning> = (0..11_333)
            .map(|i| {
                w(
                    10 + i,
                    &format!(
                        "corner deviation index {}.{:03} mm² exceeds the tolerance 0.5 mm² even at rest",
                        1 + i % 7,
                        i % 1000
                    ),
                )
            })
            .collect();
        ws.insert(
            1,
            w(
                11,
                "feed 9000 mm/min is above the machine's maximum 6000 mm/min: clamped",
            ),
        );
        let text = render("p.nc", &ws);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3 + 1 + 1 + 1, "{text}");
        assert_eq!(
            lines[0],
            "p.nc:10: warning: corner deviation index 1.000 mm² exceeds the tolerance 0.5 mm² even at rest"
        );
        assert!(lines[1].contains("feed 9000"));
        // 11 333 of the kind, 3 shown: 11 330 counted, from the 4th (line 13) to the last.
        assert_eq!(
            lines[4],
            "p.nc:13: warning: … and 11 330 more like it (lines 13–11342): corner deviation index # mm² exceeds the tolerance # mm² even at rest"
        );
        assert!(lines[5].starts_with("p.nc: hint: ") && lines[5].contains("--tolerance-mm"));
    }

    proptest::proptest! {
        /// Whatever the mix: no kind is shown more than three times, and the shown lines
        /// plus the counted ones are every warning.
        #[test]
        fn every_warning_is_shown_or_counted(kinds in proptest::collection::vec((0usize..4, 0u32..1000), 0..60)) {
            let templates = ["corner {} too fast", "feed {} clamped", "arc {} mm", "x {} y"];
            let ws: Vec<PlanWarning> = kinds
                .iter()
                .enumerate()
                .map(|(i, &(k, v))| w(i + 1, &templates[k].replace("{}", &v.to_string())))
                .collect();
            let text = render("f", &ws);
            let shown = text.lines().filter(|l| !l.contains("more like it")).count();
            let counted: usize = text
                .lines()
                .filter_map(|l| l.split("… and ").nth(1))
                .map(|r| r.split(" more").next().unwrap().replace(' ', "").parse::<usize>().unwrap())
                .sum();
            proptest::prop_assert_eq!(shown + counted, ws.len(), "{}", text);
            for t in templates {
                let prefix = t.split("{}").next().unwrap();
                let n = text.lines().filter(|l| l.contains(&format!("warning: {prefix}"))).count();
                proptest::prop_assert!(n <= SHOWN_PER_KIND, "{}", text);
            }
        }
    }

    #[test]
    fn few_warnings_are_shown_as_they_are() {
        let ws = [w(3, "a 1"), w(4, "a 2"), w(9, "b")];
        assert_eq!(
            render("f", &ws),
            "f:3: warning: a 1\nf:4: warning: a 2\nf:9: warning: b\n"
        );
        assert_eq!(render("f", &[]), "");
        assert_eq!(grouped(999), "999");
        assert_eq!(grouped(1000), "1 000");
        assert_eq!(grouped(1_234_567), "1 234 567");
    }
}
