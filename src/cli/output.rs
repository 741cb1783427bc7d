//! Everything a command writes goes through here, under one set of rules (README, "Hostile
//! input", rules 5 and 6):
//!
//! - A command first names what it reads ([`Inputs`]: its config, model folder, map YAML and
//!   the image that YAML names, a camera folder, ...) and then plans every output
//!   ([`Outputs::file`], [`Outputs::folder`] with the fixed names it will write there) before
//!   anything is written or removed. An output that is one of the inputs, or inside an input
//!   folder, is refused; so are two outputs on one path.
//! - An output that exists must be a regular file (a folder, for a folder output): a symbolic
//!   link, a FIFO, a device or a socket is refused, naming the flag and what is there. Nothing
//!   is ever written through a link or renamed over a device node.
//! - Files are written whole ([`write_whole`]: a temporary beside the file, then a rename); a
//!   log that must stream ([`create_log`]) is made as a new file (`O_CREAT | O_EXCL`, which
//!   follows no link and never waits on a FIFO), and its write errors name it.
//! - A run folder ([`PlannedFolder::create`]) loses an earlier run's results before the new
//!   run starts, and the folders it made are removed again if the command fails before
//!   writing anything into them.

use anyhow::{bail, Context};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Component, Path, PathBuf};
use vmsr_runtime::camera::CameraSource;
use vmsr_runtime::config::Config;
use vmsr_runtime::input::{self, FileKind, TEXT_LIMIT};
use vmsr_runtime::map::rosmap;

/// Whether two paths name the same file or folder: the same inode where both exist (hard
/// links, symbolic links), else the same place once resolved (see [`normalised`]).
pub fn same_place(a: &Path, b: &Path) -> anyhow::Result<bool> {
    use std::os::unix::fs::MetadataExt;
    if let (Ok(ma), Ok(mb)) = (std::fs::metadata(a), std::fs::metadata(b)) {
        return Ok(ma.dev() == mb.dev() && ma.ino() == mb.ino());
    }
    Ok(normalised(a)? == normalised(b)?)
}

/// A path made absolute through its folder, which must exist (see [`normalised`]).
#[cfg_attr(not(feature = "lab"), allow(dead_code))]
pub fn resolved(p: &Path) -> anyhow::Result<PathBuf> {
    if let Ok(c) = p.canonicalize() {
        return Ok(c);
    }
    p.file_name()
        .with_context(|| format!("{}: not a file name", p.display()))?;
    let parent = match p.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    parent.canonicalize().with_context(|| {
        format!(
            "{}: its folder {} cannot be used",
            p.display(),
            parent.display()
        )
    })?;
    normalised(p)
}

/// Where `p` is, or will be once its missing folders are made: the longest part that exists,
/// canonical, then the rest as `create_dir_all` would make it (so `new/../models/x` is
/// `models/x`).
fn normalised(p: &Path) -> anyhow::Result<PathBuf> {
    if let Ok(c) = p.canonicalize() {
        return Ok(c);
    }
    let abs = if p.is_absolute() {
        p.to_owned()
    } else {
        std::env::current_dir()
            .context("cannot read the current folder")?
            .join(p)
    };
    let parts: Vec<Component> = abs.components().collect();
    for k in (1..parts.len()).rev() {
        let head: PathBuf = parts[..k].iter().collect();
        let Ok(mut base) = head.canonicalize() else {
            continue;
        };
        for part in &parts[k..] {
            match part {
                Component::ParentDir => {
                    base.pop();
                }
                Component::Normal(name) => base.push(name),
                _ => {}
            }
        }
        return Ok(base);
    }
    Ok(abs)
}

/// What is at a path, without following a symbolic link; `None` where nothing is.
fn existing(p: &Path) -> std::io::Result<Option<FileKind>> {
    match std::fs::symlink_metadata(p) {
        Ok(m) => Ok(Some(FileKind::of(m.file_type()))),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e),
    }
}

/// `kind` at `p` in words; a link says where it points ("a symbolic link (to x)").
fn described(p: &Path, kind: FileKind) -> String {
    if kind != FileKind::Symlink {
        return kind.to_string();
    }
    let to = std::fs::read_link(p).map_or_else(|_| "?".into(), |t| t.display().to_string());
    format!("{kind} (to {to})")
}

/// Refuses to replace `path` unless nothing is there or a regular file is.
fn replaceable(flag: &str, path: &Path) -> anyhow::Result<()> {
    let flag = if flag.is_empty() {
        String::new()
    } else {
        format!("{flag} ")
    };
    match existing(path) {
        Ok(None | Some(FileKind::File)) => Ok(()),
        Ok(Some(FileKind::Directory)) => bail!(
            "{flag}{}: is a folder, expected a file name",
            path.display()
        ),
        Ok(Some(kind)) => bail!(
            "{flag}{}: is {}; an output replaces only a regular file (choose another path)",
            path.display(),
            described(path, kind)
        ),
        Err(e) => bail!("{flag}{}: cannot be used: {e}", path.display()),
    }
}

/// What a command reads: every output is checked against these before anything is written.
#[derive(Default)]
pub struct Inputs {
    files: Vec<PathBuf>,
    /// Folders whose every file is an input (a model folder): nothing is written inside.
    folders: Vec<PathBuf>,
}

impl Inputs {
    pub fn new() -> Inputs {
        Inputs::default()
    }

    /// A file the command reads.
    pub fn file(mut self, path: &Path) -> Inputs {
        self.files.push(path.to_owned());
        self
    }

    /// A folder the command reads from (a model folder): nothing may be written inside it.
    pub fn folder(mut self, path: &Path) -> Inputs {
        self.folders.push(path.to_owned());
        self
    }

    /// A ROS map: its YAML and the image the YAML names. A YAML that cannot be read is
    /// refused where the map is loaded, with its own message; here it is only the YAML.
    pub fn map(self, yaml: &Path) -> Inputs {
        let inputs = self.file(yaml);
        let Ok(text) = input::read_text(yaml, TEXT_LIMIT, "a map YAML") else {
            return inputs;
        };
        match rosmap::parse_yaml(&text, yaml) {
            Ok(spec) => inputs.file(&rosmap::image_path(yaml, &spec)),
            Err(_) => inputs,
        }
    }

    /// A config file and what it names that a run may read: its map (YAML and image) and a
    /// camera folder. The model folder is added by the command (`--models` may replace it).
    pub fn config(self, path: &Path, config: &Config) -> Inputs {
        let mut inputs = self.file(path);
        if let Some(map) = &config.sim.map {
            inputs = inputs.map(map);
        }
        if let CameraSource::Folder { path, .. } = &config.camera.source {
            inputs = inputs.folder(path);
        }
        inputs
    }

    /// Why writing `out` would destroy an input: it is one of the files or folders, or it is
    /// inside an input folder.
    fn destroyed_by(&self, out: &Path) -> Option<String> {
        let all = self.files.iter().chain(&self.folders);
        if let Some(hit) = all
            .into_iter()
            .find(|i| same_place(out, i).unwrap_or(false))
        {
            return Some(format!("is one of the inputs ({})", hit.display()));
        }
        let out = normalised(out).ok()?;
        out.ancestors().skip(1).find_map(|above| {
            self.folders
                .iter()
                .find(|f| same_place(above, f).unwrap_or(false))
                .map(|f| format!("is inside the input folder {}", f.display()))
        })
    }
}

/// Every output of one command, checked against its inputs and each other before anything
/// is written.
pub struct Outputs {
    inputs: Inputs,
    planned: Vec<(String, PathBuf)>,
}

impl Outputs {
    pub fn new(inputs: Inputs) -> Outputs {
        Outputs {
            inputs,
            planned: Vec::new(),
        }
    }

    /// A file `flag` names (or a fixed name in an output folder): not an input, not inside an
    /// input folder, not another output, and where it exists a regular file.
    pub fn file(&mut self, flag: &str, path: &Path) -> anyhow::Result<()> {
        if let Some(why) = self.inputs.destroyed_by(path) {
            bail!(
                "{flag} {}: {why}; writing it could destroy an input (choose another path)",
                path.display()
            );
        }
        replaceable(flag, path)?;
        for (other, p) in &self.planned {
            if same_place(p, path).unwrap_or(false) {
                bail!(
                    "{other} {} and {flag} {} name the same file",
                    p.display(),
                    path.display()
                );
            }
        }
        self.planned.push((flag.to_owned(), path.to_owned()));
        Ok(())
    }

    /// An output folder and the fixed names the command will write (or remove) in it, each
    /// checked as a file.
    pub fn folder(
        &mut self,
        flag: &str,
        dir: &Path,
        names: &[&str],
    ) -> anyhow::Result<PlannedFolder> {
        if let Some(why) = self.inputs.destroyed_by(dir) {
            bail!(
                "{flag} {}: {why}; writing into it could destroy an input (choose another \
                 folder)",
                dir.display()
            );
        }
        match existing(dir) {
            Ok(None | Some(FileKind::Directory)) => {}
            Ok(Some(FileKind::File)) => bail!(
                "{flag} {}: is a file, expected a folder for the run",
                dir.display()
            ),
            Ok(Some(kind)) => bail!(
                "{flag} {}: is {}, expected a folder (choose another path)",
                dir.display(),
                described(dir, kind)
            ),
            Err(e) => bail!("{flag} {}: cannot be used: {e}", dir.display()),
        }
        for name in names {
            self.file(flag, &dir.join(name))?;
        }
        Ok(PlannedFolder {
            dir: dir.to_owned(),
            names: names.iter().map(|n| n.to_string()).collect(),
        })
    }
}

/// An output folder whose names were checked; [`PlannedFolder::create`] makes it.
#[must_use]
pub struct PlannedFolder {
    dir: PathBuf,
    names: Vec<String>,
}

impl PlannedFolder {
    /// Makes the folder (and missing parents) and removes the files an earlier run wrote
    /// under the planned names, so a failed run never leaves an old result beside new ones.
    /// Keep the guard until the command ends: the folders it made are removed again on drop
    /// while still empty (a command that failed before writing anything).
    pub fn create(self) -> anyhow::Result<RunFolder> {
        let mut missing: Vec<&Path> = self
            .dir
            .ancestors()
            .filter(|a| !a.as_os_str().is_empty())
            .take_while(|a| std::fs::symlink_metadata(a).is_err())
            .collect();
        // Made outermost first; `made` keeps them deepest first, the order of removal.
        missing.reverse();
        let mut guard = RunFolder { made: Vec::new() };
        for dir in missing {
            match std::fs::create_dir(dir) {
                Ok(()) => guard.made.insert(0, dir.to_owned()),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                Err(e) => bail!("cannot create {}: {e}", dir.display()),
            }
        }
        match existing(&self.dir) {
            Ok(Some(FileKind::Directory)) => {}
            _ => bail!("{}: expected a folder for the run", self.dir.display()),
        }
        for name in &self.names {
            let path = self.dir.join(name);
            // Checked when planned; checked again so nothing but a regular file goes.
            replaceable("", &path)?;
            match std::fs::remove_file(&path) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => bail!("cannot remove the earlier run's {}: {e}", path.display()),
            }
        }
        Ok(guard)
    }
}

/// The folders a run made; removed again (deepest first) on drop where they are still empty.
pub struct RunFolder {
    made: Vec<PathBuf>,
}

impl Drop for RunFolder {
    fn drop(&mut self) {
        for dir in &self.made {
            // Succeeds only on an empty folder: anything written keeps it and those above.
            if std::fs::remove_dir(dir).is_err() {
                break;
            }
        }
    }
}

/// Makes `path` as a new file for writing: a regular file there is removed first; anything
/// else is refused. `create_new` (`O_CREAT | O_EXCL`) follows no symbolic link and does not
/// wait on a FIFO, so a link or FIFO put there in the meantime is not written through.
pub fn create_fresh(path: &Path) -> std::io::Result<File> {
    let other = |what: String| {
        std::io::Error::new(
            std::io::ErrorKind::AlreadyExists,
            format!("is {what}, not a regular file"),
        )
    };
    match existing(path)? {
        None => {}
        Some(FileKind::File) => match std::fs::remove_file(path) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(e),
        },
        Some(FileKind::Directory) => return Err(other("a folder".into())),
        Some(kind) => return Err(other(described(path, kind))),
    }
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
}

/// A log written as the run goes (checked as an output first): a new file, buffered, whose
/// write errors name it.
pub struct Log {
    path: PathBuf,
    out: BufWriter<File>,
}

/// Opens the streaming log `path` (see [`create_fresh`]).
pub fn create_log(path: &Path) -> anyhow::Result<Log> {
    let file = create_fresh(path)
        .map_err(|e| anyhow::anyhow!("cannot create the run log {}: {e}", path.display()))?;
    Ok(Log {
        path: path.to_owned(),
        out: BufWriter::new(file),
    })
}

impl Log {
    fn named(&self, e: std::io::Error) -> std::io::Error {
        std::io::Error::new(
            e.kind(),
            format!("cannot write {}: {e}", self.path.display()),
        )
    }
}

impl Write for Log {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.out.write(buf).map_err(|e| self.named(e))
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush().map_err(|e| self.named(e))
    }
}

/// Writes `bytes` to `path` whole or not at all: a hidden temporary in the same folder,
/// renamed over `path` once complete, so neither a reader nor a crash sees half a file. Only
/// a regular file is ever replaced (never a link, a FIFO or a device node).
pub fn write_whole(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    replaceable("", path)?;
    let temp = temp_beside(path)?;
    let result = create_fresh(&temp)
        .and_then(|mut f| f.write_all(bytes))
        .and_then(|()| std::fs::rename(&temp, path));
    if result.is_err() {
        let _ = std::fs::remove_file(&temp);
    }
    result.with_context(|| format!("cannot write {}", path.display()))
}

/// The hidden temporary `.NAME.PID.tmp` beside `path`.
pub fn temp_beside(path: &Path) -> anyhow::Result<PathBuf> {
    let name = path
        .file_name()
        .with_context(|| format!("{}: not a file name", path.display()))?;
    Ok(path.with_file_name(format!(
        ".{}.{}.tmp",
        name.to_string_lossy(),
        std::process::id()
    )))
}

/// Removes the temporaries [`temp_beside`] made for `dest` in runs that were killed (their
/// process is gone), so a re-run leaves only what it writes.
#[cfg(feature = "lab")]
pub fn remove_stale_temps(dest: &Path) {
    let Some(name) = dest.file_name().and_then(|n| n.to_str()) else {
        return;
    };
    let dir = match dest.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let prefix = format!(".{name}.");
    for entry in entries.flatten() {
        let file = entry.file_name();
        let pid = file
            .to_str()
            .and_then(|f| f.strip_prefix(&prefix))
            .and_then(|f| f.strip_suffix(".tmp"))
            .and_then(|p| p.parse::<u32>().ok());
        let gone = |p: u32| p != std::process::id() && !vmsr_runtime::shards::process_running(p);
        if pid.is_some_and(gone) {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// Renames the complete temporary `temp` over `dest`, a regular file or nothing.
#[cfg_attr(not(feature = "lab"), allow(dead_code))]
pub fn commit(temp: &Path, dest: &Path) -> anyhow::Result<()> {
    replaceable("", dest)?;
    std::fs::rename(temp, dest)
        .with_context(|| format!("cannot move {} to {}", temp.display(), dest.display()))
}

/// Encodes `image` as a PNG and writes it whole (never half a file).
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
