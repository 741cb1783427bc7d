//! `vmsr sim view` end to end: it writes its pictures for a named building and for a ROS map
//! (`--map`), and refuses a missing map and a map with a building by name.

use std::path::{Path, PathBuf};
use std::process::Command;

fn vmsr() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_vmsr"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vmsr-sim-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A 6 m x 4 m room (5 cm pixels) with a 5-pixel wall around it, as a ROS map in `dir`.
fn write_map(dir: &Path) -> PathBuf {
    let (w, h) = (120usize, 80usize);
    let mut px = vec![0u8; w * h];
    for r in 5..h - 5 {
        for c in 5..w - 5 {
            px[r * w + c] = 254;
        }
    }
    let mut pgm = format!("P5\n{w} {h}\n255\n").into_bytes();
    pgm.extend_from_slice(&px);
    std::fs::write(dir.join("room.pgm"), pgm).unwrap();
    let yaml = dir.join("room.yaml");
    std::fs::write(
        &yaml,
        "image: room.pgm\nresolution: 0.05\norigin: [-1.0, 2.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
    )
    .unwrap();
    yaml
}

fn check_pictures(out: &Path) {
    for name in [
        "first-person.png",
        "first-person-model-size.png",
        "first-person-quarter-turns.png",
        "topdown.png",
    ] {
        let png = image::open(out.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(png.width() > 10, "{name}");
    }
}

#[test]
fn view_writes_pictures_of_a_named_building() {
    let out = scratch("named");
    let result = vmsr()
        .args(["sim", "view", "--building", "val", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&result.stdout);
    assert!(
        result.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&result.stderr)
    );
    assert!(stdout.contains("building `val`"), "{stdout}");
    check_pictures(&out);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn view_takes_a_ros_map() {
    let out = scratch("map");
    let yaml = write_map(&out);
    let pictures = out.join("pictures");
    let result = vmsr()
        .args([
            "sim",
            "view",
            "--x",
            "2.0",
            "--y",
            "4.0",
            "--heading",
            "90",
            "--map",
        ])
        .arg(&yaml)
        .arg("--out")
        .arg(&pictures)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&result.stdout);
    assert!(
        result.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&result.stderr)
    );
    assert!(stdout.contains("x 2.00 m, y 4.00 m"), "{stdout}");
    check_pictures(&pictures);
    // The top-down picture is the map's size (6 m x 4 m), not a named building's.
    let map = image::open(pictures.join("topdown.png")).unwrap();
    assert!(
        map.width() > map.height(),
        "{}x{}",
        map.width(),
        map.height()
    );
    // A place outside the room is refused.
    let result = vmsr()
        .args(["sim", "view", "--x", "-0.9", "--y", "2.1", "--map"])
        .arg(&yaml)
        .arg("--out")
        .arg(&pictures)
        .output()
        .unwrap();
    assert!(!result.status.success());
    assert!(String::from_utf8_lossy(&result.stderr).contains("not a free place"));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn view_refuses_a_missing_map_and_a_map_with_a_building() {
    let out = scratch("bad");
    let missing = out.join("nowhere.yaml");
    let result = vmsr()
        .args(["sim", "view", "--map"])
        .arg(&missing)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!result.status.success());
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(stderr.contains("nowhere.yaml"), "{stderr}");
    let result = vmsr()
        .args(["sim", "view", "--building", "val", "--map"])
        .arg(&missing)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!result.status.success());
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(
        stderr.contains("--map") || stderr.contains("--building"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&out);
}
