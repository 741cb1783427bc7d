//! Named, disjoint sets of buildings, as in the paper: random interaction for the inverse model
//! (`train-inverse`), expert videos (`train-video`), and the held-out `val` and `test` floors.
//! Nothing trains on `val` or `test`.
//!
//! A building's seed is a hash of its name, so the same name gives the same building on every
//! machine, and no two names share a seed.

use crate::building::{generate, FloorSize};
use crate::error::SimError;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
pub use vmsr_runtime::map::name_seed;
use vmsr_runtime::map::Building;

pub const SPLITS: [&str; 4] = ["train-inverse", "train-video", "val", "test"];

/// Buildings per training split (paper Table A1: 4 for interaction, 6 for videos).
const TRAIN_INVERSE_COUNT: usize = 4;
const TRAIN_VIDEO_COUNT: usize = 6;

/// Building names of a split, e.g. `["train-video-0", ..., "train-video-5"]`.
pub fn buildings_in(split: &str) -> Result<Vec<String>, SimError> {
    let numbered = |count: usize| (0..count).map(|k| format!("{split}-{k}")).collect();
    match split {
        "train-inverse" => Ok(numbered(TRAIN_INVERSE_COUNT)),
        "train-video" => Ok(numbered(TRAIN_VIDEO_COUNT)),
        "val" | "test" => Ok(vec![split.to_string()]),
        _ => Err(SimError::UnknownSplit {
            name: split.to_string(),
            known: SPLITS.join(", "),
        }),
    }
}

/// Every building name of every split, in split order.
pub fn all_buildings() -> Vec<String> {
    SPLITS
        .iter()
        .flat_map(|s| buildings_in(s).unwrap_or_default())
        .collect()
}

/// The split a building belongs to.
pub fn split_of(name: &str) -> Result<&'static str, SimError> {
    SPLITS
        .iter()
        .copied()
        .find(|s| buildings_in(s).is_ok_and(|names| names.iter().any(|n| n == name)))
        .ok_or_else(|| unknown_building(name))
}

/// Generates a named building ("test", "val", "train-inverse-0", ...).
///
/// `test` is the size of a real office floor (40 m x 60 m); `val` is a little smaller; the
/// training floors vary in size so the nets see different layouts.
pub fn building(name: &str) -> Result<Building, SimError> {
    let split = split_of(name)?;
    let seed = name_seed(name);
    let size = match split {
        "test" => FloorSize {
            width_m: 40.0,
            height_m: 60.0,
        },
        "val" => FloorSize {
            width_m: 36.0,
            height_m: 48.0,
        },
        _ => {
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0051_2E5E_ED00);
            FloorSize {
                width_m: rng.random_range(28.0..44.0),
                height_m: rng.random_range(32.0..56.0),
            }
        }
    };
    Ok(generate(name, seed, size))
}

fn unknown_building(name: &str) -> SimError {
    SimError::UnknownBuilding {
        name: name.to_string(),
        known: all_buildings().join(", "),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_are_disjoint_and_sized_as_in_the_paper() {
        let mut seen = std::collections::HashSet::new();
        for s in SPLITS {
            for n in buildings_in(s).unwrap() {
                assert!(seen.insert(n.clone()), "{n} in two splits");
                assert_eq!(split_of(&n).unwrap(), s);
            }
        }
        assert_eq!(buildings_in("train-inverse").unwrap().len(), 4);
        assert_eq!(buildings_in("train-video").unwrap().len(), 6);
        assert_eq!(buildings_in("val").unwrap(), vec!["val"]);
        assert_eq!(buildings_in("test").unwrap(), vec!["test"]);
    }

    #[test]
    fn unknown_names_are_refused_by_name() {
        let e = buildings_in("train").unwrap_err().to_string();
        assert!(e.contains("`train`") && e.contains("train-video"), "{e}");
        let e = building("train-video-6").unwrap_err().to_string();
        assert!(
            e.contains("`train-video-6`") && e.contains("train-video-5"),
            "{e}"
        );
    }
}
