//! Loading ROS map_server maps that the tests write: every mode, negate, resampling, the
//! largest component, and bad input refused with the file and the problem named.

use std::path::{Path, PathBuf};
use vmsr_runtime::map::rosmap::{self, MapMode};
use vmsr_sim::RegionKind;

/// A fresh folder for one test's files.
fn folder(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vmsr-sim-rosmap-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn pgm(w: usize, h: usize, pixels: &[u8]) -> Vec<u8> {
    let mut bytes = format!("P5\n# written by a test\n{w} {h}\n255\n").into_bytes();
    bytes.extend_from_slice(pixels);
    bytes
}

/// A `w` x `h` image: `wall` everywhere, a `free` rectangle at columns 3..w-3, rows 3..h-3,
/// and an `unknown` band over the top rows 3..5 of the rectangle.
fn room(w: usize, h: usize, free: u8, wall: u8, unknown: u8) -> Vec<u8> {
    let mut px = vec![wall; w * h];
    for r in 3..h - 3 {
        for c in 3..w - 3 {
            px[r * w + c] = if r < 5 { unknown } else { free };
        }
    }
    px
}

fn write(dir: &Path, yaml: &str, image: &[u8]) -> PathBuf {
    std::fs::write(dir.join("map.pgm"), image).unwrap();
    let path = dir.join("floor.yaml");
    std::fs::write(&path, yaml).unwrap();
    path
}

fn yaml(extra: &str) -> String {
    format!("image: map.pgm\nresolution: 0.05\norigin: [-1.0, 2.0, 0.0]\noccupied_thresh: 0.65\nfree_thresh: 0.196\n{extra}")
}

/// Free at the world point of pixel (column, row-from-top) of a `h`-row image at 5 cm.
fn free_at(b: &vmsr_sim::Building, col: usize, row: usize, h: usize) -> bool {
    let x = -1.0 + (col as f32 + 0.5) * 0.05;
    let y = 2.0 + ((h - 1 - row) as f32 + 0.5) * 0.05;
    let (i, j) = b.grid.cell_of(x, y);
    b.grid.is_free(i, j)
}

fn check_room(b: &vmsr_sim::Building, w: usize, h: usize) {
    // The middle of the free rectangle is free; walls and the unknown band are not.
    for row in 7..h - 6 {
        for col in 6..w - 6 {
            assert!(
                free_at(b, col, row, h),
                "pixel ({col}, {row}) should be free"
            );
        }
    }
    for col in 0..w {
        for row in [0, 1, 2, 3, 4, h - 3, h - 1] {
            assert!(
                !free_at(b, col, row, h),
                "pixel ({col}, {row}) should be an obstacle"
            );
        }
    }
}

#[test]
fn trinary_map_loads_with_origin_and_regions() {
    let dir = folder("trinary");
    let (w, h) = (30, 24);
    let path = write(
        &dir,
        &yaml("negate: 0\n"),
        &pgm(w, h, &room(w, h, 254, 0, 205)),
    );
    let b = rosmap::load(&path).unwrap();
    check_room(&b, w, h);
    assert_eq!(b.name, "floor");
    assert!(b.grid.regions().iter().any(|r| r.kind == RegionKind::Area));
    assert!((b.grid.cell_m() - 0.05).abs() < 1e-9);
}

#[test]
fn negate_flips_the_meaning_of_grey() {
    let dir = folder("negate");
    let (w, h) = (30, 24);
    let px: Vec<u8> = room(w, h, 254, 0, 205).iter().map(|v| 255 - v).collect();
    let path = write(&dir, &yaml("negate: 1\n"), &pgm(w, h, &px));
    check_room(&rosmap::load(&path).unwrap(), w, h);
    // The same pixels without negate: the room is a wall, and the walls (a ring three pixels
    // wide, too thin to keep) are free, so nothing is left.
    let path = write(&dir, &yaml("negate: 0\n"), &pgm(w, h, &px));
    let e = rosmap::load(&path).unwrap_err().to_string();
    assert!(e.contains("no free space"), "{e}");
}

#[test]
fn scale_mode_treats_in_between_grey_as_an_obstacle() {
    let dir = folder("scale");
    let (w, h) = (30, 24);
    let path = write(
        &dir,
        &yaml("mode: scale\n"),
        &pgm(w, h, &room(w, h, 254, 0, 128)),
    );
    check_room(&rosmap::load(&path).unwrap(), w, h);
}

#[test]
fn raw_mode_reads_occupancy_percentages() {
    let dir = folder("raw");
    let (w, h) = (30, 24);
    let path = write(
        &dir,
        &yaml("mode: raw\n"),
        &pgm(w, h, &room(w, h, 0, 100, 255)),
    );
    check_room(&rosmap::load(&path).unwrap(), w, h);
}

#[test]
fn pixel_rules_follow_map_server() {
    let spec = |mode, negate| rosmap::MapSpec {
        image: "m.pgm".into(),
        resolution: 0.05,
        origin: (0.0, 0.0, 0.0),
        negate,
        occupied_thresh: 0.65,
        free_thresh: 0.196,
        mode,
    };
    let t = spec(MapMode::Trinary, false);
    assert!(rosmap::pixel_is_free(&t, 254, 255));
    assert!(rosmap::pixel_is_free(&t, 206, 255)); // occupancy 0.192 < 0.196
    assert!(!rosmap::pixel_is_free(&t, 205, 255)); // unknown
    assert!(!rosmap::pixel_is_free(&t, 0, 255));
    assert!(
        !rosmap::pixel_is_free(&t, 254, 128),
        "transparent pixels are unknown"
    );
    let n = spec(MapMode::Trinary, true);
    assert!(rosmap::pixel_is_free(&n, 1, 255) && !rosmap::pixel_is_free(&n, 254, 255));
    let r = spec(MapMode::Raw, false);
    assert!(rosmap::pixel_is_free(&r, 0, 255) && rosmap::pixel_is_free(&r, 19, 255));
    assert!(!rosmap::pixel_is_free(&r, 20, 255) && !rosmap::pixel_is_free(&r, 100, 255));
    assert!(!rosmap::pixel_is_free(&r, 255, 255));
}

#[test]
fn plain_pgm_and_coarser_resolution_are_resampled() {
    let dir = folder("plain");
    let (w, h) = (15, 12);
    let mut px = vec![0u8; w * h];
    for r in 2..10 {
        for c in 2..13 {
            px[r * w + c] = 254;
        }
    }
    let mut text = format!("P2\n{w} {h}\n255\n");
    for row in px.chunks(w) {
        text += &row
            .iter()
            .map(|v| v.to_string())
            .collect::<Vec<_>>()
            .join(" ");
        text += "\n";
    }
    let yaml = "image: map.pgm\nresolution: 0.1\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";
    let path = write(&dir, yaml, text.as_bytes());
    let b = rosmap::load(&path).unwrap();
    // The free part is 1.1 m x 0.8 m: pixel rows 2..10 from the top are y 0.2 .. 1.0.
    assert!(b.disc_is_free(0.75, 0.6, 0.2));
    let (i, j) = b.grid.cell_of(0.15, 0.6);
    assert!(!b.grid.is_free(i, j), "pixel column 1 is a wall");
    let (i, j) = b.grid.cell_of(0.75, 1.05);
    assert!(!b.grid.is_free(i, j), "pixel row 1 from the top is a wall");
}

#[test]
fn only_the_largest_free_component_is_kept() {
    let dir = folder("components");
    let (w, h) = (40, 20);
    let mut px = vec![0u8; w * h];
    for r in 3..17 {
        for c in 3..20 {
            px[r * w + c] = 254; // big room
        }
        for c in 26..34 {
            if r < 12 {
                px[r * w + c] = 254; // small room, not connected
            }
        }
    }
    let path = write(&dir, &yaml(""), &pgm(w, h, &px));
    let b = rosmap::load(&path).unwrap();
    assert!(free_at(&b, 10, 10, h));
    assert!(!free_at(&b, 30, 8, h), "the smaller room is dropped");
}

fn error_of(dir: &Path, yaml: &str, image: &[u8]) -> String {
    let path = write(dir, yaml, image);
    rosmap::load(&path).unwrap_err().to_string()
}

#[test]
fn bad_yaml_is_refused_with_file_and_key() {
    let dir = folder("bad-yaml");
    let img = pgm(30, 24, &room(30, 24, 254, 0, 205));
    let e = error_of(&dir, "image: map.pgm\norigin: [0, 0, 0]\n", &img);
    assert!(
        e.contains("floor.yaml") && e.contains("`resolution`") && e.contains("missing"),
        "{e}"
    );
    let e = error_of(&dir, &yaml("").replace("0.05", "fast"), &img);
    assert!(e.contains("`resolution`") && e.contains("fast"), "{e}");
    let e = error_of(&dir, &yaml("").replace("[-1.0, 2.0, 0.0]", "[1, 2]"), &img);
    assert!(e.contains("`origin`") && e.contains("3 numbers"), "{e}");
    let e = error_of(&dir, &yaml("mode: fancy\n"), &img);
    assert!(e.contains("`mode`") && e.contains("fancy"), "{e}");
    let e = error_of(&dir, &yaml("negate: 2\n"), &img);
    assert!(e.contains("`negate`"), "{e}");
    let e = error_of(
        &dir,
        &yaml("").replace("free_thresh: 0.196", "free_thresh: 0.9"),
        &img,
    );
    assert!(
        e.contains("`free_thresh`") && e.contains("occupied_thresh"),
        "{e}"
    );
    let e = error_of(&dir, "image: map.pgm\nthis line has no colon\n", &img);
    assert!(
        e.contains("floor.yaml:2") && e.contains("key: value"),
        "{e}"
    );
    let e = error_of(&dir, "image: map.pgm\n  nested: 1\n", &img);
    assert!(e.contains("floor.yaml:2") && e.contains("indented"), "{e}");
    let e = error_of(&dir, &yaml("resolution: 0.1\n"), &img);
    assert!(e.contains("appears twice"), "{e}");
}

#[test]
fn bad_images_are_refused_with_file_and_byte_offset() {
    let dir = folder("bad-image");
    let y = yaml("");
    let mut short = pgm(30, 24, &room(30, 24, 254, 0, 205));
    short.truncate(100);
    let e = error_of(&dir, &y, &short);
    assert!(
        e.contains("map.pgm") && e.contains("byte 100") && e.contains("ends early"),
        "{e}"
    );
    // Header errors are the image crate's PNM decoder's words.
    let e = error_of(&dir, &y, b"P5\n30 x\n255\n");
    assert!(
        e.contains("map.pgm") && e.contains("not a PGM") && e.contains("preamble"),
        "{e}"
    );
    let e = error_of(&dir, &y, b"P5\n30 24\n0\n");
    assert!(e.contains("map.pgm") && e.contains("MAXVAL"), "{e}");
    let e = error_of(&dir, &y, b"GIF89a not a map");
    assert!(e.contains("map.pgm") && e.contains("not a PGM"), "{e}");
    let e = error_of(&dir, &y.replace("map.pgm", "missing.pgm"), b"");
    assert!(
        e.contains("missing.pgm") && e.contains("cannot read"),
        "{e}"
    );
    let e = rosmap::load(&dir.join("absent.yaml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("absent.yaml"), "{e}");
}

#[test]
fn a_map_without_free_space_is_refused() {
    let dir = folder("no-free");
    let e = error_of(&dir, &yaml(""), &pgm(30, 24, &room(30, 24, 205, 0, 205)));
    assert!(
        e.contains("floor.yaml") && e.contains("no free space"),
        "{e}"
    );
}

#[test]
fn laser_rays_through_windows_are_opened_away() {
    let dir = folder("rays");
    let (w, h) = (50, 24);
    let mut px = room(w, h, 254, 0, 205);
    // A one-pixel ray from the room's east side out through the wall into unknown space.
    for c in w - 4..w - 1 {
        px[12 * w + c] = 0;
    }
    for c in 20..w - 1 {
        px[12 * w + c] = 254;
    }
    for r in 3..h - 3 {
        for c in 30..w - 3 {
            if r != 12 {
                px[r * w + c] = 205;
            }
        }
    }
    let path = write(&dir, &yaml(""), &pgm(w, h, &px));
    let b = rosmap::load(&path).unwrap();
    assert!(free_at(&b, 15, 12, h), "the room stays");
    for c in 33..w - 1 {
        assert!(!free_at(&b, c, 12, h), "ray pixel ({c}, 12) should be gone");
    }
}

#[test]
fn comments_quotes_and_hashes_in_names() {
    let dir = folder("names");
    let (w, h) = (30, 24);
    std::fs::write(dir.join("map#2.pgm"), pgm(w, h, &room(w, h, 254, 0, 205))).unwrap();
    let text = "# a comment line\nimage: \"map#2.pgm\" # trailing comment\nresolution: 0.05\norigin: [-1.0, 2.0, 0.0]\nnegate: 0\nmode: 'trinary'\nunknown_key: kept quiet\n";
    let path = dir.join("floor.yaml");
    std::fs::write(&path, text).unwrap();
    check_room(&rosmap::load(&path).unwrap(), w, h);
    let spec =
        rosmap::parse_yaml("image: a#b.pgm\nresolution: 1\norigin: [0,0,0]\n", &path).unwrap();
    assert_eq!(spec.image, PathBuf::from("a#b.pgm"));
}

#[test]
fn an_exported_building_loads_back_as_the_same_floor() {
    let dir = folder("export");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_vmsr"))
        .args(["sim", "export-map", "--building", "val", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let loaded = rosmap::load(&dir.join("val.yaml")).unwrap();
    let built = vmsr_sim::splits::building("val").unwrap();
    let (a, b) = (&loaded.grid, &built.grid);
    assert_eq!((a.width(), a.height()), (b.width(), b.height()));
    assert_eq!(a.origin(), b.origin());
    assert_eq!(a.cell_m(), b.cell_m());
    let cells = || (0..b.height() as i64).flat_map(|j| (0..b.width() as i64).map(move |i| (i, j)));
    let lost = cells()
        .filter(|&(i, j)| !a.is_free(i, j) && b.is_free(i, j))
        .count();
    let gained = cells()
        .filter(|&(i, j)| a.is_free(i, j) && !b.is_free(i, j))
        .count();
    // The loader's opening (it removes the specks and rays of SLAM maps) also takes corners
    // and gaps narrower than its disc (2.6 % of `val`, gaps behind furniture among them);
    // nothing may become free.
    assert_eq!(gained, 0, "{gained} occupied cells came back free");
    assert!(
        lost * 25 < b.free_count(),
        "lost {lost} of {} free cells (over 4 %)",
        b.free_count()
    );
    let _ = std::fs::remove_dir_all(&dir);
}
