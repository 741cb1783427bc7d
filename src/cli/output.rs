//! What a command writes: whole files or none (a temporary beside the file, then a rename),
//! never over one of its inputs, and never beside an earlier run's results in a run folder.

use anyhow::{bail, Context};
use std::path::{Path, PathBuf};

/// Whether two paths name the same file or folder: the same inode where both exist (hard
/// links, symbolic links), else the same canonical path of the folder and name.
pub fn same_place(a: &Path, b: &Path) -> anyhow::Result<bool> {
    use std::os::unix::fs::MetadataExt;
    if let (Ok(ma), Ok(mb)) = (std::fs::metadata(a), std::fs::metadata(b)) {
        return Ok(ma.dev() == mb.dev() && ma.ino() == mb.ino());
    }
    Ok(resolved(a)? == resolved(b)?)
}

/// A path made absolute through its folder (which must exist), for one that may not exist yet.
pub fn resolved(p: &Path) -> anyhow::Result<PathBuf> {
    if let Ok(c) = p.canonicalize() {
        return Ok(c);
    }
    let name = p
        .file_name()
        .with_context(|| format!("{}: not a file name", p.display()))?;
    let parent = match p.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let dir = parent.canonicalize().with_context(|| {
        format!(
            "{}: its folder {} cannot be used",
            p.display(),
            parent.display()
        )
    })?;
    Ok(dir.join(name))
}

/// Refuses an output (`flag path`) that is one of `inputs`, or inside an input folder.
pub fn not_an_input(flag: &str, out: &Path, inputs: &[&Path]) -> anyhow::Result<()> {
    for input in inputs {
        let inside_folder = input.is_dir()
            && out
                .parent()
                .map(|p| {
                    if p.as_os_str().is_empty() {
                        Path::new(".")
                    } else {
                        p
                    }
                })
                .is_some_and(|p| same_place(p, input).unwrap_or(false));
        if same_place(out, input).unwrap_or(false) || inside_folder {
            bail!(
                "{flag} {}: is one of the inputs ({}); writing it would destroy an input \
                 (choose another path)",
                out.display(),
                input.display()
            );
        }
    }
    Ok(())
}

/// Writes `bytes` to `path` whole or not at all: a hidden temporary in the same folder,
/// renamed over `path` once complete, so neither a reader nor a crash sees half a file.
pub fn write_whole(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let name = path
        .file_name()
        .with_context(|| format!("{}: not a file name", path.display()))?;
    let temp = path.with_file_name(format!(
        ".{}.{}.tmp",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = std::fs::write(&temp, bytes).and_then(|()| std::fs::rename(&temp, path));
    if result.is_err() {
        let _ = std::fs::remove_file(&temp);
    }
    result.with_context(|| format!("cannot write {}", path.display()))
}

/// Encodes `image` as a PNG and writes it whole.
#[cfg(feature = "lab")]
pub fn save_png(path: &Path, image: &image::RgbImage) -> anyhow::Result<()> {
    let mut bytes = Vec::new();
    image
        .write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )
        .with_context(|| format!("cannot encode {}", path.display()))?;
    write_whole(path, &bytes)
}

/// Makes the run folder `dir` and removes the results (`names`) an earlier run wrote there,
/// so what a failed run leaves is only its own log, never an old summary beside a new log.
pub fn run_folder(dir: &Path, names: &[&str]) -> anyhow::Result<()> {
    if dir.exists() && !dir.is_dir() {
        bail!(
            "{}: is a file, expected a folder for the run",
            dir.display()
        );
    }
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    for name in names {
        let path = dir.join(name);
        match std::fs::remove_file(&path) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => bail!("cannot remove the earlier run's {}: {e}", path.display()),
        }
    }
    Ok(())
}
