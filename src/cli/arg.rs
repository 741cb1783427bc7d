//! What the command line accepts: every count has a range and every float is finite, checked
//! by clap before a command starts, so no option can size an allocation or poison a
//! computation (`--steps 4294967295`, `--x 1e30`, `--heading nan`).

use clap::builder::RangedU64ValueParser;

/// Most ticks of one run (`--steps`, `--budget`): the config's own bound on `agent.steps`.
pub const MAX_STEPS: u64 = vmsr_runtime::config::MAX_STEPS as u64;
#[cfg(feature = "lab")]
/// Most worker threads (`--jobs`, `--envs`): more than any robot or laptop has cores.
pub const MAX_THREADS: u64 = 256;
#[cfg(feature = "lab")]
/// Largest rendered picture side, pixels.
pub const MAX_SIDE: u64 = 4096;
/// Farthest goal or start coordinate, metres: larger than any building, small enough that a
/// goal vector stays meaningful to a net in f32.
pub const MAX_METRES: f32 = 10_000.0;

/// A count in `1..=max`.
pub fn count<T>(max: u64) -> RangedU64ValueParser<T>
where
    T: TryFrom<u64> + Clone + Send + Sync + 'static,
    <T as TryFrom<u64>>::Error: std::fmt::Display + Send + Sync + 'static,
{
    RangedU64ValueParser::<T>::new().range(1..=max)
}

/// A count in `min..=max`.
pub fn count_from<T>(min: u64, max: u64) -> RangedU64ValueParser<T>
where
    T: TryFrom<u64> + Clone + Send + Sync + 'static,
    <T as TryFrom<u64>>::Error: std::fmt::Display + Send + Sync + 'static,
{
    RangedU64ValueParser::<T>::new().range(min..=max)
}

/// A finite float that survives the conversion to f32 (a literal like `1e39` overflows).
fn finite(s: &str) -> Result<f32, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number"))?;
    if !v.is_finite() {
        return Err(format!("`{s}` is not a finite number"));
    }
    let narrow = v as f32;
    if !narrow.is_finite() {
        return Err(format!("`{s}` is too large (|x| <= {:e})", f32::MAX));
    }
    Ok(narrow)
}

/// A position in metres, `-MAX_METRES..=MAX_METRES`.
pub fn metres(s: &str) -> Result<f32, String> {
    let v = finite(s)?;
    if v.abs() > MAX_METRES {
        return Err(format!("{v} m is farther than {MAX_METRES} m"));
    }
    Ok(v)
}

/// A distance in metres, above 0 and at most `MAX_METRES`.
pub fn positive_metres(s: &str) -> Result<f32, String> {
    let v = metres(s)?;
    if v <= 0.0 {
        return Err(format!("{v} m is not above 0"));
    }
    Ok(v)
}

/// A lattice spacing in metres, 0.25 to 100: finer lattices cost time with the square of the
/// inverse spacing (0.1 m on the `test` floor is minutes of α) and show nothing new.
#[cfg(feature = "lab")]
pub fn lattice_spacing(s: &str) -> Result<f32, String> {
    let v = finite(s)?;
    if !(0.25..=100.0).contains(&v) {
        return Err(format!("{v} m is not in 0.25..=100 m"));
    }
    Ok(v)
}

/// A field of view in 10..=170 degrees (NaN and infinities refused by name here, not later).
#[cfg(feature = "lab")]
pub fn hfov(s: &str) -> Result<f32, String> {
    let v: f32 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number"))?;
    if !(10.0..=170.0).contains(&v) {
        return Err(format!("{s}: expected 10..=170 degrees"));
    }
    Ok(v)
}

/// A chance in 0..=1 (NaN refused).
#[cfg(feature = "lab")]
pub fn chance(s: &str) -> Result<f32, String> {
    let v: f32 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number"))?;
    if !(0.0..=1.0).contains(&v) {
        return Err(format!("{s}: expected a chance from 0 to 1"));
    }
    Ok(v)
}

/// An angle in degrees, any finite value up to a million (angles wrap).
pub fn degrees(s: &str) -> Result<f32, String> {
    let v = finite(s)?;
    if v.abs() > 1e6 {
        return Err(format!("{v}° is out of range (|angle| <= 1e6)"));
    }
    Ok(v)
}

/// A duration in seconds, above 0 and at most `max`.
#[cfg(feature = "lab")]
pub fn seconds(max: f64) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync + 'static {
    move |s| {
        let v = f64::from(finite(s)?);
        if !(v > 0.0 && v <= max) {
            return Err(format!("{v} s is not in (0, {max}]"));
        }
        Ok(v)
    }
}

/// Frames a second picked from a video (`label --fps`): above 0, at most 240.
#[cfg(feature = "lab")]
pub fn fps(s: &str) -> Result<f64, String> {
    let v = f64::from(finite(s)?);
    if !(v > 0.0 && v <= 240.0) {
        return Err(format!("{s}: expected frames a second in (0, 240]"));
    }
    Ok(v)
}

/// The longest time cap a drive takes: a week, far past any battery.
pub const MAX_MINUTES: f64 = 7.0 * 24.0 * 60.0;

/// A time cap in minutes, above 0 and at most [`MAX_MINUTES`].
pub fn minutes(s: &str) -> Result<f64, String> {
    let v = f64::from(finite(s)?);
    if !(v > 0.0 && v <= MAX_MINUTES) {
        return Err(format!("{v} min is not in (0, {MAX_MINUTES}]"));
    }
    Ok(v)
}

/// `--max-minutes` as a duration.
pub fn cap(minutes: f64) -> std::time::Duration {
    std::time::Duration::from_secs_f64(minutes * 60.0)
}

/// A renderer look (`plain`, `heldout`, `sample:N`).
#[cfg(feature = "lab")]
pub fn style(s: &str) -> Result<vmsr_sim::style::Style, String> {
    vmsr_sim::style::Style::named(s)
        .ok_or_else(|| format!("`{s}`: expected plain, heldout or sample:N (N a seed)"))
}

/// A renderer look's name, checked (`plain`, `heldout`, `sample:N`).
#[cfg(feature = "lab")]
pub fn style_name(s: &str) -> Result<String, String> {
    style(s).map(|_| s.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_time_cap_is_positive_and_at_most_a_week() {
        assert_eq!(minutes("0.5"), Ok(0.5));
        assert_eq!(cap(0.5), std::time::Duration::from_secs(30));
        for bad in ["0", "-1", "nan", "inf", "10081", "x"] {
            assert!(minutes(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn floats_are_finite_and_in_range() {
        assert_eq!(metres("-2.5"), Ok(-2.5));
        for bad in ["nan", "inf", "-inf", "1e39", "1e30", "x", ""] {
            assert!(metres(bad).is_err(), "{bad}");
        }
        assert!(positive_metres("0").is_err());
        assert!(degrees("NaN").is_err());
        #[cfg(feature = "lab")]
        {
            assert!(seconds(600.0)("0").is_err());
            assert!(seconds(600.0)("601").is_err());
            assert_eq!(seconds(600.0)("2"), Ok(2.0));
        }
    }
}
