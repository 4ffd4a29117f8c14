//! Max and 99th percentile of a distance over a stream of samples, in bounded memory.
//!
//! Exact while the samples fit ([`Distances::new`]'s `exact_max`: held and sorted, the
//! same figure as over a vector); beyond, a histogram over the bit pattern of the f64
//! (its exponent and the top [`MANTISSA_BITS`] bits of its mantissa), so every bin spans a
//! relative width of 2^−12 and the percentile, read as its bin's midpoint, is within a
//! relative 2^−13 (1.2·10⁻⁴) of the exact one. The max is always exact.

use super::Spread;
use std::collections::BTreeMap;

/// Mantissa bits kept by a histogram bin.
pub const MANTISSA_BITS: u32 = 12;
const SHIFT: u32 = 52 - MANTISSA_BITS;

/// The distances of one series.
#[derive(Debug, Clone)]
pub struct Distances {
    exact_max: usize,
    exact: Option<Vec<f64>>,
    bins: BTreeMap<u64, u64>,
    count: u64,
    max: f64,
}

impl Distances {
    pub fn new(exact_max: usize) -> Self {
        Distances {
            exact_max,
            exact: Some(Vec::new()),
            bins: BTreeMap::new(),
            count: 0,
            max: 0.0,
        }
    }

    /// One distance (finite, ≥ 0).
    pub fn push(&mut self, d: f64) {
        self.count += 1;
        self.max = self.max.max(d);
        match &mut self.exact {
            Some(v) if v.len() < self.exact_max => v.push(d),
            Some(v) => {
                let held = std::mem::take(v);
                self.exact = None;
                for x in held {
                    self.bin(x);
                }
                self.bin(d);
            }
            None => self.bin(d),
        }
    }

    fn bin(&mut self, d: f64) {
        *self.bins.entry(d.max(0.0).to_bits() >> SHIFT).or_insert(0) += 1;
    }

    /// Whether the percentile is exact (every distance held).
    pub fn is_exact(&self) -> bool {
        self.exact.is_some()
    }

    /// Max and 99th percentile (the value of rank ⌈0.99·N⌉, 1-based); 0 for no samples.
    pub fn spread(&self) -> Spread {
        if self.count == 0 {
            return Spread::default();
        }
        let k = ((0.99 * self.count as f64).ceil() as u64).clamp(1, self.count) - 1;
        let p99_mm = match &self.exact {
            Some(v) => {
                let mut v = v.clone();
                v.sort_by(f64::total_cmp);
                v[k as usize]
            }
            None => {
                let mut seen = 0;
                let mut value = self.max;
                for (&key, &n) in &self.bins {
                    seen += n;
                    if seen > k {
                        let lo = f64::from_bits(key << SHIFT);
                        let hi = f64::from_bits((key + 1) << SHIFT);
                        value = (0.5 * (lo + hi)).min(self.max);
                        break;
                    }
                }
                value
            }
        };
        Spread {
            max_mm: self.max,
            p99_mm,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The histogram's percentile lies within its stated relative error of the exact one,
    /// on distances spread over six decades.
    #[test]
    fn histogram_percentile_is_within_its_bin() {
        let mut exact = Distances::new(usize::MAX);
        let mut binned = Distances::new(10);
        let mut x = 0x2545F4914F6CDD1Du64;
        for _ in 0..100_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let d = 10f64.powf(-4.0 + 6.0 * (x >> 11) as f64 / (1u64 << 53) as f64);
            exact.push(d);
            binned.push(d);
        }
        assert!(exact.is_exact() && !binned.is_exact());
        let (e, b) = (exact.spread(), binned.spread());
        assert_eq!(e.max_mm, b.max_mm);
        let rel = (b.p99_mm - e.p99_mm).abs() / e.p99_mm;
        assert!(rel <= 2f64.powi(-(MANTISSA_BITS as i32) - 1), "{rel:e}");
        assert_ne!(b.p99_mm, e.p99_mm, "the histogram is not the exact figure");
    }
}
