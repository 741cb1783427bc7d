//! Means with seeded percentile-bootstrap 95 % confidence intervals, as the Table 1 figures
//! are reported: the unit of resampling is the start location (rollouts of one start are
//! averaged first, so they are not counted as independent samples).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Bootstrap resamples per interval: enough for stable 2.5 / 97.5 percentiles.
pub const BOOTSTRAP_RESAMPLES: usize = 2000;

/// A mean and its 95 % confidence interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeanCi {
    pub mean: f64,
    pub lo: f64,
    pub hi: f64,
    /// Number of samples (starts) behind the mean.
    pub n: usize,
}

/// Arithmetic mean (0 for no samples).
pub fn mean(samples: &[f64]) -> f64 {
    if samples.is_empty() {
        0.0
    } else {
        samples.iter().sum::<f64>() / samples.len() as f64
    }
}

/// The mean of `samples` with a 95 % percentile-bootstrap interval from `resamples` resamples
/// drawn by a ChaCha RNG seeded with `seed`: the same samples and seed give the same interval.
/// With fewer than two samples the interval collapses to the mean.
pub fn bootstrap_mean_ci(samples: &[f64], seed: u64, resamples: usize) -> MeanCi {
    let m = mean(samples);
    let n = samples.len();
    if n < 2 || resamples == 0 {
        return MeanCi {
            mean: m,
            lo: m,
            hi: m,
            n,
        };
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut means: Vec<f64> = (0..resamples)
        .map(|_| (0..n).map(|_| samples[rng.random_range(0..n)]).sum::<f64>() / n as f64)
        .collect();
    means.sort_by(f64::total_cmp);
    MeanCi {
        mean: m,
        lo: percentile(&means, 0.025),
        hi: percentile(&means, 0.975),
        n,
    }
}

/// Linear-interpolated percentile `q` in [0, 1] of sorted, non-empty `sorted`.
fn percentile(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let (below, above) = (pos.floor() as usize, pos.ceil() as usize);
    let t = pos - below as f64;
    sorted[below] * (1.0 - t) + sorted[above] * t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interval_brackets_the_mean_and_is_seeded() {
        let samples: Vec<f64> = (0..50).map(|i| (i % 7) as f64).collect();
        let a = bootstrap_mean_ci(&samples, 1, 500);
        assert_eq!(a, bootstrap_mean_ci(&samples, 1, 500));
        assert!((a.mean - mean(&samples)).abs() < 1e-12);
        assert!(a.lo < a.mean && a.mean < a.hi, "{a:?}");
        // Standard error here is about 0.28: the interval is about ±0.55 wide.
        assert!(a.hi - a.lo > 0.6 && a.hi - a.lo < 1.6, "{a:?}");
        assert_ne!(a, bootstrap_mean_ci(&samples, 2, 500));
    }

    #[test]
    fn degenerate_inputs_collapse() {
        let one = bootstrap_mean_ci(&[3.0], 0, 100);
        assert_eq!((one.lo, one.mean, one.hi), (3.0, 3.0, 3.0));
        let none = bootstrap_mean_ci(&[], 0, 100);
        assert_eq!((none.mean, none.n), (0.0, 0));
        let constant = bootstrap_mean_ci(&[2.0; 10], 0, 100);
        assert_eq!((constant.lo, constant.hi), (2.0, 2.0));
    }
}
