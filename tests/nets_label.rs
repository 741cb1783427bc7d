//! `vmsr label` on the three input kinds (an .npy video, an image folder, a walks dataset):
//! output shapes, batching that matches ψ run one pair at a time, and clear errors.

use npyz::WriterBuilder;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};
use std::process::Command;
use vmsr_runtime::control::Preprocessor;
use vmsr_runtime::nets::Inverse;

const FIXTURES: &str = "tests/fixtures/tiny";

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vmsr-label-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn frames(n: usize, w: usize, h: usize, seed: u64) -> Vec<u8> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n * w * h * 3).map(|_| rng.random::<u8>()).collect()
}

fn write_npy<T: npyz::AutoSerialize + Copy>(path: &Path, shape: &[u64], data: &[T]) {
    let file = std::fs::File::create(path).unwrap();
    let mut w = npyz::WriteOptions::new()
        .default_dtype()
        .shape(shape)
        .writer(std::io::BufWriter::new(file))
        .begin_nd()
        .unwrap();
    w.extend(data.iter().copied()).unwrap();
    w.finish().unwrap();
}

fn read_npy<T: npyz::Deserialize>(path: &Path) -> (Vec<u64>, Vec<T>) {
    let npy = npyz::NpyFile::new(std::fs::File::open(path).unwrap()).unwrap();
    (npy.shape().to_vec(), npy.into_vec().unwrap())
}

fn label(args: &[&std::ffi::OsStr]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_vmsr"))
        .current_dir(root())
        .arg("label")
        .args(args)
        .args(["--models", FIXTURES])
        .output()
        .unwrap()
}

/// ψ's softmax for one pair of raw frames, at batch 1.
fn reference_probs(a: &[u8], b: &[u8], w: u32, h: u32) -> [f32; 4] {
    let mut inv = Inverse::load(&root().join(FIXTURES).join("inverse.onnx"), 1).unwrap();
    let pre = Preprocessor::new(inv.model().contract().input);
    pre.write_rgb(a, w, h, inv.obs_t_mut().unwrap()).unwrap();
    pre.write_rgb(b, w, h, inv.obs_next_mut().unwrap()).unwrap();
    let mut p = [0.0; 4];
    vmsr_runtime::executor::softmax(inv.run().unwrap(), &mut p);
    p
}

#[test]
fn labels_an_npy_video_in_batches_like_one_pair_at_a_time() {
    let dir = scratch("video");
    let (n, w, h) = (11usize, 40usize, 30usize);
    let video = frames(n, w, h, 1);
    write_npy(
        &dir.join("video.npy"),
        &[n as u64, h as u64, w as u64, 3],
        &video,
    );
    let (out, probs) = (dir.join("labels.npy"), dir.join("probs.npy"));
    let r = label(&[
        dir.join("video.npy").as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--probs".as_ref(),
        probs.as_os_str(),
        "--batch".as_ref(),
        "4".as_ref(),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let (shape, actions) = read_npy::<u8>(&out);
    let (pshape, p) = read_npy::<f32>(&probs);
    assert_eq!(shape, vec![n as u64 - 1]);
    assert_eq!(pshape, vec![n as u64 - 1, 4]);
    let fl = w * h * 3;
    for i in 0..n - 1 {
        let want = reference_probs(
            &video[i * fl..(i + 1) * fl],
            &video[(i + 1) * fl..(i + 2) * fl],
            w as u32,
            h as u32,
        );
        for c in 0..4 {
            assert!(
                (p[i * 4 + c] - want[c]).abs() < 1e-5,
                "pair {i}: {:?} vs {want:?}",
                &p[i * 4..i * 4 + 4]
            );
        }
        assert_eq!(actions[i] as usize, vmsr_runtime::executor::argmax(&want));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn labels_a_walks_dataset_in_shard_order() {
    let dir = scratch("walks");
    let (steps, w, h) = (4usize, 32usize, 24usize);
    let shards = [("shard-00000", 2usize), ("shard-00001", 1usize)];
    let mut all = Vec::new();
    for (k, (name, eps)) in shards.iter().enumerate() {
        let f = frames(eps * (steps + 1), w, h, 10 + k as u64);
        write_npy(
            &dir.join(format!("{name}-frames.npy")),
            &[*eps as u64, steps as u64 + 1, h as u64, w as u64, 3],
            &f,
        );
        all.push(f);
    }
    let manifest = serde_json::json!({
        "format": "vmsr-dataset", "version": 1, "kind": "walks", "split": "train-video",
        "buildings": ["train-video-0"], "seed": 0, "image": {"height": h, "width": w},
        "steps": steps, "episodes": 3,
        "shards": [{"name": "shard-00000", "episodes": 2, "seed": 0}, {"name": "shard-00001", "episodes": 1, "seed": 1}],
        "settings": {}, "software": "test"
    });
    std::fs::write(dir.join("manifest.json"), manifest.to_string()).unwrap();
    let out = dir.join("labels.npy");
    let r = label(&[
        dir.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--batch".as_ref(),
        "3".as_ref(),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let (shape, actions) = read_npy::<u8>(&out);
    assert_eq!(shape, vec![3, steps as u64]);
    // The last episode's last pair comes from the second shard.
    let fl = w * h * 3;
    let last = &all[1];
    let want = reference_probs(
        &last[(steps - 1) * fl..steps * fl],
        &last[steps * fl..(steps + 1) * fl],
        w as u32,
        h as u32,
    );
    assert_eq!(
        actions[2 * steps + steps - 1] as usize,
        vmsr_runtime::executor::argmax(&want)
    );

    // A shard whose shape disagrees with the manifest is named.
    write_npy(
        &dir.join("shard-00001-frames.npy"),
        &[1, steps as u64, h as u64, w as u64, 3],
        &all[1][..steps * fl],
    );
    let r = label(&[dir.as_os_str(), "--out".as_ref(), out.as_os_str()]);
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("shard-00001-frames.npy") && err.contains("expected"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn labels_an_image_folder_sorted_by_name() {
    let dir = scratch("images");
    let f = frames(3, 32, 24, 3);
    for (i, name) in ["b.png", "a.png", "c.png"].iter().enumerate() {
        let img =
            image::RgbImage::from_raw(32, 24, f[i * 32 * 24 * 3..(i + 1) * 32 * 24 * 3].to_vec())
                .unwrap();
        img.save(dir.join(name)).unwrap();
    }
    let out = dir.join("labels.npy");
    let probs = dir.join("p.npy");
    let r = label(&[
        dir.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--probs".as_ref(),
        probs.as_os_str(),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let (shape, _) = read_npy::<u8>(&out);
    assert_eq!(shape, vec![2]);
    // Sorted order is a.png (frame 1), b.png (frame 0), c.png (frame 2): the first pair is 1 → 0.
    let fl = 32 * 24 * 3;
    let want = reference_probs(&f[fl..2 * fl], &f[..fl], 32, 24);
    let (_, p) = read_npy::<f32>(&probs);
    assert!((p[0] - want[0]).abs() < 1e-5 && (p[3] - want[3]).abs() < 1e-5);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_inputs_are_named() {
    let dir = scratch("bad");
    let bad = dir.join("flat.npy");
    write_npy(&bad, &[10, 24, 32], &vec![0u8; 10 * 24 * 32]);
    let out = dir.join("o.npy");
    let r = label(&[bad.as_os_str(), "--out".as_ref(), out.as_os_str()]);
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("flat.npy") && err.contains("[10, 24, 32]"),
        "{err}"
    );
    let floats = dir.join("floats.npy");
    write_npy(&floats, &[3, 24, 32, 3], &vec![0f32; 3 * 24 * 32 * 3]);
    let r = label(&[floats.as_os_str(), "--out".as_ref(), out.as_os_str()]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("floats.npy") && err.contains("u8"),
        "{err}"
    );
    std::fs::write(dir.join("cut.npy"), b"\x93NUMPY\x01\x00").unwrap();
    let r = label(&[
        dir.join("cut.npy").as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success() && err.contains("cut.npy"), "{err}");
    assert!(!out.exists(), "no output on failure");
    let _ = std::fs::remove_dir_all(&dir);
}
