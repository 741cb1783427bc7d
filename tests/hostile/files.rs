//! Files the runtime reads (configs, ROS maps, map images, camera images, ONNX models) made
//! hostile: sizes that claim more than is there, FIFOs and devices, header fields we must
//! honour or refuse, floats out of range, keys another backend reads, and models that pass a
//! single call but fail in the control loop. Principles 1, 2, 3, 4, 7, 11 and 12.

use crate::harness::{repo, vmsr, Scratch};
use prost::Message;
use std::path::{Path, PathBuf};
use tract_onnx::pb;
use vmsr_runtime::map::rosmap;

// ---------------------------------------------------------------------------------------
// Makers

fn fixture_dir() -> PathBuf {
    repo().join("tests/fixtures/tiny")
}

fn fixture(name: &str) -> Vec<u8> {
    std::fs::read(fixture_dir().join(name)).unwrap()
}

/// The fixture `name` with `edit` applied to its proto.
fn edited(name: &str, edit: impl FnOnce(&mut pb::ModelProto)) -> Vec<u8> {
    let mut proto = pb::ModelProto::decode(&fixture(name)[..]).unwrap();
    edit(&mut proto);
    proto.encode_to_vec()
}

fn set_meta(proto: &mut pb::ModelProto, key: &str, value: &str) {
    let entry = proto
        .metadata_props
        .iter_mut()
        .find(|p| p.key == key)
        .unwrap_or_else(|| panic!("fixture lacks {key}"));
    entry.value = value.to_string();
}

/// A model folder in `s` with the tiny fixtures, `name` replaced by `bytes`.
fn model_dir(s: &Scratch, name: &str, bytes: &[u8]) -> String {
    for f in ["inverse.onnx", "affordance.onnx", "subroutine.onnx"] {
        s.write(&format!("models/{f}"), fixture(f));
    }
    s.write(&format!("models/{name}"), bytes);
    s.path("models").display().to_string()
}

fn check_models(s: &Scratch, dir: &str) -> crate::harness::Outcome {
    vmsr(&s.0, &["check-models", dir, "--runs", "1"])
}

/// A binary PGM.
fn pgm(w: usize, h: usize, maxval: u32, raster: &[u8]) -> Vec<u8> {
    let mut bytes = format!("P5\n{w} {h}\n{maxval}\n").into_bytes();
    bytes.extend_from_slice(raster);
    bytes
}

/// A `w` x `h` 8-bit room: walls around a free rectangle.
fn room(w: usize, h: usize) -> Vec<u8> {
    let mut px = vec![0u8; w * h];
    for r in 3..h - 3 {
        for c in 3..w - 3 {
            px[r * w + c] = 254;
        }
    }
    px
}

const YAML: &str = "image: map.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n";

/// A map folder: `floor.yaml` (text) naming `map.pgm` (bytes); returns the YAML's path.
fn map(s: &Scratch, yaml: &str, image: &[u8]) -> String {
    s.write("map.pgm", image);
    s.write("floor.yaml", yaml).display().to_string()
}

/// `vmsr sim view` on a map: loading it is the first thing it does.
fn view_map(s: &Scratch, yaml: &str) -> crate::harness::Outcome {
    let config = repo().join("firmware_config/sim.toml");
    vmsr(
        &s.0,
        &[
            "sim",
            "view",
            "--map",
            yaml,
            "--out",
            s.path("view.png").to_str().unwrap(),
            "--config",
            config.to_str().unwrap(),
        ],
    )
}

fn mkfifo(path: &Path) {
    let c = std::ffi::CString::new(path.to_str().unwrap()).unwrap();
    // SAFETY: mkfifo on a NUL-terminated path we own.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
}

const GOOD_CONFIG: &str = "backend = \"sim\"\n[robot]\nradius_m = 0.18\nstep_m = 0.4\nturn_deg = 30\n[camera]\nheight_m = 1.2\npitch_deg = -15\nhfov_deg = 60\nwidth = 80\nheight = 60\n";

/// A PNG of raw scanlines (each already prefixed with its filter byte 0), stored uncompressed,
/// with `extra` chunks (PLTE, tRNS) before the data: every header field chosen by the caller.
fn png(
    w: u32,
    h: u32,
    depth: u8,
    colour: u8,
    scanlines: &[u8],
    extra: &[(&[u8; 4], Vec<u8>)],
) -> Vec<u8> {
    fn crc32(bytes: &[u8]) -> u32 {
        let mut crc = !0u32;
        for &b in bytes {
            crc ^= u32::from(b);
            for _ in 0..8 {
                crc = if crc & 1 != 0 {
                    (crc >> 1) ^ 0xEDB8_8320
                } else {
                    crc >> 1
                };
            }
        }
        !crc
    }
    fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
        out.extend_from_slice(&(data.len() as u32).to_be_bytes());
        let mut body = kind.to_vec();
        body.extend_from_slice(data);
        out.extend_from_slice(&body);
        out.extend_from_slice(&crc32(&body).to_be_bytes());
    }
    let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut ihdr = Vec::new();
    ihdr.extend_from_slice(&w.to_be_bytes());
    ihdr.extend_from_slice(&h.to_be_bytes());
    ihdr.extend_from_slice(&[depth, colour, 0, 0, 0]);
    chunk(&mut out, b"IHDR", &ihdr);
    for (kind, data) in extra {
        chunk(&mut out, kind, data);
    }
    // zlib, one stored block.
    let mut z = vec![0x78, 0x01, 0x01];
    let n = scanlines.len() as u16;
    z.extend_from_slice(&n.to_le_bytes());
    z.extend_from_slice(&(!n).to_le_bytes());
    z.extend_from_slice(scanlines);
    let (mut a, mut b) = (1u32, 0u32);
    for &x in scanlines {
        a = (a + u32::from(x)) % 65521;
        b = (b + a) % 65521;
    }
    z.extend_from_slice(&((b << 16) | a).to_be_bytes());
    chunk(&mut out, b"IDAT", &z);
    chunk(&mut out, b"IEND", &[]);
    out
}

// ---------------------------------------------------------------------------------------
// Principle 1: no allocation sized by a claim; no unbounded read.

#[test]
fn a_pgm_claiming_ten_gigapixels_on_21_bytes_is_refused_at_once() {
    let s = Scratch::new("files-pgm-claim");
    let yaml = map(&s, YAML, b"P5\n100000 100000\n255\n");
    let o = view_map(&s, &yaml);
    o.refused(&["map.pgm", "100000 x 100000"]);
    assert!(o.elapsed.as_secs() < 10, "{:?}", o.elapsed);
    // Within the per-side limit, far beyond the bytes present: both formats. At 1 cm a
    // pixel the grid (2000 x 2000 cells) is within bounds, so the raster is what is refused.
    let fine = YAML.replace("0.05", "0.01");
    let yaml = map(&s, &fine, b"P5\n10000 10000\n255\n\0\0\0");
    view_map(&s, &yaml).refused(&["map.pgm", "ends early"]);
    let yaml = map(&s, &fine, b"P2\n10000 10000\n255\n0 0 0\n");
    view_map(&s, &yaml).refused(&["map.pgm", "ends early"]);
}

#[test]
fn a_small_map_at_a_coarse_resolution_is_refused_by_its_cell_count() {
    let s = Scratch::new("files-coarse");
    let yaml = map(
        &s,
        &YAML.replace("0.05", "10"),
        &pgm(100, 100, 255, &room(100, 100)),
    );
    let o = view_map(&s, &yaml);
    o.refused(&["floor.yaml", "resolution", "cells"]);
    assert!(o.elapsed.as_secs() < 10, "{:?}", o.elapsed);
}

#[test]
fn fifos_and_devices_are_refused_not_read() {
    let s = Scratch::new("files-fifo");
    let fifo = s.path("pipe");
    mkfifo(&fifo);
    let fifo = fifo.to_str().unwrap();
    // A config, a map YAML, a map image, a model: each a FIFO, then /dev/zero.
    for path in [fifo, "/dev/zero"] {
        let kind = if path == fifo {
            "FIFO"
        } else {
            "character device"
        };
        vmsr(&s.0, &["run", "--config", path]).refused(&[path, kind]);
        view_map(&s, path).refused(&[path, kind]);
        let yaml = map(&s, &YAML.replace("map.pgm", path), b"");
        view_map(&s, &yaml).refused(&[path, kind]);
    }
    let dir = model_dir(&s, "affordance.onnx", b"");
    std::fs::remove_file(s.path("models/affordance.onnx")).unwrap();
    mkfifo(&s.path("models/affordance.onnx"));
    check_models(&s, &dir).refused(&["affordance.onnx", "FIFO"]);
    std::fs::remove_file(s.path("models/affordance.onnx")).unwrap();
    std::os::unix::fs::symlink("/dev/zero", s.path("models/affordance.onnx")).unwrap();
    check_models(&s, &dir).refused(&["affordance.onnx", "character device"]);
    // A directory where a file should be.
    vmsr(&s.0, &["run", "--config", s.0.to_str().unwrap()]).refused(&["a directory"]);
}

#[test]
fn model_sizes_from_metadata_are_bounded_before_any_tensor() {
    let s = Scratch::new("files-model-sizes");
    // The 100000 x 100000 image of the issue, and a hidden size of 1e10.
    for (file, key, value) in [
        ("affordance.onnx", "vmsr.image_height", "100000"),
        (
            "affordance.onnx",
            "vmsr.image_width",
            "18446744073709551615",
        ),
        ("affordance.onnx", "vmsr.num_subroutines", "1000000"),
        ("affordance.onnx", "vmsr.subroutine_length", "4294967296"),
        ("subroutine.onnx", "vmsr.hidden_size", "10000000000"),
        ("subroutine.onnx", "vmsr.num_subroutines", "100000"),
    ] {
        let bytes = edited(file, |p| set_meta(p, key, value));
        let dir = model_dir(&s, file, &bytes);
        check_models(&s, &dir).refused(&[file, key, value]);
    }
    // Within the contract's bound, above the runtime's 512: refused as such, still before
    // any tensor is made from it (the graph itself says 32).
    let bytes = edited("subroutine.onnx", |p| {
        set_meta(p, "vmsr.hidden_size", "60000")
    });
    let dir = model_dir(&s, "subroutine.onnx", &bytes);
    check_models(&s, &dir).refused(&["subroutine.onnx", "hidden size 60000", "512"]);
}

#[test]
fn a_tensor_claiming_more_elements_than_the_file_holds_is_refused() {
    let s = Scratch::new("files-tensor-dims");
    let bytes = edited("affordance.onnx", |p| {
        let t = &mut p.graph.as_mut().unwrap().initializer[0];
        t.dims = vec![1 << 20, 1 << 20, 1 << 10];
        t.raw_data.clear();
        t.float_data.clear();
    });
    let dir = model_dir(&s, "affordance.onnx", &bytes);
    check_models(&s, &dir).refused(&["affordance.onnx", "more than the file holds"]);
    let bytes = edited("affordance.onnx", |p| {
        p.graph.as_mut().unwrap().initializer[0].dims = vec![-3, 4];
    });
    let dir = model_dir(&s, "affordance.onnx", &bytes);
    check_models(&s, &dir).refused(&["affordance.onnx", "negative dimension"]);
}

#[test]
fn a_graph_whose_constant_shapes_ask_for_40_gb_is_refused() {
    // ConstantOfShape, Expand and Range from constants: tract makes these tensors while typing
    // the graph, before any shape can be checked.
    let s = Scratch::new("files-const-shape");
    let int64 = |name: &str, values: &[i64]| pb::TensorProto {
        name: name.into(),
        dims: vec![values.len() as i64],
        data_type: 7,
        raw_data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        ..Default::default()
    };
    let node = |op: &str, input: &[&str], output: &str| pb::NodeProto {
        op_type: op.into(),
        name: output.into(),
        input: input.iter().map(|s| s.to_string()).collect(),
        output: vec![output.into()],
        ..Default::default()
    };
    for op in ["ConstantOfShape", "Expand", "Range"] {
        let bytes = edited("affordance.onnx", |p| {
            let g = p.graph.as_mut().unwrap();
            g.initializer.push(int64("huge_shape", &[100_000, 100_000]));
            g.initializer.push(int64("one", &[1]));
            g.initializer.push(int64("zero", &[0]));
            g.initializer.push(pb::TensorProto {
                name: "limit".into(),
                data_type: 7,
                raw_data: 10_000_000_000i64.to_le_bytes().to_vec(),
                ..Default::default()
            });
            g.initializer.push(pb::TensorProto {
                name: "start".into(),
                data_type: 7,
                raw_data: 0i64.to_le_bytes().to_vec(),
                ..Default::default()
            });
            g.initializer.push(pb::TensorProto {
                name: "step".into(),
                data_type: 7,
                raw_data: 1i64.to_le_bytes().to_vec(),
                ..Default::default()
            });
            g.node.push(match op {
                "ConstantOfShape" => node(op, &["huge_shape"], "big"),
                "Expand" => node(op, &["one", "huge_shape"], "big"),
                _ => node(op, &["start", "limit", "step"], "big"),
            });
        });
        let dir = model_dir(&s, "affordance.onnx", &bytes);
        // tract's failed allocation is a panic, caught and reported as a refused model.
        check_models(&s, &dir).refused(&["affordance.onnx", "failed to allocate"]);
    }
}

#[test]
fn command_line_counts_are_bounded() {
    let s = Scratch::new("files-counts");
    let models = fixture_dir();
    let models = models.to_str().unwrap();
    vmsr(&s.0, &["check-models", models, "--runs", "4294967295"]).refused(&["--runs"]);
    vmsr(&s.0, &["check-models", models, "--runs", "0"]).refused(&["--runs"]);
    for (flag, value) in [
        ("--ticks", "18446744073709551615"),
        ("--ticks", "0"),
        ("--warmup", "18446744073709551615"),
        ("--width", "100000"),
        ("--height", "4294967295"),
    ] {
        vmsr(&s.0, &["bench", "tick", "--models", models, flag, value]).refused(&[flag]);
    }
}

// ---------------------------------------------------------------------------------------
// Principle 2: no panic on any input; external data refused.

#[test]
fn external_data_references_are_refused() {
    let s = Scratch::new("files-external");
    s.write("weights.bin", vec![0u8; 1 << 16]);
    let bytes = edited("affordance.onnx", |p| {
        let t = &mut p.graph.as_mut().unwrap().initializer[0];
        t.raw_data.clear();
        t.float_data.clear();
        t.data_location = Some(1);
        t.external_data = vec![pb::StringStringEntryProto {
            key: "location".into(),
            value: "../weights.bin".into(),
        }];
    });
    let dir = model_dir(&s, "affordance.onnx", &bytes);
    check_models(&s, &dir).refused(&["affordance.onnx", "external data", "../weights.bin"]);
}

#[test]
fn hostile_attributes_in_a_real_graph_never_crash() {
    // Every node attribute of π set, in turn, to values a hostile file may hold: each load is
    // an error or a model that runs, never a panic or an abort (tract's panics are caught at
    // the loading boundary and reported as a refused model).
    let s = Scratch::new("files-attrs");
    let proto = pb::ModelProto::decode(&fixture("subroutine.onnx")[..]).unwrap();
    let graph = proto.graph.as_ref().unwrap();
    let mut cases = 0;
    for (n, node) in graph.node.iter().enumerate() {
        for (a, attr) in node.attribute.iter().enumerate() {
            if attr.ints.is_empty() && attr.i == 0 {
                continue;
            }
            for value in [-1i64, 0, 1 << 40] {
                let mut p = proto.clone();
                let at = &mut p.graph.as_mut().unwrap().node[n].attribute[a];
                at.i = if at.i != 0 { value } else { 0 };
                at.ints.iter_mut().for_each(|v| *v = value);
                let dir = model_dir(&s, "subroutine.onnx", &p.encode_to_vec());
                check_models(&s, &dir).no_crash();
                cases += 1;
            }
            if cases >= 36 {
                return;
            }
        }
    }
    assert!(cases > 0, "the fixture has no integer attributes");
}

#[test]
fn truncated_and_garbage_models_never_crash() {
    let s = Scratch::new("files-garbage");
    let good = fixture("subroutine.onnx");
    for len in [1, 2, 7, 100, good.len() / 3, good.len() - 1] {
        let dir = model_dir(&s, "subroutine.onnx", &good[..len]);
        check_models(&s, &dir).refused(&["subroutine.onnx"]);
    }
    let mut flipped = good.clone();
    for k in (0..flipped.len()).step_by(997) {
        flipped[k] ^= 0x5A;
    }
    let dir = model_dir(&s, "subroutine.onnx", &flipped);
    check_models(&s, &dir).no_crash();
}

#[test]
fn a_camera_folder_image_claiming_a_huge_size_is_a_refused_frame() {
    use vmsr_runtime::hal::Camera;
    let s = Scratch::new("files-camera-folder");
    s.write("rec/0001.png", png(1 << 30, 1 << 30, 8, 0, &[0, 0], &[]));
    s.write("rec/0002.png", b"\x89PNG\r\n\x1a\n truncated");
    let mut cam = vmsr_runtime::camera::FolderSource::open(&s.path("rec"), false, 80, 60).unwrap();
    let mut frame = image::RgbImage::new(80, 60);
    let e = cam.capture(&mut frame).unwrap_err().to_string();
    assert!(e.contains("0001.png") && e.contains("per side"), "{e}");
    let e = cam.capture(&mut frame).unwrap_err().to_string();
    assert!(e.contains("0002.png"), "{e}");
}

// ---------------------------------------------------------------------------------------
// Principle 3: every header field honoured or refused.

#[test]
fn pgm_headers_are_honoured_or_refused() {
    let p = Path::new("m.pgm");
    // 16-bit big-endian samples, scaled from the maximum.
    let px = rosmap::parse_pgm(&pgm(3, 1, 65535, &[0xFF, 0xFF, 0x80, 0x00, 0, 0]), p).unwrap();
    assert_eq!(px.value, vec![255, 128, 0]);
    let px = rosmap::parse_pgm(&pgm(3, 1, 1000, &[0x03, 0xE8, 0x01, 0xF4, 0, 0]), p).unwrap();
    assert_eq!(px.value, vec![255, 128, 0]);
    // An 8-bit maximum other than 255, and the plain format.
    let px = rosmap::parse_pgm(&pgm(2, 1, 100, &[100, 50]), p).unwrap();
    assert_eq!(px.value, vec![255, 128]);
    let px = rosmap::parse_pgm(b"P2\n# c\n2 1\n15\n15 0\n", p).unwrap();
    assert_eq!(px.value, vec![255, 0]);
    let refused = |bytes: &[u8], what: &str| {
        let e = rosmap::parse_pgm(bytes, p).unwrap_err().to_string();
        assert!(e.contains("m.pgm") && e.contains(what), "{what}: {e}");
    };
    refused(
        &pgm(2, 1, 100, &[101, 0]),
        "above the maximum grey value 100",
    );
    refused(&pgm(1, 1, 1000, &[0x03, 0xE9]), "above the maximum");
    refused(&pgm(2, 1, 255, &[1, 2, 3]), "1 bytes after the raster");
    refused(&pgm(2, 1, 65535, &[1, 2, 3]), "ends early");
    refused(b"P2\n2 1\n255\n1 2 3\n", "unexpected data after");
    refused(b"P2\n2 1\n255\n1 256\n", "above the maximum");
    refused(&pgm(2, 1, 65536, &[0; 4]), "MAXVAL exceeds 65535: 65536");
    refused(b"P55 1 1 255\n\0", "white space after the PGM magic");
}

#[test]
fn png_depths_alpha_and_palettes_are_read_as_they_say() {
    let p = Path::new("m.png");
    // 16-bit grey: 0xFFFF, 0x8080, 0.
    let grey16 = png(3, 1, 16, 0, &[0, 0xFF, 0xFF, 0x80, 0x80, 0, 0], &[]);
    let px = rosmap::decode_image(&grey16, p).unwrap();
    assert_eq!(
        (px.value.clone(), px.alpha.clone()),
        (vec![255, 128, 0], vec![255; 3])
    );
    // Grey + alpha, 8-bit: the alpha is kept (a transparent pixel is not free).
    let la = png(2, 1, 8, 4, &[0, 254, 255, 254, 0], &[]);
    let px = rosmap::decode_image(&la, p).unwrap();
    assert_eq!(
        (px.value.clone(), px.alpha.clone()),
        (vec![254, 254], vec![255, 0])
    );
    // A palette of three colours with a tRNS entry making the second transparent.
    let palette = vec![0, 0, 0, 254, 254, 254, 30, 60, 90];
    let pal = png(
        3,
        1,
        8,
        3,
        &[0, 0, 1, 2],
        &[(b"PLTE", palette), (b"tRNS", vec![255, 0])],
    );
    let px = rosmap::decode_image(&pal, p).unwrap();
    assert_eq!(px.value, vec![0, 254, 60]);
    assert_eq!(px.alpha, vec![255, 0, 255]);
    // A PNG header claiming far more than any floor: refused before decoding.
    let huge = png(1 << 30, 1 << 30, 8, 0, &[0, 0], &[]);
    let e = rosmap::decode_image(&huge, p).unwrap_err().to_string();
    assert!(e.contains("m.png") && e.contains("per side"), "{e}");
}

#[test]
fn onnx_versions_outside_what_tract_runs_are_refused() {
    let s = Scratch::new("files-opset");
    let bytes = edited("affordance.onnx", |p| p.opset_import[0].version = 99);
    let dir = model_dir(&s, "affordance.onnx", &bytes);
    check_models(&s, &dir).refused(&["affordance.onnx", "opset_import", "99"]);
    let bytes = edited("affordance.onnx", |p| p.opset_import.clear());
    let dir = model_dir(&s, "affordance.onnx", &bytes);
    check_models(&s, &dir).refused(&["affordance.onnx", "opset_import"]);
    let bytes = edited("affordance.onnx", |p| p.ir_version = 42);
    let dir = model_dir(&s, "affordance.onnx", &bytes);
    check_models(&s, &dir).refused(&["affordance.onnx", "ir_version", "42"]);
    let bytes = edited("affordance.onnx", |p| {
        let dup = p
            .metadata_props
            .iter()
            .find(|e| e.key == "vmsr.num_subroutines")
            .unwrap()
            .clone();
        p.metadata_props.push(pb::StringStringEntryProto {
            value: "5".into(),
            ..dup
        });
    });
    let dir = model_dir(&s, "affordance.onnx", &bytes);
    check_models(&s, &dir).refused(&["affordance.onnx", "vmsr.num_subroutines", "twice"]);
}

// ---------------------------------------------------------------------------------------
// Principle 4: floats from files finite and in range.

#[test]
fn map_and_config_floats_out_of_range_are_refused_by_key() {
    let s = Scratch::new("files-floats");
    let image = pgm(30, 24, 255, &room(30, 24));
    for (from, to, key) in [
        ("[0.0, 0.0, 0.0]", "[1e30, 0.0, 0.0]", "origin"),
        ("[0.0, 0.0, 0.0]", "[0.0, nan, 0.0]", "origin"),
        ("[0.0, 0.0, 0.0]", "[0.0, 0.0, inf]", "origin"),
        ("resolution: 0.05", "resolution: 1e-300", "resolution"),
        ("resolution: 0.05", "resolution: nan", "resolution"),
        (
            "resolution: 0.05",
            "resolution: 0.05\nfree_thresh: nan",
            "free_thresh",
        ),
        (
            "resolution: 0.05",
            "resolution: 0.05\noccupied_thresh: 1e400",
            "occupied_thresh",
        ),
    ] {
        let yaml = map(&s, &YAML.replace(from, to), &image);
        view_map(&s, &yaml).refused(&["floor.yaml", key]);
    }
    for (from, to, key) in [
        ("radius_m = 0.18", "radius_m = nan", "robot.radius_m"),
        ("height_m = 1.2", "height_m = 1e39", "camera.height_m"),
        ("pitch_deg = -15", "pitch_deg = -inf", "camera.pitch_deg"),
        ("turn_deg = 30", "turn_deg = 30\nnoise = nan", "robot.noise"),
    ] {
        let config = s.write("c.toml", GOOD_CONFIG.replace(from, to));
        vmsr(&s.0, &["run", "--config", config.to_str().unwrap()]).refused(&["c.toml", key]);
    }
    for (key, value) in [
        ("vmsr.pixel_std", "1e-30,0.25,0.25"),
        ("vmsr.pixel_mean", "1e39,0.5,0.5"),
        ("vmsr.pixel_mean", "nan,0.5,0.5"),
    ] {
        let bytes = edited("affordance.onnx", |p| set_meta(p, key, value));
        let dir = model_dir(&s, "affordance.onnx", &bytes);
        check_models(&s, &dir).refused(&["affordance.onnx", key]);
    }
}

// ---------------------------------------------------------------------------------------
// Principle 7: what check-models accepts, the control loop runs.

/// Renames the node output that was π's `h_next`, so an edit can give `h_next` anew.
fn detach_h_next(g: &mut pb::GraphProto) {
    for node in &mut g.node {
        for o in node.output.iter_mut().filter(|o| *o == "h_next") {
            *o = "h_next_unused".into();
        }
    }
}

/// π whose `h_next` is `h` passed through (no recurrence): a model the loop can run, though
/// its output holds the input's tensor and the old graph may leave inputs unused.
fn pi_passing_h_through() -> Vec<u8> {
    edited("subroutine.onnx", |p| {
        let g = p.graph.as_mut().unwrap();
        detach_h_next(g);
        g.node.push(pb::NodeProto {
            op_type: "Identity".into(),
            name: "pass".into(),
            input: vec!["h".into()],
            output: vec!["h_next".into()],
            ..Default::default()
        });
    })
}

/// π whose `h_next` is `h * 1e30 + 1e30`: finite on the first call (h = 0), infinite as soon
/// as its own state comes back.
fn pi_that_fails_when_h_is_fed_back() -> Vec<u8> {
    edited("subroutine.onnx", |p| {
        let g = p.graph.as_mut().unwrap();
        detach_h_next(g);
        g.initializer.push(pb::TensorProto {
            name: "big".into(),
            data_type: 1,
            raw_data: 1e30f32.to_le_bytes().to_vec(),
            ..Default::default()
        });
        let node = |op: &str, input: [&str; 2], output: &str| pb::NodeProto {
            op_type: op.into(),
            name: output.into(),
            input: input.iter().map(|s| s.to_string()).collect(),
            output: vec![output.into()],
            ..Default::default()
        };
        g.node.push(node("Mul", ["h", "big"], "h_scaled"));
        g.node.push(node("Add", ["h_scaled", "big"], "h_next"));
    })
}

/// π whose `h_next` gains `log(1 - z[3])`: finite for z = 0 (the only z the old check ran),
/// infinite when the loop switches to z = 3.
fn pi_that_fails_for_the_last_z() -> Vec<u8> {
    edited("subroutine.onnx", |p| {
        let g = p.graph.as_mut().unwrap();
        for node in &mut g.node {
            for o in node.output.iter_mut().filter(|o| *o == "h_next") {
                *o = "h_next_orig".into();
            }
        }
        let floats = |name: &str, dims: Vec<i64>, values: &[f32]| pb::TensorProto {
            name: name.into(),
            dims,
            data_type: 1,
            raw_data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
            ..Default::default()
        };
        g.initializer
            .push(floats("pick3", vec![4, 1], &[0.0, 0.0, 0.0, 1.0]));
        g.initializer.push(floats("one_f", vec![], &[1.0]));
        let node = |op: &str, input: &[&str], output: &str| pb::NodeProto {
            op_type: op.into(),
            name: output.into(),
            input: input.iter().map(|s| s.to_string()).collect(),
            output: vec![output.into()],
            ..Default::default()
        };
        g.node.push(node("MatMul", &["z", "pick3"], "z3"));
        g.node.push(node("Sub", &["one_f", "z3"], "not3"));
        g.node.push(node("Log", &["not3"], "log3"));
        g.node.push(node("Add", &["h_next_orig", "log3"], "h_next"));
    })
}

#[test]
fn a_model_that_fails_only_for_another_z_is_refused_by_check_models() {
    let s = Scratch::new("files-z-switch");
    let bytes = pi_that_fails_for_the_last_z();
    let path = s.write("alone/subroutine.onnx", &bytes);
    let mut pi = vmsr_runtime::nets::Subroutine::load(&path, 1, 512).unwrap();
    pi.obs_mut().unwrap().fill(0.1);
    pi.set_z_and_prev_action(0, vmsr_runtime::Action::Stay)
        .unwrap();
    pi.run().unwrap();
    pi.set_z_and_prev_action(3, vmsr_runtime::Action::Stay)
        .unwrap();
    assert!(pi.run().is_err(), "the model must fail for z = 3");
    let dir = model_dir(&s, "subroutine.onnx", &bytes);
    check_models(&s, &dir).refused(&["subroutine.onnx", "non-finite", "control loop"]);
}

#[test]
fn a_model_that_fails_once_its_state_is_fed_back_is_refused_by_check_models() {
    let s = Scratch::new("files-feedback");
    let bytes = pi_that_fails_when_h_is_fed_back();
    // One call, as the old check did, succeeds.
    let path = s.write("alone/subroutine.onnx", &bytes);
    let mut pi = vmsr_runtime::nets::Subroutine::load(&path, 1, 512).unwrap();
    pi.obs_mut().unwrap().fill(0.1);
    pi.run().unwrap();
    let dir = model_dir(&s, "subroutine.onnx", &bytes);
    check_models(&s, &dir).refused(&["subroutine.onnx", "non-finite", "h fed back"]);
    // A π that passes h through, or ignores an input, runs in the loop as it loads.
    let dir = model_dir(&s, "subroutine.onnx", &pi_passing_h_through());
    check_models(&s, &dir).succeeded();
    // The untouched fixtures pass, rehearsal included.
    let o = check_models(&s, fixture_dir().to_str().unwrap());
    o.succeeded();
    assert!(o.stdout.contains("h fed back"), "{}", o.stdout);
}

// ---------------------------------------------------------------------------------------
// Principle 11: errors that say what happened.

#[test]
fn an_empty_model_says_it_is_empty() {
    let s = Scratch::new("files-empty-model");
    let dir = model_dir(&s, "inverse.onnx", b"");
    let o = check_models(&s, &dir);
    o.refused(&["inverse.onnx", "is empty"]);
    assert!(!o.stderr.contains("vmsr.role"), "{}", o.stderr);
}

#[test]
fn missing_and_oversized_files_are_named_and_each_cause_said_once() {
    let s = Scratch::new("files-missing");
    let absent = s.path("absent.toml");
    vmsr(&s.0, &["run", "--config", absent.to_str().unwrap()])
        .refused(&["absent.toml", "No such file"])
        .says_each_cause_once();
    let yaml = map(&s, &YAML.replace("map.pgm", "gone.pgm"), b"");
    view_map(&s, &yaml)
        .refused(&["gone.pgm", "No such file"])
        .says_each_cause_once();
    let dir = model_dir(&s, "affordance.onnx", b"");
    std::fs::remove_file(s.path("models/affordance.onnx")).unwrap();
    check_models(&s, &dir)
        .refused(&["affordance.onnx", "No such file"])
        .says_each_cause_once();
    // A map YAML of 5 MB: over the limit for text, refused before it is read.
    let big = format!("{YAML}# {}\n", "x".repeat(5 << 20));
    let yaml = map(&s, &big, &pgm(30, 24, 255, &room(30, 24)));
    view_map(&s, &yaml).refused(&["floor.yaml", "limit"]);
}

#[test]
fn a_byte_order_mark_is_not_part_of_a_yaml_or_a_config() {
    let s = Scratch::new("files-bom");
    let yaml = map(
        &s,
        &format!("\u{feff}{YAML}"),
        &pgm(30, 24, 255, &room(30, 24)),
    );
    rosmap::load(Path::new(&yaml)).unwrap();
    let text = format!("\u{feff}{YAML}");
    rosmap::from_bytes(
        Path::new("floor.yaml"),
        &text,
        &pgm(30, 24, 255, &room(30, 24)),
    )
    .unwrap();
    let config = s.write("c.toml", format!("\u{feff}{GOOD_CONFIG}"));
    vmsr_runtime::config::Config::load(&config).unwrap();
}

// ---------------------------------------------------------------------------------------
// Principle 12: keys another backend reads are refused, not ignored.

#[test]
fn robot_only_keys_in_a_simulator_config_are_refused() {
    let s = Scratch::new("files-robot-keys");
    for (extra, key) in [
        (
            "source = { kind = \"command\", program = \"cat\" }\n",
            "camera.source",
        ),
        ("[create2]\nport = \"/dev/ttyUSB0\"\n", "create2"),
    ] {
        let config = s.write("c.toml", format!("{GOOD_CONFIG}{extra}"));
        vmsr(&s.0, &["run", "--config", config.to_str().unwrap()]).refused(&["c.toml", key]);
    }
    let robot = GOOD_CONFIG.replace("backend = \"sim\"", "backend = \"create2\"")
        + "source = { kind = \"stdin\" }\n[create2]\nport = \"/dev/ttyUSB0\"\ntime_scale = 4.0\n";
    let config = s.write("c.toml", robot);
    vmsr(&s.0, &["run", "--config", config.to_str().unwrap()]).refused(&[
        "c.toml",
        "create2.time_scale",
        "emulator",
    ]);
}

// ---------------------------------------------------------------------------------------
// Issue 17, second review: maps sized from their headers, YAML read as map_server reads it,
// configs that say what is wrong, model folders that are not folders.

#[test]
fn a_map_grid_is_sized_from_the_image_header_before_decoding() {
    // 11000 x 11000 pixels (within the 2^27-pixel image bound) at 5 cm is a 121-million-cell
    // grid: refused from the headers, before a pixel is decoded. The rasters here are not even
    // valid: a decoder that ran first would report them instead.
    let s = Scratch::new("files-grid-header");
    let png_header = png(11_000, 11_000, 8, 0, &[0, 0], &[]);
    for image in [png_header.clone(), b"P5\n11000 11000\n255\n\0\0\0".to_vec()] {
        let yaml = map(&s, YAML, &image);
        let o = view_map(&s, &yaml);
        o.refused(&["floor.yaml", "resolution", "11000 x 11000", "cells"]);
        assert!(!o.stderr.contains("ends early"), "{}", o.stderr);
        assert!(!o.stderr.contains("not a PGM"), "{}", o.stderr);
        assert!(o.elapsed.as_secs() < 10, "{:?}", o.elapsed);
    }
    // The same from bytes (the fuzz target's entry point).
    let e = rosmap::from_bytes(Path::new("floor.yaml"), YAML, &png_header)
        .unwrap_err()
        .to_string();
    assert!(e.contains("resolution") && e.contains("cells"), "{e}");
    // The header alone gives the size, for both formats.
    let p = Path::new("m.png");
    assert_eq!(
        rosmap::image_dimensions(&png_header, p).unwrap(),
        (11_000, 11_000)
    );
    assert_eq!(
        rosmap::image_dimensions(b"P5\n# c\n7 5\n255\n", p).unwrap(),
        (7, 5)
    );
}

#[test]
fn yaml_that_is_not_flat_key_value_is_refused_by_line() {
    let s = Scratch::new("files-yaml-forms");
    let image = pgm(30, 24, 255, &room(30, 24));
    let rest = "resolution: 0.05\norigin: [0.0, 0.0, 0.0]\n";
    for (text, names) in [
        (
            "{image: map.pgm, resolution: 0.05, origin: [0.0, 0.0, 0.0]}\n".to_string(),
            &["floor.yaml:1", "flow mapping"][..],
        ),
        (
            format!("&a image: map.pgm\n{rest}"),
            &["floor.yaml:1", "anchor"],
        ),
        (
            format!("image: \"map.pgm\n{rest}"),
            &["floor.yaml:1", "unterminated double quote"],
        ),
        (
            format!("image: 'map.pgm\n{rest}"),
            &["floor.yaml:1", "unterminated single quote"],
        ),
        (
            "image: map.pgm\nresolution: *res\norigin: [0.0, 0.0, 0.0]\n".to_string(),
            &["floor.yaml:2", "alias"],
        ),
        (
            format!("image: !!str map.pgm\n{rest}"),
            &["floor.yaml:1", "tag"],
        ),
        (
            format!("image: &img map.pgm\n{rest}"),
            &["floor.yaml:1", "anchor"],
        ),
        (
            "image: map.pgm\nresolution: 0.05\norigin: [0.0, 0.0,\n  0.0]\n".to_string(),
            &["floor.yaml:3", "flow sequence"],
        ),
        (
            "image: map.pgm\nresolution: 0.05\norigin: [[0.0, 0.0], 0.0]\n".to_string(),
            &["floor.yaml:3", "nested"],
        ),
        (
            format!("image: |\n  map.pgm\n{rest}"),
            &["floor.yaml:1", "block scalar"],
        ),
        (
            format!("{YAML}---\nimage: other.pgm\n"),
            &["floor.yaml:4", "second YAML document"],
        ),
        (
            format!("{YAML}...\nnegate: 1\n"),
            &["floor.yaml:5", "after the end of the document"],
        ),
        (
            format!("--- {{image: map.pgm}}\n{rest}"),
            &["floor.yaml:1", "document marker"],
        ),
        (
            format!("%YAML 1.2\n---\nimage: map.pgm\n{rest}"),
            &["floor.yaml:1", "directive"],
        ),
        (
            format!("- image: map.pgm\n{rest}"),
            &["floor.yaml:1", "block sequence"],
        ),
        (
            format!("image:map.pgm\n{rest}"),
            &["floor.yaml:1", "space after the `:`"],
        ),
        (
            format!("image: \"map.pgm\" extra\n{rest}"),
            &["floor.yaml:1", "after the closing quote"],
        ),
    ] {
        let yaml = map(&s, &text, &image);
        let o = view_map(&s, &yaml);
        o.refused(names);
        assert!(!o.stderr.contains("missing"), "{text:?}: {}", o.stderr);
    }
    // What map_server's files do hold still loads: a leading `---`, a closing `...`, quoted
    // keys and values (with their escapes), a trailing comma in a list, comments.
    let p = Path::new("floor.yaml");
    for text in [
        format!("---\n{YAML}...\n"),
        "\"image\": 'map.pgm'\nresolution: \"0.05\"\norigin: [0.0, 0.0, 0.0, ] # c\n".to_string(),
    ] {
        rosmap::from_bytes(p, &text, &image).unwrap_or_else(|e| panic!("{text:?}: {e}"));
    }
    let spec = rosmap::parse_yaml(
        "image: \"a \\\"b\\\" #1.pgm\" # c\nresolution: 1\norigin: [0,0,0]\n",
        p,
    )
    .unwrap();
    assert_eq!(spec.image, PathBuf::from("a \"b\" #1.pgm"));
    let spec =
        rosmap::parse_yaml("image: 'it''s.pgm'\nresolution: 1\norigin: [0,0,0]\n", p).unwrap();
    assert_eq!(spec.image, PathBuf::from("it's.pgm"));
}

#[test]
fn a_config_naming_both_a_building_and_a_map_is_refused() {
    let s = Scratch::new("files-building-and-map");
    let yaml = map(&s, YAML, &pgm(30, 24, 255, &room(30, 24)));
    let both = format!("{GOOD_CONFIG}[sim]\nbuilding = \"test\"\nmap = {yaml:?}\n");
    let config = s.write("c.toml", both);
    vmsr(&s.0, &["run", "--config", config.to_str().unwrap()]).refused(&[
        "c.toml",
        "sim.building",
        "sim.map",
    ]);
    // Either alone is a config (a `[sim]` with only `map` needs no building).
    let only_map = format!("{GOOD_CONFIG}[sim]\nmap = {yaml:?}\n");
    let c = vmsr_runtime::config::Config::parse(&only_map, Path::new("c.toml")).unwrap();
    assert_eq!(c.sim.map.as_deref(), Some(Path::new(&yaml)));
    let only_building = format!("{GOOD_CONFIG}[sim]\nbuilding = \"val\"\n");
    let c = vmsr_runtime::config::Config::parse(&only_building, Path::new("c.toml")).unwrap();
    assert_eq!(c.sim.building, "val");
}

#[test]
fn a_parse_error_on_a_megabyte_line_gives_a_short_message() {
    let s = Scratch::new("files-long-line");
    let long = format!("{GOOD_CONFIG}unknown_key = \"{}\"\n", "a".repeat(4_000_000));
    let config = s.write("c.toml", long);
    let o = vmsr(&s.0, &["run", "--config", config.to_str().unwrap()]);
    o.refused(&["c.toml", "unknown_key", "…"]);
    assert!(
        o.stderr.len() < 4_000,
        "{} bytes of message",
        o.stderr.len()
    );
    // A broken line, too.
    let broken = format!("{GOOD_CONFIG}x = [{}\n", "1, ".repeat(1_000_000));
    let config = s.write("c.toml", broken);
    let o = vmsr(&s.0, &["run", "--config", config.to_str().unwrap()]);
    o.refused(&["c.toml"]);
    assert!(
        o.stderr.len() < 4_000,
        "{} bytes of message",
        o.stderr.len()
    );
}

#[test]
fn a_config_float_beyond_f32_is_reported_as_written() {
    let s = Scratch::new("files-f32-overflow");
    for (from, to, key, written) in [
        (
            "height_m = 1.2",
            "height_m = 1e39",
            "camera.height_m",
            "1e39",
        ),
        (
            "radius_m = 0.18",
            "radius_m = -3.5e40",
            "robot.radius_m",
            "-3.5e40",
        ),
    ] {
        let config = s.write("c.toml", GOOD_CONFIG.replace(from, to));
        let o = vmsr(&s.0, &["run", "--config", config.to_str().unwrap()]);
        o.refused(&["c.toml", key, written, "f32"]);
        assert!(!o.stderr.contains("= inf"), "{}", o.stderr);
    }
    // A value written as infinity is shown as written.
    let config = s.write(
        "c.toml",
        GOOD_CONFIG.replace("height_m = 1.2", "height_m = inf"),
    );
    vmsr(&s.0, &["run", "--config", config.to_str().unwrap()]).refused(&[
        "c.toml",
        "camera.height_m",
        "inf",
    ]);
}

#[test]
fn a_fixed_z_beyond_the_models_names_the_key() {
    let s = Scratch::new("files-fixed-z");
    let models = fixture_dir();
    let agent = format!(
        "[agent]\nmodels = {:?}\nz = {{ fixed = 99 }}\naction = \"sample\"\nsteps = 4\nseed = 0\n",
        models.display().to_string()
    );
    let config = s.write("c.toml", format!("{GOOD_CONFIG}{agent}"));
    vmsr(&s.0, &["run", "--config", config.to_str().unwrap()]).refused(&[
        "agent.z",
        "fixed z = 99",
        "K = 4",
    ]);
}

#[test]
fn a_model_folder_that_is_a_file_or_a_device_says_what_it_is() {
    let s = Scratch::new("files-model-folder");
    let file = repo().join("models/affordance.onnx");
    let file = if file.exists() {
        file
    } else {
        fixture_dir().join("affordance.onnx")
    };
    let f = file.to_str().unwrap();
    let o = check_models(&s, f);
    o.refused(&[f, "a regular file", "not a folder"]);
    assert!(!o.stderr.contains("does not exist"), "{}", o.stderr);
    let o = check_models(&s, "/dev/null");
    o.refused(&["/dev/null", "a character device", "not a folder"]);
    assert!(!o.stderr.contains("does not exist"), "{}", o.stderr);
    let absent = s.path("absent");
    check_models(&s, absent.to_str().unwrap()).refused(&["absent", "does not exist"]);
}

#[test]
fn a_baud_rate_the_stream_does_not_fit_is_refused() {
    let s = Scratch::new("files-baud");
    let shipped = std::fs::read_to_string(repo().join("firmware_config/create2.toml")).unwrap();
    let text = shipped.replace("baud = 115200", "baud = 19200");
    assert_ne!(text, shipped);
    let config = s.write("c.toml", text);
    vmsr(&s.0, &["run", "--config", config.to_str().unwrap()]).refused(&[
        "c.toml",
        "create2.baud",
        "115200",
    ]);
}
