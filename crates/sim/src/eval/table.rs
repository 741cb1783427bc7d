//! Table 1 from the protocol's results: per-method means over starts with bootstrap 95 %
//! intervals, as Markdown in the paper's layout and as JSON. A start's figures are those of
//! its protocol: the paper code's (ADT of the union of its rollouts, the max distance over
//! them, collisions pooled over them, and the rollouts' mean max distance beside) or the paper
//! text's (every figure the mean over its rollouts).
//! Nothing here depends on wall time, so the same seed gives the same bytes.

use super::explore::{Method, Protocol, ProtocolResults, RolloutResult};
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
    /// Paper code: the rollouts' mean max distance (the paper text's figure), beside.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_distance_rollout_mean_m: Option<MeanCi>,
    /// Of all its colliding forwards, the percentage straight after a collision (pooled over
    /// every rollout): the same move into the same obstacle, nothing in view having changed.
    pub repeat_collisions_pct: f64,
    /// Per start: (ADT m, max distance m, collision rate %), by the protocol's rule.
    pub per_start: Vec<[f64; 3]>,
    /// What the method learned from, as the paper counts it: environment steps of
    /// interaction and video frames (0 and 0 for the hand-made baselines; `None` where the
    /// models do not say).
    pub interaction_samples: Option<u64>,
    pub video_frames: Option<u64>,
}

/// A start's (ADT, max distance, collision rate %) and its rollouts' mean max distance.
fn start_figures(protocol: Protocol, rollouts: &[RolloutResult], union_adt: f32) -> [f64; 4] {
    let n = rollouts.len().max(1) as f64;
    let mean = |f: fn(&RolloutResult) -> f64| rollouts.iter().map(f).sum::<f64>() / n;
    let mean_max = mean(|r| f64::from(r.metrics.max_geodesic_m));
    match protocol {
        Protocol::PaperText => [
            mean(|r| f64::from(r.metrics.adt_m)),
            mean_max,
            mean(|r| 100.0 * f64::from(r.metrics.collision_rate)),
            mean_max,
        ],
        Protocol::PaperCode => {
            let (collisions, forwards) = rollouts.iter().fold((0u64, 0u64), |(c, f), r| {
                (
                    c + u64::from(r.metrics.collisions),
                    f + u64::from(r.metrics.forwards),
                )
            });
            [
                f64::from(union_adt),
                rollouts
                    .iter()
                    .map(|r| f64::from(r.metrics.max_geodesic_m))
                    .fold(0.0, f64::max),
                if forwards == 0 {
                    0.0
                } else {
                    100.0 * collisions as f64 / forwards as f64
                },
                mean_max,
            ]
        }
    }
}

/// Summaries in the results' method order; intervals seeded from `seed` and the method.
pub fn summarise(results: &ProtocolResults, seed: u64) -> Vec<MethodSummary> {
    results
        .methods
        .iter()
        .zip(&results.results)
        .enumerate()
        .map(|(m, (method, per_start))| {
            let samples = results.samples.get(m).copied().unwrap_or_default();
            let unions = results.union_adt_m.get(m);
            let figures: Vec<[f64; 4]> = per_start
                .iter()
                .enumerate()
                .map(|(s, rollouts)| {
                    let union = unions.and_then(|u| u.get(s)).copied().unwrap_or(0.0);
                    start_figures(results.protocol, rollouts, union)
                })
                .collect();
            let column = |c: usize| -> Vec<f64> { figures.iter().map(|v| v[c]).collect() };
            let key = bootstrap_key(method.name()).unwrap_or(m as u64);
            let (repeats, collisions) =
                per_start.iter().flatten().fold((0u64, 0u64), |(r, c), x| {
                    (
                        r + u64::from(x.metrics.repeat_collisions),
                        c + u64::from(x.metrics.collisions),
                    )
                });
            let ci = |c: usize| {
                bootstrap_mean_ci(
                    &column(c),
                    seed ^ (key << 8 | c as u64),
                    BOOTSTRAP_RESAMPLES,
                )
            };
            MethodSummary {
                method: method.name(),
                adt_m: ci(0),
                max_distance_m: ci(1),
                collision_rate_pct: ci(2),
                max_distance_rollout_mean_m: (results.protocol == Protocol::PaperCode)
                    .then(|| ci(3)),
                repeat_collisions_pct: if collisions == 0 {
                    0.0
                } else {
                    100.0 * repeats as f64 / collisions as f64
                },
                per_start: figures.iter().map(|f| [f[0], f[1], f[2]]).collect(),
                interaction_samples: samples.interaction,
                video_frames: samples.video_frames,
            }
        })
        .collect()
}

/// A method's key in its intervals' seeds: fixed per method (the core five keep the places
/// they had before the learned baselines joined), so a run of some methods gives each the
/// intervals it has in a run of all.
fn bootstrap_key(name: &str) -> Option<u64> {
    let method = Method::ALL.into_iter().find(|m| m.name() == name)?;
    Some(match Method::CORE.iter().position(|&x| x == method) {
        Some(p) => p as u64,
        // The learned baselines keep the keys they had as ALL's places 3 and 4 (16 + place).
        None => match method {
            Method::Curiosity => 19,
            Method::Diayn => 20,
            _ => 24,
        },
    })
}

/// `1,000,448`; `n/a` when unknown.
fn count(n: Option<u64>) -> String {
    let Some(n) = n else {
        return "n/a".into();
    };
    let digits = n.to_string();
    let mut out = String::new();
    for (i, ch) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i) % 3 == 0 {
            out.push(',');
        }
        out.push(ch);
    }
    out
}

fn cell(v: &MeanCi) -> String {
    format!("{:.2} [{:.2}, {:.2}]", v.mean, v.lo, v.hi)
}

/// The table in Markdown: one row per method, `mean [lo, hi]` cells (and the rollouts' mean
/// max distance as a fifth column where the protocol has it), then what each method learned
/// from: interaction samples and video frames, as the paper counts them.
pub fn markdown(rows: &[MethodSummary]) -> String {
    let extra = rows.iter().any(|r| r.max_distance_rollout_mean_m.is_some());
    let mut s = String::from("| method | ADT (m) ↓ | max distance (m) ↑ | collision rate (%) ↓ |");
    s.push_str(if extra {
        " max distance, rollout mean (m) ↑ | interaction samples | video frames |\n|---|---|---|---|---|---|---|\n"
    } else {
        " interaction samples | video frames |\n|---|---|---|---|---|---|\n"
    });
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {} |",
            r.method,
            cell(&r.adt_m),
            cell(&r.max_distance_m),
            cell(&r.collision_rate_pct)
        ));
        if let Some(m) = &r.max_distance_rollout_mean_m {
            s.push_str(&format!(" {} |", cell(m)));
        }
        s.push_str(&format!(
            " {} | {} |\n",
            count(r.interaction_samples),
            count(r.video_frames)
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

/// Ours minus another method, start by start (the same starts and headings for every method):
/// the mean difference of each figure with a paired bootstrap 95 % interval. An interval that
/// excludes 0 is a difference the starts' spread does not explain.
#[derive(Clone, Debug, Serialize)]
pub struct PairedDifference {
    pub versus: &'static str,
    pub adt_m: MeanCi,
    pub max_distance_m: MeanCi,
    pub collision_rate_pct: MeanCi,
}

/// Ours against every other method, in [`Method::ALL`] order; empty without ours.
pub fn paired_differences(rows: &[MethodSummary], seed: u64) -> Vec<PairedDifference> {
    let Some(ours) = rows
        .iter()
        .find(|r| r.method == Method::SubroutinesOurs.name())
    else {
        return Vec::new();
    };
    rows.iter()
        .enumerate()
        .filter(|(_, r)| r.method != ours.method && r.per_start.len() == ours.per_start.len())
        .map(|(m, other)| {
            let m = bootstrap_key(other.method).unwrap_or(m as u64) as usize;
            let diff = |c: usize| {
                let d: Vec<f64> = ours
                    .per_start
                    .iter()
                    .zip(&other.per_start)
                    .map(|(a, b)| a[c] - b[c])
                    .collect();
                bootstrap_mean_ci(
                    &d,
                    seed ^ 0xD1FF ^ ((m as u64) << 8 | c as u64),
                    BOOTSTRAP_RESAMPLES,
                )
            };
            PairedDifference {
                versus: other.method,
                adt_m: diff(0),
                max_distance_m: diff(1),
                collision_rate_pct: diff(2),
            }
        })
        .collect()
}

/// The paired differences as Markdown: `mean [lo, hi]`, ours minus the other.
pub fn paired_markdown(diffs: &[PairedDifference]) -> String {
    let mut s = String::from(
        "| ours minus | ADT (m) | max distance (m) | collision rate (points) |\n|---|---|---|---|\n",
    );
    for d in diffs {
        s.push_str(&format!(
            "| {} | {} | {} | {} |\n",
            d.versus,
            cell(&d.adt_m),
            cell(&d.max_distance_m),
            cell(&d.collision_rate_pct)
        ));
    }
    s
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
            max_distance_rollout_mean_m: None,
            repeat_collisions_pct: 0.0,
            per_start: vec![],
            interaction_samples: Some(0),
            video_frames: None,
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
        assert!(md.contains(
            "| subroutines (ours) | 7.70 [6.70, 8.70] | 27.80 [26.80, 28.80] | 12.00 [11.00, 13.00] | 0 | n/a |"
        ));
        assert_eq!(count(Some(1_000_448)), "1,000,448");
        assert_eq!(count(Some(999)), "999");
        assert_eq!(md.lines().count(), 6);
        assert_eq!(ours_beats_baselines(&rows), [true, true, true]);
        rows[3].collision_rate_pct.mean = 70.0;
        assert_eq!(ours_beats_baselines(&rows), [true, true, false]);
    }

    #[test]
    fn paired_differences_are_ours_minus_the_other_start_by_start() {
        let mut ours = row(Method::SubroutinesOurs, 1.0, 2.0, 3.0);
        let mut other = row(Method::SubroutinesUniform, 1.0, 2.0, 3.0);
        ours.per_start = (0..40).map(|s| [1.0, 2.0 + s as f64, 5.0]).collect();
        other.per_start = (0..40)
            .map(|s| [1.5, 1.0 + s as f64, 5.0 + (s % 3) as f64])
            .collect();
        let d = paired_differences(&[ours, other], 3);
        assert_eq!(d.len(), 1);
        assert!((d[0].adt_m.mean + 0.5).abs() < 1e-9 && d[0].adt_m.hi < 0.0);
        // The same +1 every start: the interval is exactly +1 although the starts spread widely.
        assert!(
            (d[0].max_distance_m.lo - 1.0).abs() < 1e-9
                && (d[0].max_distance_m.hi - 1.0).abs() < 1e-9
        );
        assert!(d[0].collision_rate_pct.hi <= 0.0 && d[0].collision_rate_pct.lo < 0.0);
    }
}
