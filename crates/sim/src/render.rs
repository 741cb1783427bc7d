//! First-person RGB rendering of a building on the CPU: a column raycaster over the occupancy
//! grid, with floor and ceiling cast per pixel.
//!
//! Geometry. One ray per image column, traced through the grid with a DDA that skips open
//! space using a chessboard distance field (so long corridors cost a few steps, not hundreds).
//! Occupied cells are walls from the floor to the building's ceiling height; furniture cells
//! are blocks of their piece's own height, and a column that meets one casts a second ray, past
//! furniture, for the wall seen above it. A wall at
//! perpendicular distance `d` spans rows `horizon + f (h_cam - z) / d` for `z` in
//! `[0, ceiling]`; floor and ceiling pixels are inverse-projected (row → distance, column ray →
//! world point) so they are textured by the region of the cell they show and the camera height
//! changes what is seen. Pitch is a vertical image shift (y-shear, `horizon = cy + f tan(pitch)`):
//! exact for the horizon and for vertical edges, an approximation of a true tilted pinhole that
//! stays close at the paper's -35..5° and keeps walls vertical, which is what a raycaster can do
//! cheaply.
//!
//! Appearance. Colours come from a palette seeded by the building's `palette_seed`, one look per
//! region (walls, floor, panel seams, dado rail), so rooms differ from each other and buildings
//! differ from each other; door frames (walls next to a `Door` region) get the building's frame
//! colour; a skirting band runs along the floor; everything fades with distance. The same
//! building, camera and pose always give the same bytes.

use crate::furniture::Piece;
use crate::style::{self, FloorTexture, Style, WallTexture};
use image::RgbImage;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::{Arc, Mutex};
use vmsr_runtime::config::CameraConfig;
use vmsr_runtime::map::grid::{OccupancyGrid, Region, RegionKind};
use vmsr_runtime::pose::Pose;

/// Height of the skirting band along the floor, metres.
const SKIRTING_M: f32 = 0.12;
/// Dado rail (a horizontal band on some walls): from, to, metres above the floor.
const DADO_M: (f32, f32) = (0.90, 0.96);
/// Width of a vertical panel seam on a wall, metres.
const SEAM_M: f32 = 0.05;
/// Width of a stripe (book spine, leaf) on furniture, metres.
const STRIPE_M: f32 = 0.04;
/// Height of the trim along a piece of furniture's top, metres.
const TRIM_M: f32 = 0.05;
/// How far from a door region a wall cell still counts as the door frame, in cells.
const DOOR_FRAME_CELLS: i64 = 3;
/// Posters (a style's walls): from, to, metres above the floor, and one slot along the wall
/// every this many metres.
const POSTER_M: (f32, f32) = (1.1, 1.75);
const POSTER_EVERY_M: f32 = 2.5;
/// Fixed-point fraction bits for floor and ceiling coordinates (in cells).
const FIX: u32 = 16;

/// Why a camera model was refused.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("camera {what} = {value}: expected {expected}")]
    Camera {
        what: &'static str,
        value: String,
        expected: &'static str,
    },
    #[error("frame buffer of {len} bytes: expected width x height x 3 = {expected}")]
    Buffer { len: usize, expected: usize },
    #[error("[sim] style = {name:?}: expected \"plain\", \"heldout\" or \"sample:N\" (N a seed)")]
    Style { name: String },
}

/// The pinhole the renderer draws through (paper defaults: 1.2 m, -15°, 60°).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraModel {
    /// Optical centre above the floor, metres.
    pub height_m: f32,
    /// Elevation from horizontal, degrees (negative looks down).
    pub pitch_deg: f32,
    /// Horizontal field of view, degrees.
    pub hfov_deg: f32,
    pub width: u32,
    pub height: u32,
}

impl CameraModel {
    /// Checks the numbers a renderer needs; the message names the field.
    pub fn validate(&self) -> Result<(), RenderError> {
        let bad = |what, value: f64, expected| {
            Err(RenderError::Camera {
                what,
                value: value.to_string(),
                expected,
            })
        };
        if !(self.height_m > 0.0 && self.height_m < 10.0) {
            return bad("height_m", self.height_m.into(), "0 < height < 10 m");
        }
        if !(-80.0..=80.0).contains(&self.pitch_deg) {
            return bad("pitch_deg", self.pitch_deg.into(), "-80..=80 degrees");
        }
        if !(self.hfov_deg >= 10.0 && self.hfov_deg <= 170.0) {
            return bad("hfov_deg", self.hfov_deg.into(), "10..=170 degrees");
        }
        if !(1..=8192).contains(&self.width) {
            return bad("width", self.width.into(), "1..=8192 pixels");
        }
        if !(1..=8192).contains(&self.height) {
            return bad("height", self.height.into(), "1..=8192 pixels");
        }
        Ok(())
    }

    /// Focal length in pixels (square pixels, from the horizontal field of view).
    pub fn focal_px(&self) -> f32 {
        self.width as f32 / 2.0 / (self.hfov_deg.to_radians() / 2.0).tan()
    }

    /// Image row (continuous, 0 at the top edge) where the horizon falls: above the centre
    /// when the camera looks down (negative pitch).
    pub fn horizon_row(&self) -> f32 {
        self.height as f32 / 2.0 + self.focal_px() * self.pitch_deg.to_radians().tan()
    }
}

impl From<&CameraConfig> for CameraModel {
    fn from(c: &CameraConfig) -> CameraModel {
        CameraModel {
            height_m: c.height_m,
            pitch_deg: c.pitch_deg,
            hfov_deg: c.hfov_deg,
            width: c.width,
            height: c.height,
        }
    }
}

/// How one region looks.
#[derive(Clone, Copy, Debug)]
struct RegionLook {
    wall: [u8; 3],
    floor: [u8; 3],
    floor_alt: [u8; 3],
    seam: [u8; 3],
    /// Distance between vertical panel seams, metres.
    seam_period_m: f32,
    dado: Option<[u8; 3]>,
    /// Furniture: height, the band at its foot (plinth, pot) and its height, and stripes
    /// (book spines, leaves) that replace the body colour every few centimetres.
    height_m: f32,
    base: Option<([u8; 3], f32)>,
    stripes: Option<[[u8; 3]; 4]>,
}

/// Everything about a building the renderer needs, precomputed once and shared by every
/// camera (datasets jitter the camera per episode and reuse the scene).
#[derive(Debug)]
struct Scene {
    width: usize,
    height: usize,
    cell_m: f32,
    origin: (f32, f32),
    /// Chessboard distance (cells) from each cell to the nearest occupied cell or the grid's
    /// edge; 0 for occupied cells. Drives both the wall test and open-space skipping.
    clearance: Vec<u8>,
    /// The same with furniture counted as floor, for the wall behind a piece (empty when the
    /// building has no furniture).
    wall_clearance: Vec<u8>,
    /// Per region: true for a piece of furniture.
    furniture: Vec<bool>,
    region: Vec<u16>,
    /// True for occupied cells drawn as a door frame.
    door_frame: Vec<bool>,
    looks: Arc<Vec<RegionLook>>,
    /// The regions, for a style's new palette.
    regions: Vec<Region>,
    door_frame_colour: [u8; 3],
    skirting: [u8; 3],
    ceiling: [u8; 3],
    ceiling_line: [u8; 3],
    ceiling_lamp: [u8; 3],
    ceiling_m: f32,
}

/// Per-column result of the raycast for the current frame.
#[derive(Clone, Copy, Debug, Default)]
struct ColumnSpan {
    /// First wall row; rows above are ceiling.
    wall_start: u32,
    /// Rows from `wall_start` to here show the wall behind a piece of furniture.
    back_end: u32,
    /// Rows from here (inclusive) to `skirt_start` are the dado rail, if any.
    dado_start: u32,
    dado_end: u32,
    skirt_start: u32,
    /// First floor row.
    wall_end: u32,
    wall: [u8; 3],
    dado: [u8; 3],
    skirt: [u8; 3],
    back: [u8; 3],
}

/// Per-row constants of the current camera.
#[derive(Clone, Copy, Debug, Default)]
struct RowCast {
    /// Forward distance (metres) of the floor or ceiling point at this row; 0 on the horizon.
    distance_m: f32,
    /// Brightness at that distance, 0..=256.
    shade: u32,
    floor: bool,
}

/// Scratch reused across frames so rendering allocates nothing.
#[derive(Debug, Default)]
struct Scratch {
    columns: Vec<ColumnSpan>,
    /// Per column, a poster's rows and colour (a style with posters only).
    posters: Vec<Option<(u32, u32, [u8; 3])>>,
}

/// Renders first-person frames of one building through one camera model.
///
/// Cheap to re-target: [`Renderer::with_camera`] shares the building's precomputed scene.
/// `render` takes `&self`; its per-frame scratch sits behind a mutex that is only contended if
/// one renderer is shared by threads (then a thread renders with a temporary scratch instead of
/// waiting; give each thread its own clone to avoid that allocation).
#[derive(Debug)]
pub struct Renderer {
    scene: Arc<Scene>,
    /// The regions' looks: the building's own, or a style's palette.
    looks: Arc<Vec<RegionLook>>,
    style: Style,
    /// A style's wooden floor colour.
    wood: [u8; 3],
    camera: CameraModel,
    focal: f32,
    horizon: f32,
    /// Lateral offset (left positive) of each column's ray per metre forward.
    column_tan: Vec<f32>,
    rows: Vec<RowCast>,
    scratch: Mutex<Scratch>,
}

impl Clone for Renderer {
    fn clone(&self) -> Renderer {
        Renderer {
            scene: Arc::clone(&self.scene),
            looks: Arc::clone(&self.looks),
            style: self.style,
            wood: self.wood,
            camera: self.camera,
            focal: self.focal,
            horizon: self.horizon,
            column_tan: self.column_tan.clone(),
            rows: self.rows.clone(),
            scratch: Mutex::new(Scratch::default()),
        }
    }
}

impl Renderer {
    /// A renderer for a building, whose look comes from its palette seed.
    pub fn new(
        building: Arc<vmsr_runtime::map::Building>,
        camera: CameraModel,
    ) -> Result<Renderer, RenderError> {
        Renderer::from_grid(&building.grid, building.palette_seed, camera)
    }

    /// A renderer of a building through a config's camera, in its `[sim] style`.
    pub fn for_config(
        building: Arc<vmsr_runtime::map::Building>,
        config: &vmsr_runtime::config::Config,
    ) -> Result<Renderer, RenderError> {
        let style = Style::named(&config.sim.style).ok_or_else(|| RenderError::Style {
            name: config.sim.style.clone(),
        })?;
        Ok(Renderer::new(building, CameraModel::from(&config.camera))?.with_style(style))
    }

    /// A renderer for a bare grid (tests, loaded maps before they become buildings).
    pub fn from_grid(
        grid: &OccupancyGrid,
        palette_seed: u64,
        camera: CameraModel,
    ) -> Result<Renderer, RenderError> {
        camera.validate()?;
        let scene = Arc::new(Scene::new(grid, palette_seed));
        let looks = Arc::clone(&scene.looks);
        Ok(Renderer::with_scene(
            scene,
            camera,
            Style::PLAIN,
            looks,
            [0, 0, 0],
        ))
    }

    /// The same building through another camera (per-episode jitter); shares the scene and
    /// keeps the style.
    pub fn with_camera(&self, camera: CameraModel) -> Result<Renderer, RenderError> {
        camera.validate()?;
        Ok(Renderer::with_scene(
            Arc::clone(&self.scene),
            camera,
            self.style,
            Arc::clone(&self.looks),
            self.wood,
        ))
    }

    /// The same building and camera in another look ([`Style`]); shares the scene.
    pub fn with_style(&self, style: Style) -> Renderer {
        let s = &self.scene;
        let looks = match style.palette_seed {
            None => Arc::clone(&s.looks),
            Some(seed) => {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let hue = rng.random_range(0.0..360.0);
                let looks: Vec<RegionLook> = if s.regions.is_empty() {
                    vec![region_look(&plain_room(), hue, &mut rng)]
                } else {
                    s.regions
                        .iter()
                        .map(|r| region_look(r, hue, &mut rng))
                        .collect()
                };
                Arc::new(looks)
            }
        };
        let mut rng = ChaCha8Rng::seed_from_u64(style.texture_seed);
        let wood = hsv(
            rng.random_range(18.0..42.0),
            rng.random_range(0.35..0.7),
            rng.random_range(0.3..0.65),
        );
        Renderer::with_scene(Arc::clone(s), self.camera, style, looks, wood)
    }

    pub fn style(&self) -> &Style {
        &self.style
    }

    pub fn camera(&self) -> &CameraModel {
        &self.camera
    }

    /// A renderer of `scene` through `camera` in `style`, its regions looking like `looks`
    /// and its wooden floors `wood`.
    fn with_scene(
        scene: Arc<Scene>,
        camera: CameraModel,
        style: Style,
        looks: Arc<Vec<RegionLook>>,
        wood: [u8; 3],
    ) -> Renderer {
        let focal = camera.focal_px();
        let horizon = camera.horizon_row();
        let half_w = camera.width as f32 / 2.0;
        let column_tan = (0..camera.width)
            .map(|c| (half_w - (c as f32 + 0.5)) / focal)
            .collect();
        let rows = (0..camera.height)
            .map(|r| {
                let below = r as f32 + 0.5 - horizon;
                let (distance_m, floor) = if below > 0.0 {
                    (focal * camera.height_m / below, true)
                } else if below < 0.0 {
                    (
                        focal * (scene.ceiling_m - camera.height_m).max(0.05) / -below,
                        false,
                    )
                } else {
                    (0.0, true)
                };
                RowCast {
                    distance_m,
                    shade: shade_at(distance_m, style.fog_per_m),
                    floor,
                }
            })
            .collect();
        Renderer {
            looks,
            style,
            wood,
            scene,
            camera,
            focal,
            horizon,
            column_tan,
            rows,
            scratch: Mutex::new(Scratch::default()),
        }
    }

    /// Draws what the camera sees from `pose` into `out`, resizing `out` if its size differs
    /// from the camera's (the only allocation, and only then).
    pub fn render(&self, pose: &Pose, out: &mut RgbImage) {
        if out.dimensions() != (self.camera.width, self.camera.height) {
            *out = RgbImage::new(self.camera.width, self.camera.height);
        }
        self.render_scratch(pose, out.as_mut());
    }

    /// Draws what the camera sees from `pose` into a caller's row-major RGB buffer (a slot of
    /// a vector environment's frame batch, a numpy array), so frames need no copy. `out` must
    /// hold exactly `width * height * 3` bytes; anything else is refused and left untouched.
    pub fn render_into(&self, pose: &Pose, out: &mut [u8]) -> Result<(), RenderError> {
        let expected = self.camera.width as usize * self.camera.height as usize * 3;
        if out.len() != expected {
            return Err(RenderError::Buffer {
                len: out.len(),
                expected,
            });
        }
        self.render_scratch(pose, out);
        Ok(())
    }

    fn render_scratch(&self, pose: &Pose, out: &mut [u8]) {
        match self.scratch.try_lock() {
            Ok(mut scratch) => self.render_with(pose, out, &mut scratch),
            Err(_) => self.render_with(pose, out, &mut Scratch::default()),
        }
        if !self.style.is_plain() {
            // The noise follows the pose: the same pose, the same bytes.
            let key = style::hash(
                u64::from(pose.x.to_bits()),
                u64::from(pose.y.to_bits()),
                u64::from(pose.heading.to_bits()),
            );
            let (w, h) = (self.camera.width as usize, self.camera.height as usize);
            style::develop(&self.style, out, w, h, key);
        }
    }

    /// For each image column, the rows that show wall from `pose` (rows above are ceiling,
    /// rows below floor). For tests and for people debugging a view; allocates.
    pub fn wall_rows(&self, pose: &Pose) -> Vec<std::ops::Range<u32>> {
        let mut scratch = Scratch::default();
        let mut frame = RgbImage::new(self.camera.width, self.camera.height);
        self.render_with(pose, frame.as_mut(), &mut scratch);
        scratch
            .columns
            .iter()
            .map(|c| c.wall_start..c.wall_end)
            .collect()
    }

    /// How many image columns see a piece of furniture from `pose` (benchmarks, tests).
    pub fn furniture_columns(&self, pose: &Pose) -> usize {
        let s = &*self.scene;
        let ((ox, oy), rays) = self.rays(pose);
        rays.filter(|&(rdx, rdy)| s.cast(&s.clearance, ox, oy, rdx, rdy).furniture)
            .count()
    }

    /// The camera's position in cells, and each column's ray: forward (cos, sin) plus the
    /// column's tangent times left (-sin, cos), so the forward component is exactly 1 and the
    /// ray parameter is the perpendicular distance.
    fn rays<'a>(&'a self, pose: &Pose) -> ((f32, f32), impl Iterator<Item = (f32, f32)> + 'a) {
        let s = &*self.scene;
        let (cos_h, sin_h) = (pose.heading.cos(), pose.heading.sin());
        let origin = (
            (pose.x - s.origin.0) / s.cell_m,
            (pose.y - s.origin.1) / s.cell_m,
        );
        let rays = self
            .column_tan
            .iter()
            .map(move |&t| (cos_h - t * sin_h, sin_h + t * cos_h));
        (origin, rays)
    }

    fn render_with(&self, pose: &Pose, out: &mut [u8], scratch: &mut Scratch) {
        let s = &*self.scene;
        let w = self.camera.width as usize;
        scratch.columns.resize(w, ColumnSpan::default());
        let (cos_h, sin_h) = (pose.heading.cos(), pose.heading.sin());
        let ((ox, oy), rays) = self.rays(pose);
        let hc = self.camera.height_m;
        let mut farthest_m = 0.0f32;
        let posters = self.style.wall == WallTexture::Posters;
        scratch.posters.clear();
        for (col, (rdx, rdy)) in scratch.columns.iter_mut().zip(rays) {
            let hit = s.cast(&s.clearance, ox, oy, rdx, rdy);
            let d_m = (hit.distance_cells * s.cell_m).max(0.01);
            farthest_m = farthest_m.max(d_m);
            *col = self.column_span(&hit, d_m, hc);
            if posters {
                scratch.posters.push(self.poster_band(&hit, d_m, hc, col));
            }
            if hit.furniture && col.wall_start > 0 {
                // Above the piece: the wall behind it.
                let from = (hit.distance_cells, hit.last_free);
                let back = s.cast_from(&s.wall_clearance, ox, oy, rdx, rdy, from);
                let back_m = (back.distance_cells * s.cell_m).max(d_m);
                farthest_m = farthest_m.max(back_m);
                let span = self.column_span(&back, back_m, hc);
                col.wall_start = span.wall_start.min(col.back_end);
                col.back = span.wall;
            }
        }
        self.fill(out, scratch, ox, oy, cos_h, sin_h, farthest_m);
        // Posters over the walls they hang on, in a pass of their own so that the plain
        // renderer's pixel loop does not test for them.
        for (c, band) in scratch.posters.iter().enumerate() {
            if let Some((from, to, rgb)) = *band {
                for r in from..to {
                    let i = 3 * (r as usize * w + c);
                    out[i..i + 3].copy_from_slice(&rgb);
                }
            }
        }
    }

    /// The rows a poster covers in a column whose ray `hit` a wall at `d_m`, and its colour,
    /// within the wall's rows above the skirting.
    fn poster_band(
        &self,
        hit: &Hit,
        d_m: f32,
        hc: f32,
        col: &ColumnSpan,
    ) -> Option<(u32, u32, [u8; 3])> {
        let colour = self.poster(hit)?;
        let h = self.camera.height as f32;
        let k = self.focal / d_m;
        let row_of =
            |z: f32| -> u32 { (self.horizon + k * (hc - z) - 0.5).ceil().clamp(0.0, h) as u32 };
        let from = row_of(POSTER_M.1).max(col.wall_start);
        let to = row_of(POSTER_M.0).min(col.skirt_start);
        let brightness = self.wall_brightness(hit, d_m);
        (from < to).then_some((from, to, scale(colour, brightness)))
    }

    /// Rows and colours of one column's wall.
    fn column_span(&self, hit: &Hit, d_m: f32, hc: f32) -> ColumnSpan {
        let s = &*self.scene;
        let h = self.camera.height as f32;
        let k = self.focal / d_m;
        let row_of = |z: f32| -> u32 {
            let r = self.horizon + k * (hc - z);
            // A pixel belongs to the band if its centre is inside: first row with r0 + 0.5 >= r.
            (r - 0.5).ceil().clamp(0.0, h) as u32
        };
        let look = &self.looks[(hit.region as usize).min(self.looks.len() - 1)];
        let top_m = if hit.furniture {
            look.height_m.min(s.ceiling_m)
        } else {
            s.ceiling_m
        };
        let wall_start = row_of(top_m);
        let wall_end = row_of(0.0);
        let (skirt, skirt_m) = match (hit.furniture, look.base) {
            (true, Some(base)) => base,
            (true, None) => (look.wall, 0.0),
            (false, _) => (s.skirting, SKIRTING_M),
        };
        let skirt_start = row_of(skirt_m).max(wall_start);
        let brightness = self.wall_brightness(hit, d_m);
        let (wall, dado) = if hit.door_frame {
            (s.door_frame_colour, None)
        } else {
            let u = hit.along_m / look.seam_period_m;
            let seam = (u - u.floor()) * look.seam_period_m < SEAM_M;
            let body = match look.stripes {
                // A few centimetres per stripe, colours hashed from the stripe's index.
                Some(stripes) => {
                    let n = (hit.along_m / STRIPE_M).floor() as i64 as u64;
                    stripes[(n.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 62) as usize]
                }
                None if hit.furniture => look.wall,
                None => self.wall_texture(look.wall, hit.along_m),
            };
            let seam = seam && self.style.wall == WallTexture::Plain;
            (if seam { look.seam } else { body }, look.dado)
        };
        // Walls: the dado rail; furniture: a trim along its top.
        let band = if hit.furniture {
            (top_m, top_m - TRIM_M)
        } else {
            DADO_M
        };
        let (dado_start, dado_end) = match dado {
            Some(_) => (
                row_of(band.1.max(band.0)).max(wall_start),
                row_of(band.0.min(band.1)).max(wall_start),
            ),
            None => (wall_start, wall_start),
        };
        ColumnSpan {
            wall_start,
            back_end: wall_start,
            dado_start,
            dado_end,
            skirt_start,
            wall_end,
            wall: scale(wall, brightness),
            dado: scale(dado.unwrap_or(wall), brightness),
            skirt: scale(skirt, brightness),
            back: [0, 0, 0],
        }
    }

    /// How lit a wall `d_m` away is, in 256ths: the light's falloff, and faces along y a
    /// little darker than faces along x.
    fn wall_brightness(&self, hit: &Hit, d_m: f32) -> u32 {
        shade_at(d_m, self.style.fog_per_m) * if hit.x_side { 256 } else { 210 } / 256
    }

    /// A wall's colour at `along_m` in the style's wall texture.
    fn wall_texture(&self, paint: [u8; 3], along_m: f32) -> [u8; 3] {
        let seed = self.style.texture_seed;
        match self.style.wall {
            WallTexture::Plain | WallTexture::Posters => paint,
            WallTexture::Plaster => {
                let strip = (along_m / 0.15).floor() as i64 as u64;
                scale(paint, style::jitter(style::hash(seed, strip, 1), 0.07))
            }
            WallTexture::Wallpaper { period } => {
                let stripe = (along_m / period.max(0.02)).floor() as i64;
                if stripe.rem_euclid(2) == 0 {
                    paint
                } else {
                    scale(paint, 205)
                }
            }
        }
    }

    /// The poster a wall (not furniture, not a door frame) shows at the hit, if any: one in
    /// a frame of `POSTER_EVERY_M` metres along the wall, most frames.
    fn poster(&self, hit: &Hit) -> Option<[u8; 3]> {
        if self.style.wall != WallTexture::Posters || hit.furniture || hit.door_frame {
            return None;
        }
        let slot = (hit.along_m / POSTER_EVERY_M).floor();
        let within = hit.along_m - slot * POSTER_EVERY_M;
        let h = style::hash(self.style.texture_seed, slot as i64 as u64, 2);
        let (from, width) = (0.4 + (h & 0xFF) as f32 / 255.0 * 0.8, 0.6);
        if h >> 62 == 0 || !(from..from + width).contains(&within) {
            return None;
        }
        let edge = within - from < 0.04 || from + width - within < 0.04;
        Some(if edge {
            [40, 36, 30]
        } else {
            hsv(
                ((h >> 20) % 360) as f32,
                0.6,
                0.45 + ((h >> 12) & 0x3F) as f32 / 160.0,
            )
        })
    }

    /// Writes every pixel row by row: ceiling above each column's wall, the wall, the floor.
    #[allow(clippy::too_many_arguments)]
    fn fill(
        &self,
        out: &mut [u8],
        scratch: &Scratch,
        ox: f32,
        oy: f32,
        cos_h: f32,
        sin_h: f32,
        farthest_m: f32,
    ) {
        let s = &*self.scene;
        let w = self.camera.width as usize;
        let t0 = self.column_tan.first().copied().unwrap_or(0.0);
        let dt = -1.0 / self.focal;
        let one = (1i64 << FIX) as f32;
        let (gw, gh) = (s.width as u32, s.height as u32);
        let plain_floor = self.style.floor == FloorTexture::Plain;
        for ((r, row), cast) in out.chunks_exact_mut(w * 3).enumerate().zip(&self.rows) {
            let r = r as u32;
            // The world point under column 0 and its step per column, in fixed-point cells.
            // Distances beyond the farthest wall are never visible; clamping keeps the fixed
            // point in range.
            let d_cells = cast.distance_m.min(farthest_m + 1.0) / s.cell_m;
            let px = ox + d_cells * (cos_h - t0 * sin_h);
            let py = oy + d_cells * (sin_h + t0 * cos_h);
            let mut fx = (px * one) as i32;
            let mut fy = (py * one) as i32;
            let sx = (d_cells * dt * -sin_h * one) as i32;
            let sy = (d_cells * dt * cos_h * one) as i32;
            let shade_row = cast.shade;
            let ceiling = scale(s.ceiling, shade_row);
            let ceiling_line = scale(s.ceiling_line, shade_row);
            let lamp = scale(s.ceiling_lamp, shade_row.max(200));
            for (px, col) in row.chunks_exact_mut(3).zip(&scratch.columns) {
                let ci = (fx >> FIX) as u32;
                let cj = (fy >> FIX) as u32;
                fx = fx.wrapping_add(sx);
                fy = fy.wrapping_add(sy);
                let rgb = if r < col.wall_start {
                    // Ceiling tiles of 16 cells (0.8 m) with a lamp in some, grid lines between.
                    if ci & 15 == 0 || cj & 15 == 0 {
                        ceiling_line
                    } else if (ci >> 4).wrapping_add(cj >> 4).is_multiple_of(3)
                        && (ci & 15) > 3
                        && (ci & 15) < 13
                        && (cj & 15) > 5
                        && (cj & 15) < 11
                    {
                        lamp
                    } else {
                        ceiling
                    }
                } else if r < col.wall_end {
                    if r < col.back_end {
                        col.back
                    } else if r >= col.skirt_start {
                        col.skirt
                    } else if r >= col.dado_start && r < col.dado_end {
                        col.dado
                    } else {
                        col.wall
                    }
                } else if cast.floor && ci < gw && cj < gh {
                    let region = s.region[cj as usize * s.width + ci as usize] as usize;
                    let look = &self.looks[region.min(self.looks.len() - 1)];
                    let base = if plain_floor {
                        // Floor tiles of 8 cells (0.4 m) in two shades.
                        if ((ci >> 3) ^ (cj >> 3)) & 1 == 0 {
                            look.floor
                        } else {
                            look.floor_alt
                        }
                    } else {
                        self.floor_texture(look, ci, cj)
                    };
                    scale(base, shade_row)
                } else {
                    [0, 0, 0]
                };
                px.copy_from_slice(&rgb);
            }
        }
    }
}

impl Renderer {
    /// The floor's colour at cell `(ci, cj)` of a region that looks like `look`, in a
    /// style's floor texture (the plain floor is drawn inline).
    #[inline(never)]
    fn floor_texture(&self, look: &RegionLook, ci: u32, cj: u32) -> [u8; 3] {
        let seed = self.style.texture_seed;
        match self.style.floor {
            // Floor tiles of 8 cells (0.4 m) in two shades.
            FloorTexture::Plain => {
                if ((ci >> 3) ^ (cj >> 3)) & 1 == 0 {
                    look.floor
                } else {
                    look.floor_alt
                }
            }
            FloorTexture::Tiles { period } => {
                let p = period.max(2);
                if ci.is_multiple_of(p) || cj.is_multiple_of(p) {
                    scale(look.floor, 165)
                } else {
                    let tile = style::hash(seed, u64::from(ci / p), u64::from(cj / p));
                    scale(look.floor, style::jitter(tile, 0.06))
                }
            }
            FloorTexture::Wood { width } => {
                let plank = cj / width.max(1);
                let offset = (style::hash(seed, u64::from(plank), 3) % 37) as u32;
                let board = (ci + offset) / 40;
                let k = style::jitter(style::hash(seed, u64::from(plank), u64::from(board)), 0.16);
                let grain = style::jitter(
                    style::hash(seed ^ 5, u64::from(plank), u64::from(ci / 2)),
                    0.04,
                );
                if cj.is_multiple_of(width.max(1)) {
                    scale(self.wood, k * 170 / 256)
                } else {
                    scale(self.wood, k * grain / 256)
                }
            }
            FloorTexture::Carpet => scale(
                look.floor,
                style::jitter(style::hash(seed, u64::from(ci), u64::from(cj)), 0.18),
            ),
        }
    }
}

/// Where a ray met a wall.
#[derive(Clone, Copy, Debug)]
struct Hit {
    /// Ray parameter at the hit, in cells; equals the perpendicular distance.
    distance_cells: f32,
    /// True if the ray crossed a cell boundary of constant x (an east- or west-facing wall).
    x_side: bool,
    /// Region of the free cell the ray left.
    region: u16,
    door_frame: bool,
    /// The cell hit is a piece of furniture (then `region` is the piece's).
    furniture: bool,
    /// The last free cell the ray crossed.
    last_free: Option<usize>,
    /// Position along the wall face, metres (texture coordinate).
    along_m: f32,
}

impl Scene {
    fn new(grid: &OccupancyGrid, palette_seed: u64) -> Scene {
        let (w, h) = (grid.width(), grid.height());
        let clearance = chessboard_clearance(grid, &[]);
        let furniture: Vec<bool> = grid
            .regions()
            .iter()
            .map(|r| r.kind == RegionKind::Furniture)
            .collect();
        let wall_clearance = if furniture.iter().any(|f| *f) {
            chessboard_clearance(grid, &furniture)
        } else {
            Vec::new()
        };
        let door_ids: Vec<bool> = grid
            .regions()
            .iter()
            .map(|r| r.kind == RegionKind::Door)
            .collect();
        let region = grid.region_ids().to_vec();
        let is_door_cell = |i: i64, j: i64| {
            grid.is_free(i, j)
                && door_ids
                    .get(grid.region_at(i, j) as usize)
                    .copied()
                    .unwrap_or(false)
        };
        let mut door_frame = vec![false; w * h];
        if door_ids.iter().any(|d| *d) {
            for j in 0..h as i64 {
                for i in 0..w as i64 {
                    if !is_door_cell(i, j) {
                        continue;
                    }
                    for dj in -DOOR_FRAME_CELLS..=DOOR_FRAME_CELLS {
                        for di in -DOOR_FRAME_CELLS..=DOOR_FRAME_CELLS {
                            let (a, b) = (i + di, j + dj);
                            if grid.contains(a, b) && !grid.is_free(a, b) {
                                door_frame[grid.index(a as usize, b as usize)] = true;
                            }
                        }
                    }
                }
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(palette_seed);
        // Building-wide choices first so adding a region does not change them.
        let ceiling_m = rng.random_range(2.4..3.0);
        let ceiling = hsv(
            rng.random_range(0.0..360.0),
            rng.random_range(0.0..0.12),
            0.90,
        );
        let ceiling_line = scale(ceiling, 180);
        let ceiling_lamp = [255, 252, 235];
        let door_frame_colour = hsv(
            rng.random_range(0.0..360.0),
            rng.random_range(0.5..0.9),
            rng.random_range(0.25..0.55),
        );
        let skirting = hsv(
            rng.random_range(0.0..360.0),
            rng.random_range(0.1..0.5),
            rng.random_range(0.15..0.4),
        );
        let corridor_hue = rng.random_range(0.0..360.0);
        let looks = grid
            .regions()
            .iter()
            .map(|r| region_look(r, corridor_hue, &mut rng))
            .collect::<Vec<_>>();
        let looks = if looks.is_empty() {
            vec![region_look(&plain_room(), corridor_hue, &mut rng)]
        } else {
            looks
        };
        Scene {
            width: w,
            height: h,
            cell_m: grid.cell_m(),
            origin: grid.origin(),
            clearance,
            wall_clearance,
            furniture: if furniture.is_empty() {
                vec![false]
            } else {
                furniture
            },
            region,
            door_frame,
            looks: Arc::new(looks),
            regions: grid.regions().to_vec(),
            door_frame_colour,
            skirting,
            ceiling,
            ceiling_line,
            ceiling_lamp,
            ceiling_m,
        }
    }

    /// Traces a ray from `(ox, oy)` (cells) along `(rdx, rdy)` (cells per unit parameter) to
    /// the first occupied cell; the grid's outside counts as a wall.
    fn cast(&self, clearance: &[u8], ox: f32, oy: f32, rdx: f32, rdy: f32) -> Hit {
        self.cast_from(clearance, ox, oy, rdx, rdy, (0.0, None))
    }

    /// [`Scene::cast`] starting at ray parameter `s0` after the free cell `prev0` (the wall
    /// pass starts where the furniture was hit).
    fn cast_from(
        &self,
        clearance: &[u8],
        ox: f32,
        oy: f32,
        rdx: f32,
        rdy: f32,
        (s0, prev0): (f32, Option<usize>),
    ) -> Hit {
        let (w, h) = (self.width as i64, self.height as i64);
        let step_i: i64 = if rdx < 0.0 { -1 } else { 1 };
        let step_j: i64 = if rdy < 0.0 { -1 } else { 1 };
        let delta_x = if rdx == 0.0 {
            f32::INFINITY
        } else {
            1.0 / rdx.abs()
        };
        let delta_y = if rdy == 0.0 {
            f32::INFINITY
        } else {
            1.0 / rdy.abs()
        };
        let max_component = rdx.abs().max(rdy.abs()).max(1e-6);
        let mut s = s0;
        let mut prev: Option<usize> = prev0;
        let mut x_side = true;
        // (Re)starts the DDA at parameter s.
        let start = |s: f32| {
            let (px, py) = (ox + s * rdx, oy + s * rdy);
            let (i, j) = (px.floor() as i64, py.floor() as i64);
            let side_x = s + if rdx < 0.0 {
                (px - i as f32) * delta_x
            } else {
                (i as f32 + 1.0 - px) * delta_x
            };
            let side_y = s + if rdy < 0.0 {
                (py - j as f32) * delta_y
            } else {
                (j as f32 + 1.0 - py) * delta_y
            };
            (i, j, side_x, side_y)
        };
        let (mut i, mut j, mut side_x, mut side_y) = start(s0);
        // Every step enters a new cell or jumps ahead, and the grid is finite.
        let budget = 4 * (w + h) as usize + 16;
        for _ in 0..budget {
            let inside = i >= 0 && j >= 0 && i < w && j < h;
            let k = (j * w + i) as usize;
            let clear = if inside { clearance[k] } else { 0 };
            if clear == 0 {
                let furniture = inside && self.furniture[self.region[k] as usize];
                let region = if furniture {
                    self.region[k]
                } else {
                    prev.map(|p| self.region[p]).unwrap_or(0)
                };
                let door_frame = inside && self.door_frame[k];
                let along = if x_side { oy + s * rdy } else { ox + s * rdx };
                return Hit {
                    distance_cells: s,
                    x_side,
                    region,
                    door_frame,
                    furniture,
                    last_free: prev,
                    along_m: along * self.cell_m,
                };
            }
            if clear >= 3 {
                // Every cell within clearance-1 (chessboard) is free; allow one cell of slack
                // for where the restart point rounds to. The new cell is free: the loop's top
                // records it as the last free cell.
                s += (clear - 2) as f32 / max_component;
                (i, j, side_x, side_y) = start(s);
                continue;
            }
            // Furniture seen through (the wall pass) does not colour the wall behind it.
            if !self.furniture[self.region[k] as usize] {
                prev = Some(k);
            }
            if side_x < side_y {
                s = side_x;
                side_x += delta_x;
                i += step_i;
                x_side = true;
            } else {
                s = side_y;
                side_y += delta_y;
                j += step_j;
                x_side = false;
            }
        }
        Hit {
            distance_cells: s,
            x_side,
            region: prev.map(|p| self.region[p]).unwrap_or(0),
            door_frame: false,
            furniture: false,
            last_free: prev,
            along_m: 0.0,
        }
    }
}

/// Chessboard distance (in cells, capped at 255) from each cell to the nearest occupied cell
/// or outside the grid; 0 on occupied cells. Two-pass chamfer, exact for this metric.
/// Cells of the regions flagged in `see_through` count as free.
fn chessboard_clearance(grid: &OccupancyGrid, see_through: &[bool]) -> Vec<u8> {
    let (w, h) = (grid.width(), grid.height());
    let mut d: Vec<u16> = grid
        .occupied()
        .iter()
        .zip(grid.region_ids())
        .map(|(&o, &r)| {
            let through = see_through.get(r as usize).copied().unwrap_or(false);
            if o && !through {
                0
            } else {
                u16::MAX
            }
        })
        .collect();
    // Outside the grid is occupied: a free border cell has distance 1.
    let get = |d: &[u16], i: i64, j: i64| -> u16 {
        if i < 0 || j < 0 || i >= w as i64 || j >= h as i64 {
            0
        } else {
            d[j as usize * w + i as usize]
        }
    };
    for j in 0..h as i64 {
        for i in 0..w as i64 {
            let k = j as usize * w + i as usize;
            if d[k] == 0 {
                continue;
            }
            let m = [(-1, 0), (-1, -1), (0, -1), (1, -1)]
                .iter()
                .map(|&(di, dj)| get(&d, i + di, j + dj))
                .min()
                .unwrap_or(0);
            d[k] = d[k].min(m.saturating_add(1));
        }
    }
    for j in (0..h as i64).rev() {
        for i in (0..w as i64).rev() {
            let k = j as usize * w + i as usize;
            if d[k] == 0 {
                continue;
            }
            let m = [(1, 0), (1, 1), (0, 1), (-1, 1)]
                .iter()
                .map(|&(di, dj)| get(&d, i + di, j + dj))
                .min()
                .unwrap_or(0);
            d[k] = d[k].min(m.saturating_add(1));
        }
    }
    d.into_iter().map(|v| v.min(255) as u8).collect()
}

/// A region's colours, drawn from the building's palette stream. Corridors share a hue family
/// (they read as one corridor system); rooms and washrooms each get their own.
fn region_look(region: &Region, corridor_hue: f32, rng: &mut ChaCha8Rng) -> RegionLook {
    let kind = region.kind;
    if kind == RegionKind::Furniture {
        return furniture_look(Piece::from_region_name(&region.name), rng);
    }
    let hue_jitter: f32 = rng.random_range(-20.0..20.0);
    let (hue, sat, val) = match kind {
        RegionKind::Corridor | RegionKind::Door => (
            corridor_hue + hue_jitter,
            rng.random_range(0.05..0.30),
            rng.random_range(0.65..0.90),
        ),
        RegionKind::Washroom => (
            rng.random_range(160.0..240.0),
            rng.random_range(0.05..0.25),
            rng.random_range(0.80..0.97),
        ),
        RegionKind::Room | RegionKind::Open | RegionKind::Area | RegionKind::Furniture => (
            rng.random_range(0.0..360.0),
            rng.random_range(0.15..0.65),
            rng.random_range(0.50..0.90),
        ),
    };
    let wall = hsv(hue, sat, val);
    let floor_hue = rng.random_range(0.0..360.0);
    let floor_sat = rng.random_range(0.1..0.6);
    let floor_val = rng.random_range(0.25..0.65);
    let floor = hsv(floor_hue, floor_sat, floor_val);
    let floor_alt = hsv(floor_hue, floor_sat, (floor_val * 0.8).max(0.1));
    let seam_period_m = [0.4, 0.8, 1.2, 2.0][rng.random_range(0..4)];
    let dado = if rng.random_bool(0.5) {
        Some(hsv(hue + 180.0, sat.max(0.3), val * 0.6))
    } else {
        None
    };
    let seam_shade = if kind == RegionKind::Washroom {
        200
    } else {
        170
    };
    RegionLook {
        wall,
        floor,
        floor_alt,
        seam: scale(wall, seam_shade),
        seam_period_m,
        dado,
        height_m: f32::INFINITY,
        base: None,
        stripes: None,
    }
}

/// A piece of furniture's colours and height, by what it is.
fn furniture_look(piece: Option<Piece>, rng: &mut ChaCha8Rng) -> RegionLook {
    let wood = |rng: &mut ChaCha8Rng| {
        hsv(
            rng.random_range(20.0..40.0),
            rng.random_range(0.35..0.7),
            rng.random_range(0.3..0.75),
        )
    };
    let grey = |rng: &mut ChaCha8Rng| {
        hsv(
            rng.random_range(0.0..360.0),
            rng.random_range(0.0..0.12),
            rng.random_range(0.35..0.85),
        )
    };
    let piece = piece.unwrap_or(Piece::Cabinet);
    let (body, height_m) = match piece {
        Piece::Cabinet => (
            if rng.random_bool(0.5) {
                wood(rng)
            } else {
                grey(rng)
            },
            rng.random_range(1.8..2.1),
        ),
        Piece::Shelf => (wood(rng), rng.random_range(1.8..2.2)),
        Piece::Locker => (
            hsv(
                rng.random_range(0.0..360.0),
                rng.random_range(0.1..0.5),
                rng.random_range(0.4..0.8),
            ),
            rng.random_range(1.8..1.95),
        ),
        Piece::Plant => (
            hsv(
                rng.random_range(80.0..140.0),
                rng.random_range(0.5..0.8),
                rng.random_range(0.3..0.6),
            ),
            rng.random_range(1.4..1.8),
        ),
        Piece::Partition => (
            hsv(
                rng.random_range(180.0..260.0),
                rng.random_range(0.1..0.45),
                rng.random_range(0.35..0.7),
            ),
            rng.random_range(1.5..1.75),
        ),
        Piece::Pillar => (grey(rng), f32::INFINITY),
    };
    let dark = scale(body, 150);
    let (seam_period_m, base, dado, stripes) = match piece {
        // Two doors and a plinth.
        Piece::Cabinet => (0.5, Some((dark, 0.08)), Some(dark), None),
        // Book spines between a wooden top and plinth.
        Piece::Shelf => {
            let books = [0; 4].map(|_| {
                hsv(
                    rng.random_range(0.0..360.0),
                    rng.random_range(0.3..0.8),
                    rng.random_range(0.3..0.8),
                )
            });
            (1.0e3, Some((body, 0.1)), Some(body), Some(books))
        }
        Piece::Locker => (0.3, Some((dark, 0.1)), None, None),
        // Leaves over a pot.
        Piece::Plant => {
            let leaves = [0.7, 0.85, 1.0, 1.15].map(|k: f32| scale(body, (256.0 * k) as u32));
            let pot = hsv(rng.random_range(0.0..40.0), 0.6, 0.45);
            (1.0e3, Some((pot, 0.4)), None, Some(leaves))
        }
        Piece::Partition => (1.0e3, None, Some(dark), None),
        Piece::Pillar => (1.0e3, Some((dark, 0.1)), None, None),
    };
    RegionLook {
        wall: body,
        floor: body,
        floor_alt: body,
        seam: dark,
        seam_period_m,
        dado,
        height_m,
        base,
        stripes,
    }
}

/// Brightness (0..=256) of a surface at `d` metres.
fn shade_at(d_m: f32, fog_per_m: f32) -> u32 {
    (256.0 / (1.0 + fog_per_m * d_m)).clamp(0.0, 256.0) as u32
}

/// The look of a building without regions.
fn plain_room() -> Region {
    Region {
        id: 0,
        kind: RegionKind::Room,
        name: String::new(),
    }
}

/// Scales a colour by `k / 256`.
#[inline]
fn scale(c: [u8; 3], k: u32) -> [u8; 3] {
    [
        ((c[0] as u32 * k) >> 8).min(255) as u8,
        ((c[1] as u32 * k) >> 8).min(255) as u8,
        ((c[2] as u32 * k) >> 8).min(255) as u8,
    ]
}

/// HSV (hue in degrees, any range) to RGB.
fn hsv(hue: f32, sat: f32, val: f32) -> [u8; 3] {
    let h = hue.rem_euclid(360.0) / 60.0;
    let c = val * sat;
    let x = c * (1.0 - ((h % 2.0) - 1.0).abs());
    let (r, g, b) = match h as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = val - c;
    let to_u8 = |v: f32| ((v + m) * 255.0).round().clamp(0.0, 255.0) as u8;
    [to_u8(r), to_u8(g), to_u8(b)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use vmsr_runtime::map::grid::Region;

    fn room(w: usize, h: usize) -> OccupancyGrid {
        let regions = vec![Region {
            id: 0,
            kind: RegionKind::Room,
            name: "room".into(),
        }];
        let mut g = OccupancyGrid::new(w, h, 0.05, (0.0, 0.0), regions);
        for j in 1..h - 1 {
            for i in 1..w - 1 {
                g.set_free(i, j, true);
            }
        }
        g
    }

    #[test]
    fn furniture_is_drawn_at_its_height_with_the_wall_behind_above_it() {
        // A 5 x 4 m room; a cabinet 3 m ahead of the camera, 1 m wide; the camera high and
        // level so that the wall behind shows above the cabinet.
        let empty = room(100, 80);
        let mut furnished = empty.clone();
        furnished.regions_mut().push(Region {
            id: 1,
            kind: RegionKind::Furniture,
            name: "cabinet-0".into(),
        });
        for j in 30..50 {
            for i in 80..90 {
                furnished.set_free(i, j, false);
                furnished.set_region(i, j, 1);
            }
        }
        let camera = CameraModel {
            height_m: 1.6,
            pitch_deg: 0.0,
            hfov_deg: 60.0,
            width: 64,
            height: 48,
        };
        let pose = Pose::new(1.0, 2.0, 0.0);
        let (a, b) = (
            Renderer::from_grid(&empty, 7, camera).unwrap(),
            Renderer::from_grid(&furnished, 7, camera).unwrap(),
        );
        assert_eq!(a.furniture_columns(&pose), 0);
        assert!(b.furniture_columns(&pose) > 10);
        let (wa, wb) = (a.wall_rows(&pose), b.wall_rows(&pose));
        let centre = 32;
        // Same wall top (the back wall shows above the cabinet), lower bottom (it is closer).
        assert_eq!(wa[centre].start, wb[centre].start);
        assert!(
            wb[centre].end > wa[centre].end,
            "{:?} vs {:?}",
            wa[centre],
            wb[centre]
        );
        // The cabinet's colour differs from the wall's at its middle, not above its top.
        let (mut fa, mut fb) = (RgbImage::new(64, 48), RgbImage::new(64, 48));
        a.render(&pose, &mut fa);
        b.render(&pose, &mut fb);
        let mid = 30; // the horizon is row 24, the cabinet's top about row 17

        assert_ne!(
            fa.get_pixel(centre as u32, mid),
            fb.get_pixel(centre as u32, mid)
        );
        let top = wa[centre].start + 1;
        assert_eq!(
            fa.get_pixel(centre as u32, top),
            fb.get_pixel(centre as u32, top)
        );
    }

    #[test]
    fn a_style_changes_the_frame_the_plain_style_changes_nothing() {
        let g = room(100, 80);
        let camera = CameraModel {
            height_m: 1.2,
            pitch_deg: -15.0,
            hfov_deg: 60.0,
            width: 64,
            height: 48,
        };
        let plain = Renderer::from_grid(&g, 3, camera).unwrap();
        let pose = Pose::new(1.5, 2.0, 0.3);
        let frame = |r: &Renderer| {
            let mut f = RgbImage::new(1, 1);
            r.render(&pose, &mut f);
            f.into_raw()
        };
        let base = frame(&plain);
        assert_eq!(frame(&plain.with_style(Style::PLAIN)), base);
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for style in [
            Style::heldout(),
            Style::sample(&mut rng),
            Style::sample(&mut rng),
        ] {
            let styled = plain.with_style(style);
            let a = frame(&styled);
            assert_ne!(a, base, "{style:?}");
            assert_eq!(frame(&styled), a, "the same pose, the same bytes");
            // Re-targeting the camera keeps the look.
            let moved = styled.with_camera(camera).unwrap();
            assert_eq!(moved.style(), &style);
            assert_eq!(frame(&moved), a);
        }
        // Posters hang on the walls: the held-out look with its walls plain differs only
        // where they are.
        let held = Style::heldout();
        let no_posters = Style {
            wall: WallTexture::Plain,
            ..held
        };
        let (with, without) = (
            frame(&plain.with_style(held)),
            frame(&plain.with_style(no_posters)),
        );
        let differ = with
            .chunks(3)
            .zip(without.chunks(3))
            .filter(|(a, b)| a != b)
            .count();
        assert!(differ > 0 && differ < with.len() / 3 / 2, "{differ}");
    }

    #[test]
    fn clearance_is_chessboard_distance() {
        let g = room(9, 9);
        let c = chessboard_clearance(&g, &[]);
        assert_eq!(c[0], 0);
        assert_eq!(c[g.index(1, 1)], 1);
        assert_eq!(c[g.index(4, 4)], 4);
        assert_eq!(c[g.index(2, 4)], 2);
    }

    #[test]
    fn cast_finds_the_wall_ahead_with_and_without_skipping() {
        // 200 cells wide: the ray skips open space; the answer must match plain geometry.
        let g = room(200, 60);
        let scene = Scene::new(&g, 1);
        let hit = scene.cast(&scene.clearance, 10.5, 30.5, 1.0, 0.0);
        assert!((hit.distance_cells - 188.5).abs() < 1e-3, "{hit:?}");
        assert!(hit.x_side);
        let hit = scene.cast(&scene.clearance, 10.5, 30.5, 1.0, 0.25);
        // Hits the top wall (j = 59) at y = 59: s = (59 - 30.5) / 0.25 = 114.
        assert!((hit.distance_cells - 114.0).abs() < 1e-3, "{hit:?}");
        assert!(!hit.x_side);
    }

    #[test]
    fn hsv_primaries() {
        assert_eq!(hsv(0.0, 1.0, 1.0), [255, 0, 0]);
        assert_eq!(hsv(120.0, 1.0, 1.0), [0, 255, 0]);
        assert_eq!(hsv(240.0, 1.0, 0.5), [0, 0, 128]);
    }
}
