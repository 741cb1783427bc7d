//! Domain randomisation: other looks for the same floors, so that models trained on rendered
//! frames meet a real camera having seen more than flat colours. A [`Style`] re-colours the
//! regions, textures floors (tiles, wooden planks, carpet) and walls (plaster, wallpaper,
//! posters), changes the light (falloff with distance, exposure, white balance, a brightness
//! gradient across the frame) and the sensor (noise, blur). Datasets draw one per episode
//! (`--randomise`, with a small jitter of camera height, pitch and field of view); evaluation
//! renders plain unless a config names a style (`[sim] style`).
//!
//! [`Style::heldout`] is fixed and never drawn by [`Style::sample`]: carpet floors, walls with
//! posters, a warm, dim light outside the drawn white balances: the "evening office" that
//! measures how randomised models do on a look no training frame had.

use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

/// How floors are textured (in the floor's own cells, 5 cm).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", tag = "kind")]
pub enum FloorTexture {
    /// The building's own two-shade tiles.
    Plain,
    /// Square tiles of `period` cells with darker grout lines.
    Tiles { period: u32 },
    /// Planks `width` cells wide along x, each its own shade, with fine grain.
    Wood { width: u32 },
    /// Speckled pile, cell by cell.
    Carpet,
}

/// How walls are textured (along the wall, metres).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", tag = "kind")]
pub enum WallTexture {
    /// The building's own flat paint and panel seams.
    Plain,
    /// Painted plaster: a slow, uneven shade along the wall.
    Plaster,
    /// Vertical stripes `period` metres apart.
    Wallpaper { period: f32 },
    /// Framed posters at eye height every few metres.
    Posters,
}

/// One look. [`Style::PLAIN`] is the renderer without randomisation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Style {
    /// New colours for every region, drawn from this seed (none: the building's own).
    pub palette_seed: Option<u64>,
    pub floor: FloorTexture,
    pub wall: WallTexture,
    /// Seeds the textures' per-tile, per-plank and per-poster choices and the sensor noise.
    pub texture_seed: u64,
    /// Light falls off as `1 / (1 + fog_per_m * d)` (plain: 0.09).
    pub fog_per_m: f32,
    /// Overall gain.
    pub exposure: f32,
    /// Per-channel gains (red, green, blue).
    pub white_balance: [f32; 3],
    /// Brightness change from the frame's centre to its right and bottom edges (fractions;
    /// a lamp to one side, a window).
    pub gradient: [f32; 2],
    /// Sensor noise, standard deviation in 0..255 levels (0: none).
    pub noise: f32,
    /// A 3x3 binomial blur (focus, motion).
    pub blur: bool,
}

impl Style {
    /// The plain renderer.
    pub const PLAIN: Style = Style {
        palette_seed: None,
        floor: FloorTexture::Plain,
        wall: WallTexture::Plain,
        texture_seed: 0,
        fog_per_m: 0.09,
        exposure: 1.0,
        white_balance: [1.0, 1.0, 1.0],
        gradient: [0.0, 0.0],
        noise: 0.0,
        blur: false,
    };

    /// Whether it draws exactly what the plain renderer draws.
    pub fn is_plain(&self) -> bool {
        *self == Style::PLAIN
    }

    /// A look for one training episode: new colours; plain, tiled or wooden floors; plain,
    /// plaster or papered walls; light and sensor within a camera's usual range. Never carpet
    /// or posters, never the held-out style's warm light.
    pub fn sample(rng: &mut impl Rng) -> Style {
        let floor = match rng.random_range(0..3) {
            0 => FloorTexture::Plain,
            1 => FloorTexture::Tiles {
                period: rng.random_range(4..=12),
            },
            _ => FloorTexture::Wood {
                width: rng.random_range(2..=4),
            },
        };
        let wall = match rng.random_range(0..3) {
            0 => WallTexture::Plain,
            1 => WallTexture::Plaster,
            _ => WallTexture::Wallpaper {
                period: rng.random_range(0.08..0.4),
            },
        };
        // Cool to neutral to slightly warm: red and blue gains within 0.9..1.1 of green.
        let warmth: f32 = rng.random_range(-0.1..0.1);
        Style {
            palette_seed: Some(rng.random()),
            floor,
            wall,
            texture_seed: rng.random(),
            fog_per_m: rng.random_range(0.04..0.16),
            exposure: rng.random_range(0.75..1.25),
            white_balance: [1.0 + warmth, 1.0, 1.0 - warmth],
            gradient: [rng.random_range(-0.25..0.25), rng.random_range(-0.2..0.2)],
            noise: rng.random_range(0.0..6.0),
            blur: rng.random_bool(0.3),
        }
    }

    /// The held-out look (never drawn by [`Style::sample`]): "evening office".
    pub fn heldout() -> Style {
        Style {
            palette_seed: Some(0x0E7E_4106),
            floor: FloorTexture::Carpet,
            wall: WallTexture::Posters,
            texture_seed: 0x0E7E_4107,
            fog_per_m: 0.12,
            exposure: 0.7,
            white_balance: [1.2, 0.97, 0.72],
            gradient: [0.3, 0.0],
            noise: 5.0,
            blur: true,
        }
    }

    /// A style by name, as configs and flags give it: `plain`, `heldout`, or `sample:N`
    /// (what [`Style::sample`] draws from seed N, to look at).
    pub fn named(name: &str) -> Option<Style> {
        match name {
            "plain" => Some(Style::PLAIN),
            "heldout" => Some(Style::heldout()),
            _ => {
                let seed: u64 = name.strip_prefix("sample:")?.parse().ok()?;
                Some(Style::sample(&mut rand_chacha::ChaCha8Rng::seed_from_u64(
                    seed,
                )))
            }
        }
    }
}

/// A well-mixed hash of a few integers (SplitMix64's finaliser).
#[inline]
pub(crate) fn hash(a: u64, b: u64, c: u64) -> u64 {
    let mut z = a
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(b.wrapping_mul(0xC2B2_AE3D_27D4_EB4F))
        .wrapping_add(c.wrapping_mul(0x1656_67B1_9E37_79F9));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A hash as a brightness factor in `1 - amp ..= 1 + amp`, in 256ths.
#[inline]
pub(crate) fn jitter(h: u64, amp: f32) -> u32 {
    let u = (h >> 40) as f32 / (1u64 << 24) as f32;
    (256.0 * (1.0 + amp * (2.0 * u - 1.0))).clamp(0.0, 512.0) as u32
}

/// The light and the sensor, on a finished frame (row-major RGB, `w` x `h`). `frame_key`
/// seeds the noise, so one pose always gives the same bytes.
pub(crate) fn develop(style: &Style, out: &mut [u8], w: usize, h: usize, frame_key: u64) {
    if style.blur {
        blur(out, w, h);
    }
    let gains: [f32; 3] = std::array::from_fn(|c| style.exposure * style.white_balance[c]);
    let (gx, gy) = (style.gradient[0], style.gradient[1]);
    let noise = style.noise;
    for y in 0..h {
        let fy = if h > 1 {
            2.0 * y as f32 / (h - 1) as f32 - 1.0
        } else {
            0.0
        };
        for x in 0..w {
            let fx = if w > 1 {
                2.0 * x as f32 / (w - 1) as f32 - 1.0
            } else {
                0.0
            };
            let light = (1.0 + gx * fx + gy * fy).max(0.0);
            let px = &mut out[3 * (y * w + x)..3 * (y * w + x) + 3];
            let n = if noise > 0.0 {
                // The sum of two uniforms: a triangle of the same standard deviation.
                let r = hash(style.texture_seed ^ frame_key, (y * w + x) as u64, 7);
                let (a, b) = ((r >> 40) as f32, ((r >> 16) & 0xFF_FFFF) as f32);
                let u = (a + b) / (1u64 << 24) as f32 - 1.0;
                u * noise * 2.449
            } else {
                0.0
            };
            for c in 0..3 {
                let v = f32::from(px[c]) * gains[c] * light + n;
                px[c] = v.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
}

/// A 3x3 binomial blur ([1 2 1] / 4 each way), edges clamped.
fn blur(out: &mut [u8], w: usize, h: usize) {
    let src = out.to_vec();
    let at = |x: usize, y: usize, c: usize| u32::from(src[3 * (y * w + x) + c]);
    for y in 0..h {
        let (y0, y1) = (y.saturating_sub(1), (y + 1).min(h - 1));
        for x in 0..w {
            let (x0, x1) = (x.saturating_sub(1), (x + 1).min(w - 1));
            for c in 0..3 {
                let row = |yy| at(x0, yy, c) + 2 * at(x, yy, c) + at(x1, yy, c);
                let v = row(y0) + 2 * row(y) + row(y1);
                out[3 * (y * w + x) + c] = ((v + 8) / 16) as u8;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sampled_styles_never_are_the_heldout_one() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let held = Style::heldout();
        for _ in 0..2000 {
            let s = Style::sample(&mut rng);
            assert!(!matches!(s.floor, FloorTexture::Carpet));
            assert!(!matches!(s.wall, WallTexture::Posters));
            assert!(s.white_balance[0] < held.white_balance[0]);
            assert!(s.white_balance[2] > held.white_balance[2]);
            assert!(!s.is_plain());
        }
        assert!(Style::PLAIN.is_plain() && Style::named("plain") == Some(Style::PLAIN));
        assert_eq!(Style::named("heldout"), Some(held));
        assert_eq!(Style::named("night"), None);
    }

    #[test]
    fn developing_a_frame_is_deterministic_and_does_what_it_says() {
        let (w, h) = (8, 6);
        let flat = vec![100u8; w * h * 3];
        let mut plain = flat.clone();
        develop(&Style::PLAIN, &mut plain, w, h, 1);
        assert_eq!(plain, flat);
        let dim = Style {
            exposure: 0.5,
            ..Style::PLAIN
        };
        let mut out = flat.clone();
        develop(&dim, &mut out, w, h, 1);
        assert!(out.iter().all(|&v| v == 50));
        let noisy = Style {
            noise: 4.0,
            ..Style::PLAIN
        };
        let (mut a, mut b, mut c) = (flat.clone(), flat.clone(), flat.clone());
        develop(&noisy, &mut a, w, h, 1);
        develop(&noisy, &mut b, w, h, 1);
        develop(&noisy, &mut c, w, h, 2);
        assert_eq!(a, b);
        assert_ne!(a, c);
        let mean = a.iter().map(|&v| f64::from(v)).sum::<f64>() / a.len() as f64;
        assert!((mean - 100.0).abs() < 1.5, "{mean}");
        let sd = (a
            .iter()
            .map(|&v| (f64::from(v) - mean).powi(2))
            .sum::<f64>()
            / a.len() as f64)
            .sqrt();
        assert!((sd - 4.0).abs() < 1.5, "{sd}");
        // Warm light: more red than blue.
        let mut warm = flat;
        develop(&Style::heldout(), &mut warm, w, h, 1);
        let (r, b): (u32, u32) = warm.chunks_exact(3).fold((0, 0), |(r, b), p| {
            (r + u32::from(p[0]), b + u32::from(p[2]))
        });
        assert!(r > b + 30 * (w * h) as u32, "{r} {b}");
    }
}
