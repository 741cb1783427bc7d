//! Table 1 from the protocol's results: per-method means over starts (each start's rollouts
//! averaged first) with bootstrap 95 % intervals, as Markdown in the paper's layout and as JSON.
//! Nothing here depends on wall time, so the same seed gives the same bytes.

use super::explore::{Method, ProtocolResults};
use super::stats::{bootstrap_mean_ci, MeanCi, BOOTSTRAP_RESAMPLES};
use serde::Serialize;

/// One row of the table.
#[derive(Clone, Debug, Serialize)]
pub struct MethodSummary {
    pub method: &'static str,
    /// Metres, lower is better.
    pub adt_m: MeanCi,
    /// Metres, higher is better.
    pub max_distance_m: MeanCi,
    /// Percent, lower is better.
    pub collision_rate_pct: MeanCi,
    /// Per start, the mean over its rollouts: (ADT m, max distance m, collision rate %).
    pub per_start: Vec<[f64; 3]>,
}

/// Summaries in [`Method::ALL`] order; intervals seeded from `seed`.
pub fn summarise(results: &ProtocolResults, seed: u64) -> Vec<MethodSummary> {
    Method::ALL
        .iter()
        .zip(&results.results)
        .enumerate()
        .map(|(m, (method, per_start))| {
            let per_start: Vec<[f64; 3]> = per_start
                .iter()
                .map(|rollouts| {
                    let n = rollouts.len().max(1) as f64;
                    let sum = rollouts.iter().fold([0.0; 3], |acc, r| {
                        [
                            acc[0] + r.metrics.adt_m as f64,
                            acc[1] + r.metrics.max_geodesic_m as f64,
                            acc[2] + 100.0 * r.metrics.collision_rate as f64,
                        ]
                    });
                    sum.map(|s| s / n)
                })
                .collect();
            let column = |c: usize| -> Vec<f64> { per_start.iter().map(|v| v[c]).collect() };
            let ci = |c: usize| {
                bootstrap_mean_ci(
                    &column(c),
                    seed ^ ((m as u64) << 8 | c as u64),
                    BOOTSTRAP_RESAMPLES,
                )
            };
            MethodSummary {
                method: method.name(),
                adt_m: ci(0),
                max_distance_m: ci(1),
                collision_rate_pct: ci(2),
                per_start,
            }
        })
        .collect()
}

fn cell(v: &MeanCi) -> String {
    format!("{:.2} [{:.2}, {:.2}]", v.mean, v.lo, v.hi)
}

/// The table in Markdown: one row per method, `mean [lo, hi]` cells.
pub fn markdown(rows: &[MethodSummary]) -> String {
    let mut s = String::from(
        "| method | ADT (m) ↓ | max distance (m) ↑ | collision rate (%) ↓ |\n|---|---|---|---|\n",
    );
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {} |\n",
            r.method,
            cell(&r.adt_m),
            cell(&r.max_distance_m),
            cell(&r.collision_rate_pct)
        ));
    }
    s
}

/// Which claims of the paper hold: ours better than every baseline (random, forward bias,
/// always forward) on each metric, comparing means.
pub fn ours_beats_baselines(rows: &[MethodSummary]) -> [bool; 3] {
    let find = |m: Method| rows.iter().find(|r| r.method == m.name());
    let Some(ours) = find(Method::SubroutinesOurs) else {
        return [false; 3];
    };
    let baselines: Vec<&MethodSummary> =
        [Method::Random, Method::ForwardBias, Method::AlwaysForward]
            .into_iter()
            .filter_map(find)
            .collect();
    [
        baselines.iter().all(|b| ours.adt_m.mean < b.adt_m.mean),
        baselines
            .iter()
            .all(|b| ours.max_distance_m.mean > b.max_distance_m.mean),
        baselines
            .iter()
            .all(|b| ours.collision_rate_pct.mean < b.collision_rate_pct.mean),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(method: Method, adt: f64, max: f64, coll: f64) -> MethodSummary {
        let ci = |v: f64| MeanCi {
            mean: v,
            lo: v - 1.0,
            hi: v + 1.0,
            n: 3,
        };
        MethodSummary {
            method: method.name(),
            adt_m: ci(adt),
            max_distance_m: ci(max),
            collision_rate_pct: ci(coll),
            per_start: vec![],
        }
    }

    #[test]
    fn markdown_has_a_row_per_method_and_claims_are_checked() {
        let mut rows = vec![
            row(Method::Random, 18.0, 7.5, 65.0),
            row(Method::ForwardBias, 15.2, 13.1, 82.0),
            row(Method::AlwaysForward, 14.9, 13.3, 72.0),
            row(Method::SubroutinesOurs, 7.7, 27.8, 12.0),
        ];
        let md = markdown(&rows);
        assert!(md.contains("| subroutines (ours) | 7.70 [6.70, 8.70] | 27.80 [26.80, 28.80] |"));
        assert_eq!(md.lines().count(), 6);
        assert_eq!(ours_beats_baselines(&rows), [true, true, true]);
        rows[3].collision_rate_pct.mean = 70.0;
        assert_eq!(ours_beats_baselines(&rows), [true, true, false]);
    }
}
