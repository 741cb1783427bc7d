//! Reading files we did not write: regular files only, size-bounded, never sized by a claim.
//!
//! A config, map, image or model path may name a FIFO or a character device (`/dev/zero`): a
//! plain `fs::read` would hang on the first or eat memory on the second. Every loader reads
//! through here with a limit that fits what it loads; camera pipes and serial ports are streams
//! by design and do not come here.

use std::fmt;
use std::io::Read;
use std::path::{Path, PathBuf};

/// Configs, map YAMLs, manifests and other text we parse whole.
pub const TEXT_LIMIT: u64 = 4 << 20;
/// Map images and single camera frames.
pub const IMAGE_LIMIT: u64 = 256 << 20;
/// ONNX models (the paper's ResNet-18 trunk is about 45 MB).
pub const MODEL_LIMIT: u64 = 512 << 20;

/// Why a file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    /// The cause is in the message, not a `source`, so a chain prints it once.
    #[error("cannot read {}: {cause}", path.display())]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("{}: is {kind}, not a regular file", path.display())]
    NotAFile { path: PathBuf, kind: FileKind },
    #[error("{}: is larger than the {limit}-byte limit for {what}", path.display())]
    TooLarge {
        path: PathBuf,
        what: &'static str,
        limit: u64,
    },
    #[error("{}: is not UTF-8 text (first bad byte at offset {offset})", path.display())]
    NotUtf8 { path: PathBuf, offset: usize },
}

/// What a path names, in words for messages: one classification for every reader and writer
/// that must tell a regular file from a FIFO, a device or a link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileKind {
    File,
    Directory,
    /// Only seen through `symlink_metadata`; `metadata` follows the link.
    Symlink,
    Fifo,
    CharDevice,
    BlockDevice,
    Socket,
    Other,
}

impl FileKind {
    pub fn of(t: std::fs::FileType) -> FileKind {
        #[cfg(unix)]
        {
            use std::os::unix::fs::FileTypeExt;
            if t.is_fifo() {
                return FileKind::Fifo;
            }
            if t.is_char_device() {
                return FileKind::CharDevice;
            }
            if t.is_block_device() {
                return FileKind::BlockDevice;
            }
            if t.is_socket() {
                return FileKind::Socket;
            }
        }
        if t.is_file() {
            FileKind::File
        } else if t.is_dir() {
            FileKind::Directory
        } else if t.is_symlink() {
            FileKind::Symlink
        } else {
            FileKind::Other
        }
    }
}

impl fmt::Display for FileKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            FileKind::File => "a regular file",
            FileKind::Directory => "a directory",
            FileKind::Symlink => "a symbolic link",
            FileKind::Fifo => "a FIFO (named pipe)",
            FileKind::CharDevice => "a character device",
            FileKind::BlockDevice => "a block device",
            FileKind::Socket => "a socket",
            FileKind::Other => "not a regular file",
        })
    }
}

/// Reads a regular file whole, refusing anything else and anything over `limit` bytes.
/// `what` names the kind of file in the error ("a config", "a model").
pub fn read_bounded(path: &Path, limit: u64, what: &'static str) -> Result<Vec<u8>, InputError> {
    let io = |cause| InputError::Io {
        path: path.to_owned(),
        cause,
    };
    // Checked before opening: opening a FIFO for reading blocks until a writer appears.
    let meta = std::fs::metadata(path).map_err(io)?;
    let kind = FileKind::of(meta.file_type());
    if kind != FileKind::File {
        return Err(InputError::NotAFile {
            path: path.to_owned(),
            kind,
        });
    }
    let too_large = || InputError::TooLarge {
        path: path.to_owned(),
        what,
        limit,
    };
    if meta.len() > limit {
        return Err(too_large());
    }
    let file = std::fs::File::open(path).map_err(io)?;
    let mut bytes = Vec::new();
    // The length may have changed since; the `take` bounds the read whatever it says now.
    file.take(limit + 1).read_to_end(&mut bytes).map_err(io)?;
    if bytes.len() as u64 > limit {
        return Err(too_large());
    }
    Ok(bytes)
}

/// Reads a bounded regular file as UTF-8 text, without a leading byte-order mark (editors on
/// Windows write one; it is not part of the text).
pub fn read_text(path: &Path, limit: u64, what: &'static str) -> Result<String, InputError> {
    let mut bytes = read_bounded(path, limit, what)?;
    if bytes.starts_with(b"\xEF\xBB\xBF") {
        bytes.drain(..3);
    }
    String::from_utf8(bytes).map_err(|e| InputError::NotUtf8 {
        path: path.to_owned(),
        offset: e.utf8_error().valid_up_to(),
    })
}

/// A vector of `len` copies of `value`, or `None` where the allocator refuses: for sizes that
/// are legitimately large and checked, but still too large for this machine.
pub fn try_filled<T: Clone>(len: usize, value: T) -> Option<Vec<T>> {
    let mut v = Vec::new();
    v.try_reserve_exact(len).ok()?;
    v.resize(len, value);
    Some(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_devices_directories_and_oversized_files() {
        let dir = std::env::temp_dir().join(format!("vmsr-input-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let e = read_bounded(Path::new("/dev/zero"), 10, "a config").unwrap_err();
        assert!(e.to_string().contains("a character device"), "{e}");
        let e = read_bounded(&dir, 10, "a config").unwrap_err();
        assert!(e.to_string().contains("a directory"), "{e}");
        let big = dir.join("big");
        std::fs::write(&big, [0u8; 11]).unwrap();
        let e = read_bounded(&big, 10, "a config").unwrap_err();
        assert!(e.to_string().contains("10-byte limit for a config"), "{e}");
        assert_eq!(read_bounded(&big, 11, "a config").unwrap().len(), 11);
        let bom = dir.join("bom");
        std::fs::write(&bom, b"\xEF\xBB\xBFimage: a.pgm").unwrap();
        assert_eq!(read_text(&bom, 100, "a map").unwrap(), "image: a.pgm");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn a_fifo_is_refused_without_blocking() {
        let dir = std::env::temp_dir().join(format!("vmsr-fifo-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let fifo = dir.join("pipe");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        // SAFETY: mkfifo on a NUL-terminated path we own.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        let e = read_bounded(&fifo, 10, "a model").unwrap_err();
        assert!(e.to_string().contains("FIFO"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn refused_allocation_is_none() {
        assert!(try_filled(usize::MAX / 2, 0u64).is_none());
        assert_eq!(try_filled(3, 7u8).unwrap(), vec![7, 7, 7]);
    }
}
