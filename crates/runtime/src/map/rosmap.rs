//! Loads a ROS `map_server` map (a YAML file naming a PGM or PNG image) as a [`Building`].
//!
//! Keys read, as map_server does: `image` (relative to the YAML file), `resolution` (m/pixel),
//! `origin` `[x, y, yaw]` (the lower-left pixel; yaw is ignored, as most of ROS does), `negate`,
//! `occupied_thresh`, `free_thresh` and `mode` (`trinary`, `scale` or `raw`). Other keys are
//! ignored. A cell is free only when the map says it is free: unknown and in-between cells are
//! obstacles. The map is resampled conservatively to the simulator's 5 cm cells (a cell is free
//! only if every pixel under it is), slivers too thin for anything to pass (laser rays through
//! windows) are opened away, and only the largest connected free component is kept.
//!
//! A loaded map has no room labels, so regions are derived: free space is cut at narrow passages
//! (doors), each wide part becomes an `Area` region, walls take the region of the space they
//! face, and walls beside the cuts are marked as door frames, so rooms still look different.

use super::building::Building;
use super::error::MapError;
use super::geodesic::clearance;
use super::grid::{OccupancyGrid, Region, RegionKind, CELL_M};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};

/// How pixel values become occupancy (map_server's `mode`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MapMode {
    Trinary,
    Scale,
    Raw,
}

/// The parsed YAML of a map.
#[derive(Clone, Debug, PartialEq)]
pub struct MapSpec {
    pub image: PathBuf,
    pub resolution: f64,
    pub origin: (f64, f64, f64),
    pub negate: bool,
    pub occupied_thresh: f64,
    pub free_thresh: f64,
    pub mode: MapMode,
}

/// Largest grid a map may become, cells per side (a 1 km floor at 5 cm).
pub const MAX_SIDE_CELLS: usize = 20_000;
/// Largest grid a map may become in all: 2^24 cells, a 204.8 m x 204.8 m floor at 5 cm. The
/// loader keeps several per-cell fields (occupancy, regions, clearance, labels), a few hundred
/// megabytes at this size; a larger claim (a small image at a coarse `resolution`) is refused
/// before any of it is allocated.
pub const MAX_CELLS: usize = 1 << 24;
/// Largest map image, pixels per side.
pub const MAX_SIDE_PIXELS: u64 = 100_000;
/// Largest map image in all: 2^27 pixels (an 11585-pixel square; 580 m at 5 cm/pixel).
pub const MAX_PIXELS: u64 = 1 << 27;
/// Farthest map origin from (0, 0), metres: world coordinates are f32, and beyond this their
/// step exceeds a millimetre.
pub const MAX_ORIGIN_M: f64 = 10_000.0;
/// Finest and coarsest resolutions accepted, metres per pixel.
pub const RESOLUTION_RANGE: std::ops::RangeInclusive<f64> = 0.001..=10.0;
/// Free slivers narrower than about twice this are removed (morphological opening), metres.
const OPENING_RADIUS_M: f32 = 0.1;
/// Free space where the clearance is at least this is a room's core; narrower parts (doors,
/// passages under about twice this wide) separate regions, metres.
const CORE_CLEARANCE_M: f32 = 0.5;
/// Cores smaller than this do not get a region of their own, square metres.
const MIN_CORE_AREA_M2: f32 = 1.0;
/// Wall cells within this many cells of a cut between two regions are door frames.
const DOOR_FRAME_CELLS: i64 = 2;

/// Loads a map_server map as a building named after the YAML file's stem. Both files are read
/// size-bounded and as regular files only (a FIFO or a device is refused, not read).
pub fn load(yaml: &Path) -> Result<Building, MapError> {
    let text = crate::input::read_text(yaml, crate::input::TEXT_LIMIT, "a map YAML")?;
    let spec = parse_yaml(&text, yaml)?;
    let image_path = image_path(yaml, &spec);
    let bytes = crate::input::read_bounded(&image_path, crate::input::IMAGE_LIMIT, "a map image")?;
    from_spec(yaml, &spec, &bytes)
}

/// Loads a map from its YAML text and image bytes, as [`load`] does from files; `yaml` names
/// the map (its stem) and the files in messages. Any bytes give a building or an error.
pub fn from_bytes(yaml: &Path, text: &str, image: &[u8]) -> Result<Building, MapError> {
    let spec = parse_yaml(text, yaml)?;
    from_spec(yaml, &spec, image)
}

/// The building of a parsed map and its image bytes. The image's size is read from its header
/// and, with the YAML's resolution, decides the grid's size before anything is decoded: a
/// small file claiming a large floor costs a header read, not its decoded pixels.
fn from_spec(yaml: &Path, spec: &MapSpec, image: &[u8]) -> Result<Building, MapError> {
    let image_path = image_path(yaml, spec);
    let (width, height) = image_dimensions(image, &image_path)?;
    grid_size(spec, width, height, yaml)?;
    from_parts(yaml, spec, &decode_image(image, &image_path)?)
}

/// The image file a map YAML names, relative to the YAML's folder.
pub fn image_path(yaml: &Path, spec: &MapSpec) -> PathBuf {
    if spec.image.is_absolute() {
        spec.image.clone()
    } else {
        yaml.parent().unwrap_or(Path::new(".")).join(&spec.image)
    }
}

/// The building of a parsed map: the grid of [`build_grid`], named after the YAML file.
pub fn from_parts(yaml: &Path, spec: &MapSpec, pixels: &MapPixels) -> Result<Building, MapError> {
    let name = yaml
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "map".into());
    let name = match (name.as_str(), yaml.parent().and_then(|p| p.file_name())) {
        // `map.yaml` says nothing; its folder usually names the place.
        ("map", Some(dir)) => dir.to_string_lossy().into_owned(),
        _ => name,
    };
    let grid = build_grid(spec, pixels, yaml)?;
    let palette_seed = super::name_seed(&name) ^ 0x0000_00A9_5E0F_0A95;
    Ok(Building::new(name, grid, palette_seed))
}

/// Pixel values (0..=255, row 0 at the top) and alpha (255 where the image has none).
#[derive(Clone, Debug)]
pub struct MapPixels {
    pub width: usize,
    pub height: usize,
    pub value: Vec<u8>,
    pub alpha: Vec<u8>,
}

/// A value of a map YAML, as map_server's YAML reader would read it.
#[derive(Clone, Debug)]
enum Value {
    Scalar(String),
    List(Vec<String>),
}

/// One `key: value` line: the key, the value as written (for messages) and the value read.
struct Entry {
    key: String,
    raw: String,
    value: Value,
}

/// Parses the flat `key: value` YAML that map_server reads (comments, quotes and one-line
/// `[a, b, c]` lists). Anything else YAML allows is refused by line, not read as something
/// else: flow mappings, nested or multi-line flow sequences, anchors, aliases, tags, block
/// scalars, unterminated quotes, directives and a second document. One leading `---` and a
/// closing `...` are accepted. `path` is only used in messages.
pub fn parse_yaml(text: &str, path: &Path) -> Result<MapSpec, MapError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut entries: Vec<Entry> = Vec::new();
    let mut started = false; // a `---` or a key was seen
    let mut ended_at: Option<usize> = None; // the line of a `...`
    for (n, raw) in text.lines().enumerate() {
        let line_no = n + 1;
        let line = strip_comment(raw).trim_end();
        let trimmed = line.trim();
        if trimmed.is_empty() {
            continue;
        }
        let yaml_error = |message: String| MapError::MapYaml {
            path: path.to_owned(),
            line: line_no,
            message,
        };
        if let Some(end) = ended_at {
            return Err(yaml_error(format!(
                "`{}` after the end of the document (`...` on line {end}); a map YAML is one document",
                clip(trimmed)
            )));
        }
        if trimmed == "..." {
            ended_at = Some(line_no);
            continue;
        }
        if trimmed == "---" {
            if started {
                return Err(yaml_error(
                    "a second YAML document (`---`); a map YAML is one document".into(),
                ));
            }
            started = true;
            continue;
        }
        if trimmed.starts_with("--- ") || trimmed.starts_with("---\t") {
            return Err(yaml_error(format!(
                "content after the document marker in `{}` (write `---` alone, then one `key: value` per line)",
                clip(trimmed)
            )));
        }
        if line.starts_with([' ', '\t']) {
            return Err(yaml_error(format!(
                "unexpected indented line `{}` (a map YAML is a flat list of `key: value` lines)",
                clip(trimmed)
            )));
        }
        if let Some(what) = unsupported_start(trimmed) {
            return Err(yaml_error(format!(
                "{what} in `{}` is not supported (a map YAML is a flat list of `key: value` lines)",
                clip(trimmed)
            )));
        }
        let Some((key, value)) = trimmed.split_once(':') else {
            return Err(yaml_error(format!(
                "expected `key: value`, found `{}`",
                clip(trimmed)
            )));
        };
        if !(value.is_empty() || value.starts_with([' ', '\t'])) {
            return Err(yaml_error(format!(
                "expected a space after the `:` in `{}` (without one YAML reads the line as a single word, not a key and a value)",
                clip(trimmed)
            )));
        }
        let key = key.trim();
        if key.is_empty() {
            return Err(yaml_error("empty key before `:`".into()));
        }
        let key = if key.starts_with(['"', '\'']) {
            scalar(key).map_err(|m| yaml_error(format!("key: {m}")))?
        } else {
            key.to_string()
        };
        if entries.iter().any(|e| e.key == key) {
            return Err(yaml_error(format!("key `{key}` appears twice")));
        }
        let value_text = value.trim();
        let value = read_value(value_text).map_err(|m| yaml_error(format!("key `{key}`: {m}")))?;
        started = true;
        entries.push(Entry {
            key,
            raw: value_text.to_string(),
            value,
        });
    }
    let get = |key: &str| entries.iter().find(|e| e.key == key);
    let key_error = |key: &'static str, message: String| MapError::MapKey {
        path: path.to_owned(),
        key,
        message,
    };
    let required = |key: &'static str| {
        get(key).ok_or_else(|| key_error(key, "missing (map_server requires it)".into()))
    };
    let number_text = |key: &'static str, v: &str, raw: &str| -> Result<f64, MapError> {
        v.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| key_error(key, format!("expected a number, found `{}`", clip(raw))))
    };
    let text_of = |key: &'static str, e: &Entry| -> Result<String, MapError> {
        match &e.value {
            Value::Scalar(s) => Ok(s.clone()),
            Value::List(_) => Err(key_error(
                key,
                format!("expected a single value, found the list `{}`", clip(&e.raw)),
            )),
        }
    };
    let number = |key: &'static str, e: &Entry| -> Result<f64, MapError> {
        number_text(key, &text_of(key, e)?, &e.raw)
    };

    let image_entry = required("image")?;
    let image = text_of("image", image_entry)?;
    if image.is_empty() {
        return Err(key_error("image", "empty file name".into()));
    }
    let resolution = number("resolution", required("resolution")?)?;
    if !RESOLUTION_RANGE.contains(&resolution) {
        return Err(key_error(
            "resolution",
            format!(
                "expected {} <= metres per pixel <= {}, found {resolution}",
                RESOLUTION_RANGE.start(),
                RESOLUTION_RANGE.end()
            ),
        ));
    }
    let origin_entry = required("origin")?;
    let origin_text = clip(&origin_entry.raw);
    let Value::List(origin) = &origin_entry.value else {
        return Err(key_error(
            "origin",
            format!("expected a list `[x, y, yaw]`, found `{origin_text}`"),
        ));
    };
    if origin.len() != 3 {
        return Err(key_error(
            "origin",
            format!(
                "expected 3 numbers [x, y, yaw], found {} in `{origin_text}`",
                origin.len()
            ),
        ));
    }
    let origin: Vec<f64> = origin
        .iter()
        .map(|v| number_text("origin", v, v))
        .collect::<Result<_, _>>()?;
    if origin[..2].iter().any(|v| v.abs() > MAX_ORIGIN_M) {
        return Err(key_error(
            "origin",
            format!(
                "x and y must be within {MAX_ORIGIN_M} m of 0 (world coordinates are f32), found `{origin_text}`"
            ),
        ));
    }
    let negate = match get("negate").map(|e| text_of("negate", e)).transpose()? {
        None => false,
        Some(v) => match v.as_str() {
            "0" | "false" | "False" => false,
            "1" | "true" | "True" => true,
            other => {
                return Err(key_error(
                    "negate",
                    format!("expected 0 or 1, found `{}`", clip(other)),
                ))
            }
        },
    };
    let threshold = |key: &'static str, default: f64| -> Result<f64, MapError> {
        let v = get(key).map_or(Ok(default), |e| number(key, e))?;
        if (0.0..=1.0).contains(&v) {
            Ok(v)
        } else {
            Err(key_error(
                key,
                format!("expected a fraction in [0, 1], found {v}"),
            ))
        }
    };
    let occupied_thresh = threshold("occupied_thresh", 0.65)?;
    let free_thresh = threshold("free_thresh", 0.196)?;
    if free_thresh >= occupied_thresh {
        return Err(key_error(
            "free_thresh",
            format!("must be below occupied_thresh ({occupied_thresh}), found {free_thresh}"),
        ));
    }
    let mode = match get("mode").map(|e| text_of("mode", e)).transpose()? {
        None => MapMode::Trinary,
        Some(v) => match v.as_str() {
            "trinary" => MapMode::Trinary,
            "scale" => MapMode::Scale,
            "raw" => MapMode::Raw,
            other => {
                return Err(key_error(
                    "mode",
                    format!("expected trinary, scale or raw, found `{}`", clip(other)),
                ))
            }
        },
    };
    Ok(MapSpec {
        image: PathBuf::from(image),
        resolution,
        origin: (origin[0], origin[1], origin[2]),
        negate,
        occupied_thresh,
        free_thresh,
        mode,
    })
}

/// At most 80 characters of `text` for a message, with `…` where it was cut.
fn clip(text: &str) -> std::borrow::Cow<'_, str> {
    match text.char_indices().nth(80) {
        None => text.into(),
        Some((k, _)) => format!("{}…", &text[..k]).into(),
    }
}

/// The YAML construct a line or value starts with, where it is one a map YAML does not use.
fn unsupported_start(text: &str) -> Option<&'static str> {
    let word = |w: &str| {
        text == w || text.starts_with(&format!("{w} ")) || text.starts_with(&format!("{w}\t"))
    };
    Some(match text.chars().next()? {
        '{' => "a flow mapping `{…}`",
        '&' => "an anchor (`&name`)",
        '*' => "an alias (`*name`)",
        '!' => "a tag (`!…`)",
        '%' => "a directive (`%…`)",
        '|' | '>' => "a block scalar (`|` or `>`)",
        '@' | '`' => "a reserved character (`@`, `` ` ``)",
        '-' if word("-") => "a block sequence item (`- …`)",
        '?' if word("?") => "a complex key (`? …`)",
        '[' => "a flow sequence `[…]` as a key",
        _ => return None,
    })
}

/// A value: a one-line `[a, b, c]` list of scalars, or a scalar.
fn read_value(text: &str) -> Result<Value, String> {
    if let Some(rest) = text.strip_prefix('[') {
        let Some(inner) = rest.strip_suffix(']') else {
            return Err(format!(
                "a flow sequence that does not end on its line in `{}` (write the list on one line: `[a, b, c]`)",
                clip(text)
            ));
        };
        if inner.contains(['[', ']', '{', '}']) {
            return Err(format!(
                "a nested list or mapping in `{}` (a map YAML's lists hold plain values)",
                clip(text)
            ));
        }
        if inner.trim().is_empty() {
            return Ok(Value::List(Vec::new()));
        }
        let mut items: Vec<&str> = inner.split(',').map(str::trim).collect();
        // YAML allows one trailing comma.
        if items.len() > 1 && items.last() == Some(&"") {
            items.pop();
        }
        return items
            .into_iter()
            .map(|item| {
                if item.is_empty() {
                    Err(format!("an empty item in `{}`", clip(text)))
                } else {
                    scalar(item)
                }
            })
            .collect::<Result<_, _>>()
            .map(Value::List);
    }
    if let Some(what) = unsupported_start(text) {
        return Err(format!("{what} in `{}` is not supported", clip(text)));
    }
    scalar(text).map(Value::Scalar)
}

/// A scalar: plain, `'single'` (`''` for a quote) or `"double"` quoted (`\"` and `\\`
/// escapes); an unterminated quote, text after the closing quote or another escape is
/// refused.
fn scalar(text: &str) -> Result<String, String> {
    let t = text.trim();
    let Some(q) = t.chars().next().filter(|c| matches!(c, '"' | '\'')) else {
        if let Some(what) = unsupported_start(t) {
            return Err(format!("{what} in `{}` is not supported", clip(t)));
        }
        if t.contains(": ") || t.ends_with(':') {
            return Err(format!(
                "`: ` inside the plain value `{}` (quote the value)",
                clip(t)
            ));
        }
        return Ok(t.to_string());
    };
    let unterminated = || {
        let name = if q == '"' { "double" } else { "single" };
        format!(
            "unterminated {name} quote in `{}` (the value must end with {q} on the same line)",
            clip(t)
        )
    };
    let mut out = String::new();
    let mut chars = t[1..].char_indices().peekable();
    let end = loop {
        let Some((k, c)) = chars.next() else {
            return Err(unterminated());
        };
        match (q, c) {
            ('\'', '\'') if chars.peek().is_some_and(|(_, n)| *n == '\'') => {
                chars.next();
                out.push('\'');
            }
            ('"', '\\') => match chars.next() {
                Some((_, e @ ('"' | '\\'))) => out.push(e),
                Some((_, e)) => {
                    return Err(format!(
                        "the escape `\\{e}` in `{}` is not supported (only `\\\"` and `\\\\`)",
                        clip(t)
                    ))
                }
                None => return Err(unterminated()),
            },
            (q, c) if c == q => break 1 + k + c.len_utf8(),
            (_, c) => out.push(c),
        }
    };
    let rest = t[end..].trim();
    if !rest.is_empty() {
        return Err(format!(
            "`{}` after the closing quote in `{}`",
            clip(rest),
            clip(t)
        ));
    }
    Ok(out)
}

/// The line up to a `#` that starts a comment: at the line start or after white space, and
/// not inside a quoted value (a quote opens a value only where a value starts).
fn strip_comment(line: &str) -> &str {
    let mut quote: Option<char> = None;
    let mut prev: Option<char> = None; // the last character outside white space
    let mut chars = line.char_indices().peekable();
    while let Some((k, ch)) = chars.next() {
        match (quote, ch) {
            (None, '\'' | '"') if matches!(prev, None | Some(':' | '[' | ',')) => quote = Some(ch),
            // `''` inside single quotes is a quote, not the end.
            (Some('\''), '\'') if chars.peek().is_some_and(|(_, n)| *n == '\'') => {
                chars.next();
            }
            (Some('"'), '\\') => {
                chars.next();
            }
            (Some(q), c) if c == q => quote = None,
            // YAML: `#` starts a comment at the line start or after white space only.
            (None, '#') if k == 0 || line[..k].ends_with([' ', '\t']) => return &line[..k],
            _ => {}
        }
        if !ch.is_whitespace() {
            prev = Some(ch);
        }
    }
    line
}

/// Reads a PGM (P5 binary or P2 text, 8 or 16 bit), a PNG or a JPEG, all through the image crate.
pub fn read_image(path: &Path) -> Result<MapPixels, MapError> {
    let bytes = crate::input::read_bounded(path, crate::input::IMAGE_LIMIT, "a map image")?;
    decode_image(&bytes, path)
}

/// The size of a map image from its header alone (PGM, or PNG or JPEG through the image
/// crate), checked against [`MAX_SIDE_PIXELS`] and [`MAX_PIXELS`]; nothing is decoded.
pub fn image_dimensions(bytes: &[u8], path: &Path) -> Result<(usize, usize), MapError> {
    if bytes.starts_with(b"P5") || bytes.starts_with(b"P2") {
        let h = pgm_header(bytes, path)?;
        return Ok((h.width as usize, h.height as usize));
    }
    let (w, h) = image_crate_dimensions(bytes, path)?;
    Ok((w as usize, h as usize))
}

fn not_an_image(path: &Path, e: &dyn std::fmt::Display) -> MapError {
    MapError::MapImage {
        path: path.to_owned(),
        offset: 0,
        message: format!("not a PGM (P5/P2) and not an image the image crate reads: {e}"),
    }
}

fn image_reader<'a>(
    bytes: &'a [u8],
    path: &Path,
) -> Result<image::ImageReader<std::io::Cursor<&'a [u8]>>, MapError> {
    image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| not_an_image(path, &e))
}

/// A PNG's or JPEG's size from its header, checked as [`image_dimensions`] does.
fn image_crate_dimensions(bytes: &[u8], path: &Path) -> Result<(u32, u32), MapError> {
    // The header alone, without the decoder's own limits: the size is refused here, by name.
    let mut header = image_reader(bytes, path)?;
    header.no_limits();
    let (w, h) = header
        .into_dimensions()
        .map_err(|e| not_an_image(path, &e))?;
    check_pixels(u64::from(w), u64::from(h)).map_err(|message| MapError::MapImage {
        path: path.to_owned(),
        offset: 0,
        message,
    })?;
    Ok((w, h))
}

/// Decodes map image bytes: a PGM by [`parse_pgm`], else a PNG or JPEG through the image
/// crate (any bit depth, grey, grey+alpha, palette or colour, scaled to 8 bits; colour channels
/// averaged as map_server does). The size is checked from the header before decoding.
pub fn decode_image(bytes: &[u8], path: &Path) -> Result<MapPixels, MapError> {
    if bytes.starts_with(b"P5") || bytes.starts_with(b"P2") {
        return parse_pgm(bytes, path);
    }
    let not_an_image = |e: &dyn std::fmt::Display| not_an_image(path, e);
    let (w, h) = image_crate_dimensions(bytes, path)?;
    let mut reader = image_reader(bytes, path)?;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(w);
    limits.max_image_height = Some(h);
    // Decoding buffers plus the RGBA copy below; room for a 16-bit RGBA image of MAX_PIXELS.
    limits.max_alloc = Some(8 * MAX_PIXELS);
    reader.limits(limits);
    // A decoder's panic on hostile bytes is a refused image, not a crash.
    let image = crate::nets::model::guarded(|| reader.decode())
        .map_err(|m| not_an_image(&m))?
        .map_err(|e| not_an_image(&e))?;
    let has_alpha = image.color().has_alpha();
    let rgba = image.to_rgba8();
    let (width, height) = (rgba.width() as usize, rgba.height() as usize);
    let mut value = Vec::with_capacity(width * height);
    let mut alpha = Vec::with_capacity(width * height);
    for p in rgba.pixels() {
        // map_server averages the colour channels.
        value.push(((u16::from(p[0]) + u16::from(p[1]) + u16::from(p[2])) / 3) as u8);
        alpha.push(if has_alpha { p[3] } else { 255 });
    }
    Ok(MapPixels {
        width,
        height,
        value,
        alpha,
    })
}

/// A claimed image size within [`MAX_SIDE_PIXELS`] and [`MAX_PIXELS`], and not empty.
fn check_pixels(width: u64, height: u64) -> Result<(), String> {
    if width == 0 || height == 0 {
        return Err(format!(
            "image is {width} x {height} pixels; expected at least 1 x 1"
        ));
    }
    if width > MAX_SIDE_PIXELS || height > MAX_SIDE_PIXELS {
        return Err(format!(
            "image is {width} x {height} pixels; at most {MAX_SIDE_PIXELS} per side"
        ));
    }
    if width * height > MAX_PIXELS {
        return Err(format!(
            "image is {width} x {height} = {} pixels; at most {MAX_PIXELS}",
            width * height
        ));
    }
    Ok(())
}

/// A PGM header as the image crate's PNM decoder reads it, checked: `pos` is where the
/// raster starts.
struct PgmHeader {
    plain: bool,
    width: u32,
    height: u32,
    maxval: u32,
    pos: usize,
}

/// Reads a PGM header (P5 or P2) with the image crate's PNM decoder and checks it: a grey
/// map, the size within [`MAX_SIDE_PIXELS`] and [`MAX_PIXELS`]. Nothing is allocated for the
/// raster.
fn pgm_header(bytes: &[u8], path: &Path) -> Result<PgmHeader, MapError> {
    use image::codecs::pnm::{PnmDecoder, PnmSubtype, SampleEncoding};
    let error = |offset: usize, message: String| MapError::MapImage {
        path: path.to_owned(),
        offset,
        message,
    };
    // The decoder would read `P55` as the magic and a width of 5.
    if !bytes
        .get(2)
        .is_some_and(|b| b.is_ascii_whitespace() || *b == b'#')
    {
        return Err(error(2, "expected white space after the PGM magic".into()));
    }
    let decoder = PnmDecoder::new(std::io::Cursor::new(bytes))
        .map_err(|e| error(0, format!("not a PGM the image crate reads: {e}")))?;
    let (cursor, header) = decoder.into_inner();
    let plain = match header.subtype() {
        PnmSubtype::Graymap(SampleEncoding::Binary) => false,
        PnmSubtype::Graymap(SampleEncoding::Ascii) => true,
        other => {
            return Err(error(
                0,
                format!("a {other:?} image, not a grey map (P5 or P2)"),
            ))
        }
    };
    let (width, height) = (header.width(), header.height());
    check_pixels(u64::from(width), u64::from(height)).map_err(|m| error(3, m))?;
    Ok(PgmHeader {
        plain,
        width,
        height,
        maxval: header.maximal_sample(),
        pos: cursor.position() as usize,
    })
}

/// Decodes a binary (P5) or plain (P2) PGM, 8 or 16 bit, with the image crate's PNM decoder
/// (samples scaled from the maximum grey value to 0..=255). Around it, what that decoder
/// lets through is refused, by byte offset, before anything is allocated: a raster the bytes
/// cannot hold (the decoder's memory limit is then the raster's own size, so a header cannot
/// ask for more than the file fills), bytes after the raster, a sample above the maximum.
pub fn parse_pgm(bytes: &[u8], path: &Path) -> Result<MapPixels, MapError> {
    use image::codecs::pnm::PnmDecoder;
    use image::ImageDecoder;
    let error = |offset: usize, message: String| MapError::MapImage {
        path: path.to_owned(),
        offset,
        message,
    };
    let PgmHeader {
        plain,
        width,
        height,
        maxval,
        pos,
    } = pgm_header(bytes, path)?;
    let n = width as usize * height as usize;
    let depth = if maxval > 255 { 2 } else { 1 };
    let data = &bytes[pos.min(bytes.len())..];
    let above = |k: usize, v: u64, at: usize| {
        error(
            at,
            format!("pixel {k} is {v}, above the maximum grey value {maxval}"),
        )
    };
    if plain {
        // Each sample takes a digit and a separator.
        let room = data.len().div_ceil(2);
        if n > room {
            return Err(error(
                bytes.len(),
                format!(
                    "raster ends early: {width} x {height} pixels need {n} numbers after the header (byte {pos}), the {} bytes left hold at most {room}",
                    data.len()
                ),
            ));
        }
        // The samples, each checked against the maximum, and nothing after them.
        let (mut k, mut offset) = (0, 0);
        for token in data.split(u8::is_ascii_whitespace) {
            let at = pos + offset;
            offset += token.len() + 1;
            if token.is_empty() {
                continue;
            }
            if k >= n {
                return Err(error(
                    at,
                    format!("unexpected data after the {n} pixels of a {width} x {height} image"),
                ));
            }
            let v = std::str::from_utf8(token)
                .ok()
                .and_then(|t| t.parse::<u64>().ok())
                .ok_or_else(|| error(at, format!("pixel {k} of {n} is not a decimal number")))?;
            if v > u64::from(maxval) {
                return Err(above(k, v, at));
            }
            k += 1;
        }
    } else {
        let needed = n * depth;
        if data.len() < needed {
            return Err(error(
                bytes.len(),
                format!(
                    "raster ends early: {width} x {height} pixels at {depth} byte(s) need {needed} bytes after the header (byte {pos}), found {}",
                    data.len()
                ),
            ));
        }
        if data.len() > needed {
            return Err(error(
                pos + needed,
                format!(
                    "{} bytes after the raster of {width} x {height} pixels at {depth} byte(s) (a second image, or a wrong size in the header)",
                    data.len() - needed
                ),
            ));
        }
        let sample = |k: usize| match depth {
            2 => u64::from(u16::from_be_bytes([data[2 * k], data[2 * k + 1]])),
            _ => u64::from(data[k]),
        };
        if let Some(k) = (0..n).find(|&k| sample(k) > u64::from(maxval)) {
            return Err(above(k, sample(k), pos + k * depth));
        }
    }
    let not_decoded =
        |e: &dyn std::fmt::Display| error(pos, format!("cannot decode the raster: {e}"));
    let mut decoder = PnmDecoder::new(std::io::Cursor::new(bytes)).map_err(|e| not_decoded(&e))?;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(width);
    limits.max_image_height = Some(height);
    // The raster as decoded (2 bytes a sample at most), and its 8-bit copy.
    limits.max_alloc = Some(3 * n as u64 + 4096);
    decoder.set_limits(limits).map_err(|e| not_decoded(&e))?;
    // A decoder's panic on hostile bytes is a refused image, not a crash.
    let image = crate::nets::model::guarded(|| image::DynamicImage::from_decoder(decoder))
        .map_err(|m| not_decoded(&m))?
        .map_err(|e| not_decoded(&e))?;
    Ok(MapPixels {
        width: width as usize,
        height: height as usize,
        value: image.into_luma8().into_raw(),
        alpha: vec![255; n],
    })
}

/// True where the map says a pixel is surely free (map_server's rules; see the module doc).
pub fn pixel_is_free(spec: &MapSpec, value: u8, alpha: u8) -> bool {
    let v = if spec.negate { 255 - value } else { value };
    match spec.mode {
        // Raw values are occupancy percentages; above 100 is unknown.
        MapMode::Raw => v <= 100 && f64::from(v) / 100.0 < spec.free_thresh,
        MapMode::Trinary | MapMode::Scale => {
            alpha == 255 && (255.0 - f64::from(v)) / 255.0 < spec.free_thresh
        }
    }
}

/// The grid, cells of [`CELL_M`] per side, that a `pw` x `ph` image at the spec's resolution
/// becomes, refused by [`MAX_SIDE_CELLS`] and [`MAX_CELLS`]: computed in f64 from the claim,
/// before anything is sized by it.
fn grid_size(
    spec: &MapSpec,
    pw: usize,
    ph: usize,
    yaml: &Path,
) -> Result<(usize, usize), MapError> {
    let res = spec.resolution;
    if !RESOLUTION_RANGE.contains(&res) {
        return Err(MapError::MapKey {
            path: yaml.to_owned(),
            key: "resolution",
            message: format!("{res} m/pixel is outside {RESOLUTION_RANGE:?}"),
        });
    }
    let c = f64::from(CELL_M);
    // Sizes in f64 first: a coarse resolution must not size anything before it is checked.
    let wf = ((pw as f64 * res / c) - 1e-6).ceil().max(1.0);
    let hf = ((ph as f64 * res / c) - 1e-6).ceil().max(1.0);
    let too_large = |limit: String| MapError::MapKey {
        path: yaml.to_owned(),
        key: "resolution",
        message: format!(
            "{pw} x {ph} pixels at {res} m/pixel make a {wf} x {hf} grid of 5 cm cells; {limit}"
        ),
    };
    if wf > MAX_SIDE_CELLS as f64 || hf > MAX_SIDE_CELLS as f64 {
        return Err(too_large(format!("at most {MAX_SIDE_CELLS} per side")));
    }
    if wf * hf > MAX_CELLS as f64 {
        return Err(too_large(format!(
            "at most {MAX_CELLS} cells in all (a 204.8 m x 204.8 m floor)"
        )));
    }
    Ok((wf as usize, hf as usize))
}

/// The occupancy grid of a map: classified, resampled to [`CELL_M`], opened, one component,
/// with derived regions.
pub fn build_grid(
    spec: &MapSpec,
    pixels: &MapPixels,
    yaml: &Path,
) -> Result<OccupancyGrid, MapError> {
    let (pw, ph) = (pixels.width, pixels.height);
    // `MapPixels` is public: its fields are checked, not trusted to agree.
    let n = pw.saturating_mul(ph);
    if n == 0 || n > MAX_PIXELS as usize || pixels.value.len() != n || pixels.alpha.len() != n {
        return Err(MapError::MapImage {
            path: yaml.with_file_name(&spec.image),
            offset: 0,
            message: format!(
                "{pw} x {ph} pixels need {n} values and alphas, found {} and {}",
                pixels.value.len(),
                pixels.alpha.len()
            ),
        });
    }
    let (w, h) = grid_size(spec, pw, ph, yaml)?;
    let free_px: Vec<bool> = pixels
        .value
        .iter()
        .zip(&pixels.alpha)
        .map(|(&v, &a)| pixel_is_free(spec, v, a))
        .collect();
    let res = spec.resolution;
    let c = f64::from(CELL_M);
    if !(spec.origin.0.abs() <= MAX_ORIGIN_M && spec.origin.1.abs() <= MAX_ORIGIN_M) {
        return Err(MapError::MapKey {
            path: yaml.to_owned(),
            key: "origin",
            message: format!(
                "({}, {}) is not within {MAX_ORIGIN_M} m of 0",
                spec.origin.0, spec.origin.1
            ),
        });
    }
    let origin = (spec.origin.0 as f32, spec.origin.1 as f32);
    let mut grid = OccupancyGrid::new(w, h, CELL_M, origin, vec![area_region(0)]);
    // Pixel column range under cell column i (rows likewise, counted from the bottom).
    let span = |i: usize, n: usize| -> (usize, usize) {
        let lo = ((i as f64 * c / res) + 1e-6).floor() as usize;
        let hi = ((((i + 1) as f64 * c / res) - 1e-6).ceil() as usize).max(lo + 1);
        (lo.min(n - 1), hi.min(n))
    };
    for j in 0..h {
        let (r0, r1) = span(j, ph);
        for i in 0..w {
            let (c0, c1) = span(i, pw);
            let free = (r0..r1.max(r0 + 1)).all(|rb| {
                let row = ph - 1 - rb;
                (c0..c1.max(c0 + 1)).all(|col| free_px[row * pw + col])
            });
            grid.set_free(i, j, free);
        }
    }
    open_slivers(&mut grid);
    if grid.keep_largest_component() == 0 {
        return Err(MapError::NoFreeSpace {
            source_name: yaml.display().to_string(),
        });
    }
    let mut grid = crop_to_free(&grid);
    derive_regions(&mut grid);
    Ok(grid)
}

/// Cells of wall kept around the free space when cropping.
const CROP_MARGIN_CELLS: usize = 10;

/// The grid cut down to its free space plus a margin (SLAM maps are mostly unknown border),
/// with the origin moved so world coordinates are unchanged.
fn crop_to_free(grid: &OccupancyGrid) -> OccupancyGrid {
    let (w, h) = (grid.width(), grid.height());
    let (mut i0, mut j0, mut i1, mut j1) = (w, h, 0, 0);
    for (k, occupied) in grid.occupied().iter().enumerate() {
        if !occupied {
            let (i, j) = (k % w, k / w);
            (i0, j0, i1, j1) = (i0.min(i), j0.min(j), i1.max(i), j1.max(j));
        }
    }
    let i0 = i0.saturating_sub(CROP_MARGIN_CELLS);
    let j0 = j0.saturating_sub(CROP_MARGIN_CELLS);
    let i1 = (i1 + CROP_MARGIN_CELLS + 1).min(w);
    let j1 = (j1 + CROP_MARGIN_CELLS + 1).min(h);
    let (ox, oy) = grid.origin();
    let c = grid.cell_m();
    let origin = (ox + i0 as f32 * c, oy + j0 as f32 * c);
    let mut out = OccupancyGrid::new(i1 - i0, j1 - j0, c, origin, grid.regions().to_vec());
    for j in j0..j1 {
        for i in i0..i1 {
            out.set_free(i - i0, j - j0, grid.is_free(i as i64, j as i64));
        }
    }
    out
}

fn area_region(id: u16) -> Region {
    Region {
        id,
        kind: RegionKind::Area,
        name: format!("area-{id}"),
    }
}

/// Morphological opening: keeps the free cells covered by some disc of [`OPENING_RADIUS_M`]
/// that lies in free space, which removes single-pixel rays and specks.
fn open_slivers(grid: &mut OccupancyGrid) {
    let (w, h) = (grid.width(), grid.height());
    let room = clearance(grid);
    let centre = |i: i64, j: i64| {
        grid.contains(i, j) && room[j as usize * w + i as usize] > OPENING_RADIUS_M
    };
    let reach = (OPENING_RADIUS_M / grid.cell_m()).ceil() as i64;
    let limit = (OPENING_RADIUS_M / grid.cell_m()).powi(2) + 1e-3;
    let mut keep = vec![false; w * h];
    for j in 0..h as i64 {
        for i in 0..w as i64 {
            keep[j as usize * w + i as usize] = grid.is_free(i, j)
                && (-reach..=reach).any(|dj| {
                    (-reach..=reach)
                        .any(|di| ((di * di + dj * dj) as f32) <= limit && centre(i + di, j + dj))
                });
        }
    }
    for (k, keep) in keep.iter().enumerate() {
        if !keep {
            grid.set_free(k % w, k / w, false);
        }
    }
}

/// Cuts free space at narrow passages into `Area` regions, gives walls the region of the
/// space they face and marks walls beside the cuts as door frames.
fn derive_regions(grid: &mut OccupancyGrid) {
    let (w, h) = (grid.width(), grid.height());
    let room = clearance(grid);
    let min_cells = (MIN_CORE_AREA_M2 / (CELL_M * CELL_M)) as usize;
    // Cores: 4-connected components of wide free space, big enough to count as a place.
    let mut label = vec![u16::MAX; w * h];
    let mut regions = Vec::new();
    let mut stack = Vec::new();
    for start in 0..w * h {
        if label[start] != u16::MAX
            || room[start] < CORE_CLEARANCE_M
            || regions.len() >= usize::from(u16::MAX - 2)
        {
            continue;
        }
        let id = regions.len() as u16;
        let mut members = vec![start];
        label[start] = id;
        stack.push(start);
        while let Some(k) = stack.pop() {
            for n in neighbours4(k, w, h) {
                if label[n] == u16::MAX && room[n] >= CORE_CLEARANCE_M {
                    label[n] = id;
                    members.push(n);
                    stack.push(n);
                }
            }
        }
        if members.len() < min_cells {
            for k in members {
                label[k] = u16::MAX - 1; // too small: not a seed, filled in below
            }
        } else {
            regions.push(area_region(id));
        }
    }
    if regions.is_empty() {
        regions.push(area_region(0));
    }
    // Every other cell takes the label of the nearest seed: free cells through free space first,
    // then walls from the free space they face.
    let mut queue: VecDeque<usize> = VecDeque::new();
    for (k, l) in label.iter_mut().enumerate() {
        if *l == u16::MAX - 1 {
            *l = u16::MAX;
        }
        if *l != u16::MAX {
            queue.push_back(k);
        }
    }
    let occupied = grid.occupied().to_vec();
    for pass_walls in [false, true] {
        if pass_walls {
            queue = (0..w * h).filter(|&k| label[k] != u16::MAX).collect();
        }
        while let Some(k) = queue.pop_front() {
            for n in neighbours4(k, w, h) {
                if label[n] == u16::MAX && (pass_walls || !occupied[n]) {
                    label[n] = label[k];
                    queue.push_back(n);
                }
            }
        }
    }
    let door = regions.len() as u16;
    regions.push(Region {
        id: door,
        kind: RegionKind::Door,
        name: "door frames".into(),
    });
    for (k, l) in label.iter().enumerate() {
        grid.set_region(k % w, k / w, if *l == u16::MAX { 0 } else { *l });
    }
    // Door frames: wall cells near a place where two areas meet in free space.
    for k in 0..w * h {
        if occupied[k] {
            continue;
        }
        let cut = neighbours4(k, w, h).any(|n| !occupied[n] && label[n] != label[k]);
        if !cut {
            continue;
        }
        let (i, j) = ((k % w) as i64, (k / w) as i64);
        for dj in -DOOR_FRAME_CELLS..=DOOR_FRAME_CELLS {
            for di in -DOOR_FRAME_CELLS..=DOOR_FRAME_CELLS {
                let (ii, jj) = (i + di, j + dj);
                if grid.contains(ii, jj) && !grid.is_free(ii, jj) {
                    grid.set_region(ii as usize, jj as usize, door);
                }
            }
        }
    }
    *grid.regions_mut() = regions;
}

fn neighbours4(k: usize, w: usize, h: usize) -> impl Iterator<Item = usize> {
    let (i, j) = (k % w, k / w);
    [
        (i > 0).then(|| k - 1),
        (i + 1 < w).then(|| k + 1),
        (j > 0).then(|| k - w),
        (j + 1 < h).then(|| k + w),
    ]
    .into_iter()
    .flatten()
}
