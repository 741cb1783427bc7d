//! `vmsr report RUN_DIR`: the picture of a run, drawn from its folder's `run.jsonl` (and
//! `summary.json`, where the run got to write one) into `RUN_DIR/report.png` or `--out FILE`.
//! `vmsr run` draws the same picture the same way at the end of every run, so a folder's
//! `report.png` is what this command re-draws. No simulator is needed: the robot build has it.
//!
//! The picture, top to bottom: a header from the summary; the odometry track, each step's
//! segment in its subroutine's colour (collisions as black squares, the start as a ring);
//! the subroutine timeline (z per step as coloured bars, a tick where a new z was drawn, red
//! marks for collisions and orange ones for the driver's events); α's softmax at each choice,
//! stacked per z and held until the next choice; and the battery, where the robot read one.
//!
//! A log cut short by a run killed mid-line is drawn from its complete lines, with a warning.

use super::output;
use anyhow::{bail, Context};
use image::{Rgb, RgbImage};
use std::path::{Path, PathBuf};
use vmsr_runtime::control::run_log::{self, ReadLog, StepEntry};
use vmsr_runtime::draw::{dot, fill, line, palette};
use vmsr_runtime::input::{self, FileKind};
use vmsr_runtime::pose::Pose;

#[derive(clap::Args)]
pub struct Args {
    /// A run folder written by `vmsr run` (its run.jsonl, and summary.json if there is one).
    pub run_dir: PathBuf,
    /// Write the picture here instead of RUN_DIR/report.png.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// The picture's name in a run folder.
pub const REPORT_PNG: &str = "report.png";

/// Largest run log read: a run of `agent.steps` = 1,000,000 logs about 400 MB.
const LOG_LIMIT: u64 = 1 << 30;

pub fn run(args: Args) -> anyhow::Result<()> {
    let dir = &args.run_dir;
    match std::fs::metadata(dir) {
        Ok(m) if m.is_dir() => {}
        Ok(m) => bail!(
            "{}: is {}, expected a run folder (one that `vmsr run --out` wrote)",
            dir.display(),
            FileKind::of(m.file_type())
        ),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            bail!("{}: no such run folder", dir.display())
        }
        Err(e) => bail!("{}: cannot be read: {e}", dir.display()),
    }
    let log_path = dir.join("run.jsonl");
    let summary_path = dir.join("summary.json");
    let out = args.out.clone().unwrap_or_else(|| dir.join(REPORT_PNG));
    let inputs = output::Inputs::new().file(&log_path).file(&summary_path);
    output::Outputs::new(inputs).file("--out", &out)?;
    let run = read_run(dir)?;
    if run.log.entries.is_empty() {
        bail!(
            "{}: has no complete step: the run ended before its first step was logged",
            log_path.display()
        );
    }
    if let Some(line) = run.log.cut_line {
        eprintln!(
            "warning: {}: line {line} is cut short (the run was stopped while writing it); \
             drawn from the {} complete lines before it",
            log_path.display(),
            run.log.entries.len()
        );
    }
    output::save_png(&out, &draw(&run.log, run.summary.as_ref()))?;
    outln!(
        "{}: {} steps drawn into {}",
        dir.display(),
        run.log.entries.len(),
        out.display()
    )?;
    Ok(())
}

/// What a run folder holds for the picture.
struct Run {
    pub log: ReadLog,
    pub summary: Option<serde_json::Value>,
}

/// Reads `dir/run.jsonl` (which must be there) and `dir/summary.json` (if it is).
fn read_run(dir: &Path) -> anyhow::Result<Run> {
    let log = read_log(dir)?;
    let summary_path = dir.join("summary.json");
    let summary = if std::fs::symlink_metadata(&summary_path).is_ok() {
        let text = input::read_text(&summary_path, input::TEXT_LIMIT, "a run summary")?;
        let value: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a JSON run summary", summary_path.display()))?;
        Some(value)
    } else {
        None
    };
    Ok(Run { log, summary })
}

/// Reads the complete lines of `dir/run.jsonl`, which must be there.
pub(crate) fn read_log(dir: &Path) -> anyhow::Result<ReadLog> {
    let log_path = dir.join("run.jsonl");
    if std::fs::symlink_metadata(&log_path).is_err() {
        bail!(
            "{}: no run.jsonl in it: not a run folder (`vmsr run` writes its steps there)",
            dir.display()
        );
    }
    let text = input::read_text(&log_path, LOG_LIMIT, "a run log")?;
    run_log::parse_complete(&text).map_err(|e| anyhow::anyhow!("{}: {e}", log_path.display()))
}

/// Draws `dir`'s picture into `dir/report.png` (for `vmsr run`, after its log is complete).
/// A run that logged no step has nothing to draw: no picture, `false`.
pub(crate) fn write_for_run(dir: &Path, summary: &serde_json::Value) -> anyhow::Result<bool> {
    let log = read_log(dir)?;
    if log.entries.is_empty() {
        return Ok(false);
    }
    output::save_png(&dir.join(REPORT_PNG), &draw(&log, Some(summary)))?;
    Ok(true)
}

// ---------------------------------------------------------------------------------------
// The picture.

const WIDTH: u32 = 960;
const LEFT: i64 = 16;
const RIGHT: i64 = 16;
const TRACK_H: i64 = 420;
const TIMELINE_H: i64 = 36;
const AFFORDANCE_H: i64 = 120;
const BATTERY_H: i64 = 80;
/// Space for a panel's label above it.
pub(crate) const LABEL_H: i64 = 22;
const GAP: i64 = 14;

const WHITE: Rgb<u8> = Rgb([255, 255, 255]);
pub(crate) const BACKGROUND: Rgb<u8> = Rgb([246, 246, 242]);
pub(crate) const INK: Rgb<u8> = Rgb([30, 30, 36]);
const GRID: Rgb<u8> = Rgb([222, 222, 216]);
const COLLISION: Rgb<u8> = Rgb([200, 30, 30]);
const EVENT: Rgb<u8> = Rgb([240, 140, 0]);

fn z_colour(z: usize) -> Rgb<u8> {
    palette(z)
}

/// A box of the picture, in pixels.
#[derive(Clone, Copy)]
struct Area {
    x: i64,
    y: i64,
    w: i64,
    h: i64,
}

impl Area {
    /// The pixel column of step `i` of `n` (its left edge).
    fn step_x(&self, i: usize, n: usize) -> i64 {
        self.x + (i as i64 * self.w) / n.max(1) as i64
    }

    /// The step drawn in pixel column `px` (0-based within the area) of `n` steps.
    fn step_at(&self, px: i64, n: usize) -> usize {
        ((px as usize) * n / self.w.max(1) as usize).min(n.saturating_sub(1))
    }
}

/// The picture of a run: its log (complete lines) and, where there is one, its summary.
pub(crate) fn draw(log: &ReadLog, summary: Option<&serde_json::Value>) -> RgbImage {
    let entries = &log.entries;
    let n = entries.len();
    let has_battery = entries
        .iter()
        .any(|e| e.battery.and_then(|b| b.percent).is_some());
    let inner = WIDTH as i64 - LEFT - RIGHT;
    let mut y = 8;
    let header = y;
    y += 2 * LABEL_H + 4;
    // Panels one under another, each below its label.
    let mut below = |h: i64| {
        let area = Area {
            x: LEFT,
            y: y + LABEL_H,
            w: inner,
            h,
        };
        y = area.y + area.h + GAP;
        area
    };
    let track = below(TRACK_H);
    let timeline = below(TIMELINE_H);
    let affordance = below(AFFORDANCE_H);
    let battery = has_battery.then(|| below(BATTERY_H));
    let axis = y;
    let height = (axis + LABEL_H + 8) as u32;
    let mut img = RgbImage::from_pixel(WIDTH, height, BACKGROUND);

    let k = subroutine_count(entries);
    draw_header(&mut img, header, log, summary, k);
    draw_track(&mut img, track, entries, start_pose(summary));
    draw_timeline(&mut img, timeline, entries);
    draw_affordance(&mut img, affordance, entries);
    if let Some(area) = battery {
        draw_battery(&mut img, area, entries, min_battery(summary));
    }
    text(&mut img, LEFT, axis + 4, "STEP 1", INK);
    let last = format!("{n}");
    text(
        &mut img,
        LEFT + inner - text_width(&last),
        axis + 4,
        &last,
        INK,
    );
    img
}

/// K: the length of α's softmax where the log has one, else the largest z seen plus one.
fn subroutine_count(entries: &[StepEntry]) -> usize {
    let from_probs = entries
        .iter()
        .filter_map(|e| e.affordance_probs.as_ref().map(Vec::len))
        .max()
        .unwrap_or(0);
    let from_z = entries.iter().map(|e| e.z + 1).max().unwrap_or(0);
    from_probs.max(from_z)
}

fn start_pose(summary: Option<&serde_json::Value>) -> Option<Pose> {
    serde_json::from_value(summary?.get("start")?.clone()).ok()
}

fn min_battery(summary: Option<&serde_json::Value>) -> Option<f64> {
    summary?.get("battery")?.get("min_percent")?.as_f64()
}

/// Two lines: what ran and how it ended (from the summary), then the colour of each z.
fn draw_header(
    img: &mut RgbImage,
    y: i64,
    log: &ReadLog,
    summary: Option<&serde_json::Value>,
    k: usize,
) {
    let n = log.entries.len();
    let mut line = match summary {
        Some(s) => {
            let word = |key: &str| s.get(key).and_then(|v| v.as_str()).map(str::to_owned);
            let number = |key: &str| s.get(key).and_then(|v| v.as_u64());
            let mut parts = vec![format!("RUN {}", word("backend").unwrap_or_default())];
            if let Some(seed) = number("seed") {
                parts.push(format!("SEED {seed}"));
            }
            parts.push(format!("{n} STEPS"));
            if let (Some(c), Some(rate)) = (
                number("forward_collisions"),
                s.get("collision_rate").and_then(|v| v.as_f64()),
            ) {
                parts.push(format!("COLLISIONS {c} ({:.1} %)", rate * 100.0));
            }
            if let Some(ended) = word("ended") {
                parts.push(format!("ENDED {ended}"));
            }
            parts.join("   ")
        }
        None => format!("RUN   {n} STEPS   NO SUMMARY.JSON (THE RUN DID NOT FINISH)"),
    };
    if let Some(cut) = log.cut_line {
        line.push_str(&format!("   LOG CUT AT LINE {cut}"));
    }
    text(img, LEFT, y, &line, INK);
    let mut x = LEFT;
    let y2 = y + LABEL_H;
    for z in 0..k.min(16) {
        fill(img, x, y2 + 1, 12, 12, z_colour(z));
        x += 16;
        let label = format!("Z {z}");
        text(img, x, y2, &label, INK);
        x += text_width(&label) + 14;
    }
    if k > 16 {
        text(img, x, y2, "...", INK);
    }
}

/// A panel's label, in the band above it.
fn label(img: &mut RgbImage, area: Area, words: &str) {
    text(img, area.x, area.y - LABEL_H + 4, words, INK);
}

/// A labelled white panel.
fn panel(img: &mut RgbImage, area: Area, words: &str) {
    label(img, area, words);
    fill(img, area.x, area.y, area.w, area.h, WHITE);
}

/// The odometry track in equal scale, with a light grid and a scale bar.
fn draw_track(img: &mut RgbImage, area: Area, entries: &[StepEntry], start: Option<Pose>) {
    panel(
        img,
        area,
        "TRACK (ODOMETRY OR SIMULATED POSE), COLOURED BY Z",
    );
    let poses: Vec<Pose> = start
        .into_iter()
        .chain(entries.iter().filter_map(|e| e.pose))
        .collect();
    if poses.is_empty() {
        text(img, area.x + 12, area.y + 12, "NO POSE IN THE LOG", INK);
        return;
    }
    let (mut x0, mut x1, mut y0, mut y1) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
    for p in &poses {
        x0 = x0.min(p.x);
        x1 = x1.max(p.x);
        y0 = y0.min(p.y);
        y1 = y1.max(p.y);
    }
    // At least a metre across, so a robot that hardly moved is not blown up to the panel.
    let span = (x1 - x0).max(y1 - y0).max(1.0) * 1.1;
    let pad = 12.0;
    let scale = ((area.w as f32 - 2.0 * pad) / span).min((area.h as f32 - 2.0 * pad) / span);
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let (mx, my) = (
        area.x as f32 + area.w as f32 / 2.0,
        area.y as f32 + area.h as f32 / 2.0,
    );
    let to_px = |p: &Pose| (mx + (p.x - cx) * scale, my - (p.y - cy) * scale);
    // Grid lines a round number of metres apart, about six across the shorter side.
    let step_m = round_metres(span / 6.0);
    let half_w = area.w as f32 / 2.0 / scale;
    let half_h = area.h as f32 / 2.0 / scale;
    let mut gx = ((cx - half_w) / step_m).ceil() * step_m;
    while gx <= cx + half_w {
        let px = (mx + (gx - cx) * scale) as i64;
        fill(img, px, area.y, 1, area.h, GRID);
        gx += step_m;
    }
    let mut gy = ((cy - half_h) / step_m).ceil() * step_m;
    while gy <= cy + half_h {
        let py = (my - (gy - cy) * scale) as i64;
        fill(img, area.x, py, area.w, 1, GRID);
        gy += step_m;
    }
    let bar = (step_m * scale) as i64;
    let (bx, by) = (area.x + 10, area.y + area.h - 12);
    fill(img, bx, by, bar, 3, INK);
    text(
        img,
        bx + bar + 6,
        by - 6,
        &format!("{} M", metres(step_m)),
        INK,
    );

    let clip = |(x, y): (f32, f32)| {
        (
            x.clamp(area.x as f32, (area.x + area.w - 1) as f32),
            y.clamp(area.y as f32, (area.y + area.h - 1) as f32),
        )
    };
    let mut previous = start;
    for e in entries {
        if let (Some(a), Some(b)) = (previous, e.pose) {
            line(img, clip(to_px(&a)), clip(to_px(&b)), 2.5, z_colour(e.z));
        }
        previous = e.pose.or(previous);
    }
    for e in entries.iter().filter(|e| e.outcome.is_collision()) {
        if let Some(p) = e.pose {
            let (x, y) = clip(to_px(&p));
            fill(img, x as i64 - 2, y as i64 - 2, 5, 5, INK);
        }
    }
    if let Some(first) = poses.first() {
        let c = clip(to_px(first));
        dot(img, c, 6.0, INK);
        dot(img, c, 3.5, WHITE);
    }
    if let Some(last) = poses.last() {
        dot(img, clip(to_px(last)), 4.0, INK);
    }
}

/// 1, 2 or 5 times a power of ten, at least `m` metres.
fn round_metres(m: f32) -> f32 {
    let m = m.max(0.01);
    let power = 10f32.powf(m.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|k| k * power)
        .find(|&v| v >= m)
        .unwrap_or(10.0 * power)
}

/// Metres for a label: no trailing zeros (`0.5`, `2`).
fn metres(m: f32) -> String {
    let text = format!("{m:.2}");
    text.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// z per step as coloured bars; ticks above where a new z was drawn, marks below for
/// collisions (red) and the driver's events (orange).
fn draw_timeline(img: &mut RgbImage, area: Area, entries: &[StepEntry]) {
    label(
        img,
        area,
        "SUBROUTINE PER STEP (TICK: NEW Z; RED: COLLISION; ORANGE: DRIVER EVENT)",
    );
    let n = entries.len();
    let bar = Area {
        x: area.x,
        y: area.y + 6,
        w: area.w,
        h: area.h - 16,
    };
    for px in 0..bar.w {
        let e = &entries[bar.step_at(px, n)];
        fill(img, bar.x + px, bar.y, 1, bar.h, z_colour(e.z));
    }
    for (i, e) in entries.iter().enumerate() {
        let x = bar.step_x(i, n);
        if e.new_subroutine {
            fill(img, x, area.y, 1, 6, INK);
        }
        if e.outcome.is_collision() {
            fill(img, x, bar.y + bar.h + 2, 2, 4, COLLISION);
        }
        if !e.events.is_empty() {
            fill(img, x, bar.y + bar.h + 6, 2, 4, EVENT);
        }
    }
}

/// α's softmax at each choice, stacked per z (z 0 at the bottom), held until the next choice.
fn draw_affordance(img: &mut RgbImage, area: Area, entries: &[StepEntry]) {
    panel(
        img,
        area,
        "AFFORDANCE SOFTMAX OVER Z AT EACH CHOICE (HELD UNTIL THE NEXT)",
    );
    let n = entries.len();
    // The probabilities in force at each step: the latest choice's, at or before it.
    let mut held: Vec<Option<&[f32]>> = Vec::with_capacity(n);
    let mut current: Option<&[f32]> = None;
    for e in entries {
        if let Some(p) = &e.affordance_probs {
            current = Some(p.as_slice());
        }
        held.push(current);
    }
    if current.is_none() {
        text(
            img,
            area.x + 12,
            area.y + area.h / 2 - 7,
            "NO AFFORDANCE PROBABILITIES IN THE LOG (Z NOT DRAWN FROM ALPHA)",
            INK,
        );
        return;
    }
    for px in 0..area.w {
        let Some(probs) = held[area.step_at(px, n)] else {
            continue;
        };
        let mut bottom = area.y + area.h;
        let mut sum = 0.0f32;
        for (z, &p) in probs.iter().enumerate() {
            sum += p.clamp(0.0, 1.0);
            let top = area.y + area.h - (sum.min(1.0) * area.h as f32).round() as i64;
            fill(img, area.x + px, top, 1, bottom - top, z_colour(z));
            bottom = top;
        }
    }
    fill(img, area.x, area.y + area.h / 2, area.w, 1, WHITE);
    text(
        img,
        area.x + area.w - text_width("1") - 4,
        area.y + 2,
        "1",
        INK,
    );
    text(
        img,
        area.x + area.w - text_width("0") - 4,
        area.y + area.h - 16,
        "0",
        INK,
    );
}

/// The battery's percentage per step (0 to 100), the run's minimum as a red line.
fn draw_battery(img: &mut RgbImage, area: Area, entries: &[StepEntry], min: Option<f64>) {
    let label = match min {
        Some(m) if m > 0.0 => format!("BATTERY, 0-100 % (RED: THE RUN'S MINIMUM, {m} %)"),
        _ => "BATTERY, 0-100 %".to_string(),
    };
    panel(img, area, &label);
    let n = entries.len();
    let to_y = |p: f32| area.y + area.h - 1 - ((p / 100.0) * (area.h - 1) as f32).round() as i64;
    fill(img, area.x, to_y(50.0), area.w, 1, GRID);
    if let Some(m) = min.filter(|&m| m > 0.0) {
        fill(img, area.x, to_y(m as f32), area.w, 1, COLLISION);
    }
    let mut previous: Option<(f32, f32)> = None;
    for (i, e) in entries.iter().enumerate() {
        let Some(p) = e.battery.and_then(|b| b.percent) else {
            continue;
        };
        let point = (
            (area.step_x(i, n) as f32).min((area.x + area.w - 1) as f32),
            to_y(p.clamp(0.0, 100.0) as f32) as f32,
        );
        if let Some(a) = previous {
            line(img, a, point, 2.0, INK);
        }
        previous = Some(point);
    }
}

// ---------------------------------------------------------------------------------------
// Pixels.

// ---------------------------------------------------------------------------------------
// Text: a 5x7 capital font at twice its size, enough for labels and numbers.

/// Pixels per font pixel.
const FONT_SCALE: i64 = 2;
/// Advance from one character to the next, pixels.
const ADVANCE: i64 = 6 * FONT_SCALE;

fn text_width(s: &str) -> i64 {
    s.chars().count() as i64 * ADVANCE
}

/// Writes `s` with its top-left corner at (x, y); letters are drawn as capitals.
pub(crate) fn text(img: &mut RgbImage, x: i64, y: i64, s: &str, colour: Rgb<u8>) {
    for (k, c) in s.chars().enumerate() {
        let rows = glyph(c.to_ascii_uppercase());
        for (r, bits) in rows.iter().enumerate() {
            for col in 0..5 {
                if bits & (0x10 >> col) != 0 {
                    fill(
                        img,
                        x + k as i64 * ADVANCE + col * FONT_SCALE,
                        y + r as i64 * FONT_SCALE,
                        FONT_SCALE,
                        FONT_SCALE,
                        colour,
                    );
                }
            }
        }
    }
}

/// The 5x7 rows of `c` (bit 4 the leftmost column); `?` for a character the font lacks.
fn glyph(c: char) -> [u8; 7] {
    match c {
        'A' => [14, 17, 17, 31, 17, 17, 17],
        'B' => [30, 17, 17, 30, 17, 17, 30],
        'C' => [14, 17, 16, 16, 16, 17, 14],
        'D' => [30, 17, 17, 17, 17, 17, 30],
        'E' => [31, 16, 16, 30, 16, 16, 31],
        'F' => [31, 16, 16, 30, 16, 16, 16],
        'G' => [14, 17, 16, 23, 17, 17, 15],
        'H' => [17, 17, 17, 31, 17, 17, 17],
        'I' => [14, 4, 4, 4, 4, 4, 14],
        'J' => [7, 2, 2, 2, 2, 18, 12],
        'K' => [17, 18, 20, 24, 20, 18, 17],
        'L' => [16, 16, 16, 16, 16, 16, 31],
        'M' => [17, 27, 21, 21, 17, 17, 17],
        'N' => [17, 17, 25, 21, 19, 17, 17],
        'O' => [14, 17, 17, 17, 17, 17, 14],
        'P' => [30, 17, 17, 30, 16, 16, 16],
        'Q' => [14, 17, 17, 17, 21, 18, 13],
        'R' => [30, 17, 17, 30, 20, 18, 17],
        'S' => [15, 16, 16, 14, 1, 1, 30],
        'T' => [31, 4, 4, 4, 4, 4, 4],
        'U' => [17, 17, 17, 17, 17, 17, 14],
        'V' => [17, 17, 17, 17, 17, 10, 4],
        'W' => [17, 17, 17, 21, 21, 21, 10],
        'X' => [17, 17, 10, 4, 10, 17, 17],
        'Y' => [17, 17, 17, 10, 4, 4, 4],
        'Z' => [31, 1, 2, 4, 8, 16, 31],
        '0' => [14, 17, 19, 21, 25, 17, 14],
        '1' => [4, 12, 4, 4, 4, 4, 14],
        '2' => [14, 17, 1, 2, 4, 8, 31],
        '3' => [31, 2, 4, 2, 1, 17, 14],
        '4' => [2, 6, 10, 18, 31, 2, 2],
        '5' => [31, 16, 30, 1, 1, 17, 14],
        '6' => [6, 8, 16, 30, 17, 17, 14],
        '7' => [31, 1, 2, 4, 8, 8, 8],
        '8' => [14, 17, 17, 14, 17, 17, 14],
        '9' => [14, 17, 17, 15, 1, 2, 12],
        ' ' => [0; 7],
        '.' => [0, 0, 0, 0, 0, 12, 12],
        ',' => [0, 0, 0, 0, 12, 4, 8],
        ':' => [0, 12, 12, 0, 12, 12, 0],
        ';' => [0, 12, 12, 0, 12, 4, 8],
        '-' => [0, 0, 0, 31, 0, 0, 0],
        '_' => [0, 0, 0, 0, 0, 0, 31],
        '+' => [0, 4, 4, 31, 4, 4, 0],
        '=' => [0, 0, 31, 0, 31, 0, 0],
        '/' => [0, 1, 2, 4, 8, 16, 0],
        '%' => [24, 25, 2, 4, 8, 19, 3],
        '(' => [2, 4, 8, 8, 8, 4, 2],
        ')' => [8, 4, 2, 2, 2, 4, 8],
        '\'' => [4, 4, 8, 0, 0, 0, 0],
        _ => [14, 17, 1, 2, 4, 0, 4],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scale_bars_are_round_numbers() {
        assert_eq!(round_metres(0.3), 0.5);
        assert_eq!(round_metres(1.0), 1.0);
        assert_eq!(round_metres(1.2), 2.0);
        assert_eq!(round_metres(7.0), 10.0);
        assert_eq!(metres(0.5), "0.5");
        assert_eq!(metres(2.0), "2");
    }

    #[test]
    fn the_picture_is_the_same_each_time_and_has_a_battery_panel_where_known() {
        let line = |step: u32, battery: bool| {
            let probs = step.is_multiple_of(10).then_some([0.1f32, 0.2, 0.3, 0.4]);
            let mut v = serde_json::json!({
                "step": step, "time_s": step, "z": step / 10, "new_subroutine": probs.is_some(),
                "affordance_probs": probs, "action_probs": [0.25, 0.25, 0.25, 0.25],
                "action": "forward", "outcome": if step == 3 { "bumper" } else { "moved" },
                "pose": {"x": step as f32 * 0.4, "y": 0.0, "heading": 0.0},
            });
            if battery {
                v["battery"] = serde_json::json!({
                    "charge_mah": 2000 - step, "capacity_mah": 2696, "percent": 70.0
                });
            }
            v.to_string() + "\n"
        };
        let log = |battery: bool| {
            let text: String = (0..20).map(|s| line(s, battery)).collect();
            run_log::parse_complete(&text).unwrap()
        };
        let a = draw(&log(false), None);
        assert_eq!(a.as_raw(), draw(&log(false), None).as_raw());
        assert_eq!(a.width(), WIDTH);
        let b = draw(&log(true), None);
        assert_eq!(
            i64::from(b.height() - a.height()),
            BATTERY_H + LABEL_H + GAP
        );
        // Each subroutine's colour is in the timeline.
        let row = (8 + 2 * LABEL_H + 4 + LABEL_H + TRACK_H + GAP + LABEL_H + 12) as u32;
        assert_eq!(*a.get_pixel(LEFT as u32 + 1, row), z_colour(0));
        assert_eq!(*a.get_pixel(WIDTH - RIGHT as u32 - 2, row), z_colour(1));
    }
}
