//! Reading `.npy` arrays we did not write, panic-free on any bytes.
//!
//! Every header field is honoured or refused: the format version (1.0, 2.0, 3.0; others
//! refused), `descr` (only the dtypes a caller asks for), `fortran_order` (a Fortran-ordered
//! array is transposed into C order, never read as if it were C order), and `shape`, whose size
//! must match the bytes after the header exactly before anything is allocated. A file is
//! checked against its real size on disk before its data is read, so a 100-byte file claiming a
//! terabyte shape costs nothing.

use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

const MAGIC: &[u8] = b"\x93NUMPY";
/// Longest header accepted: shapes and simple dtypes take under 200 bytes; numpy itself refuses
/// headers over 10000 bytes by default.
pub const MAX_HEADER: usize = 1 << 16;
/// Most dimensions an array may have (numpy's own limit).
pub const MAX_DIMS: usize = 64;

/// Why bytes are not an array we read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NpyError {
    #[error("not an .npy file (no \\x93NUMPY magic)")]
    NotNpy,
    #[error("cut short: the header needs {needed} bytes, there are {have}")]
    ShortHeader { needed: usize, have: usize },
    #[error("format version {major}.{minor}: expected 1.0, 2.0 or 3.0")]
    Version { major: u8, minor: u8 },
    #[error("header of {len} bytes: longer than the {MAX_HEADER}-byte limit")]
    HeaderTooLarge { len: usize },
    #[error("header: {0}")]
    Header(String),
    #[error("dtype `{descr}`: expected {expected}")]
    Dtype {
        descr: String,
        expected: &'static str,
    },
    #[error("shape {shape:?} of {item} byte items does not fit in memory addresses")]
    Overflow { shape: Vec<usize>, item: usize },
    #[error("shape {shape:?} needs {needed} data bytes, the file holds {have} (truncated?)")]
    Truncated {
        shape: Vec<usize>,
        needed: u64,
        have: u64,
    },
    #[error("shape {shape:?} needs {needed} data bytes, the file holds {have} (trailing bytes)")]
    Trailing {
        shape: Vec<usize>,
        needed: u64,
        have: u64,
    },
    #[error("cannot allocate {bytes} bytes for the array")]
    Alloc { bytes: usize },
}

/// An `.npy` header as read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Header {
    /// (major, minor) format version.
    pub version: (u8, u8),
    /// The dtype string, e.g. `|u1`, `<f4`.
    pub descr: String,
    pub fortran_order: bool,
    pub shape: Vec<usize>,
    /// Where the data starts, from the start of the file.
    pub data_offset: usize,
}

impl Header {
    /// Bytes of one element, for the simple dtypes (`[<>|=]?[biufc]N`, e.g. `<f4`); `None` for
    /// anything else (structured, strings, objects, datetimes).
    pub fn item_size(&self) -> Option<usize> {
        item_size(&self.descr)
    }

    /// Bytes of data the shape promises: `None` where the dtype is not simple or the size
    /// overflows.
    pub fn data_len(&self) -> Option<usize> {
        let item = self.item_size()?;
        self.shape
            .iter()
            .try_fold(item, |acc, &d| acc.checked_mul(d))
    }

    /// Elements the shape holds (1 for a scalar).
    pub fn elements(&self) -> Option<usize> {
        self.shape
            .iter()
            .try_fold(1usize, |acc, &d| acc.checked_mul(d))
    }

    fn checked_data_len(&self) -> Result<usize, NpyError> {
        let item = self.item_size().ok_or_else(|| NpyError::Dtype {
            descr: self.descr.clone(),
            expected: "a simple numeric dtype",
        })?;
        self.data_len().ok_or_else(|| NpyError::Overflow {
            shape: self.shape.clone(),
            item,
        })
    }

    /// Refuses a data length other than what the shape promises.
    pub fn check_data_len(&self, have: u64) -> Result<(), NpyError> {
        let needed = self.checked_data_len()? as u64;
        if have < needed {
            return Err(NpyError::Truncated {
                shape: self.shape.clone(),
                needed,
                have,
            });
        }
        if have > needed {
            return Err(NpyError::Trailing {
                shape: self.shape.clone(),
                needed,
                have,
            });
        }
        Ok(())
    }

    /// Refuses any dtype but unsigned bytes (`|u1`; the byte-order mark means nothing for one
    /// byte, so `<u1`, `>u1`, `=u1` and `u1` are the same).
    pub fn expect_u8(&self) -> Result<(), NpyError> {
        match self.descr.as_str() {
            "|u1" | "<u1" | ">u1" | "=u1" | "u1" => Ok(()),
            _ => Err(NpyError::Dtype {
                descr: self.descr.clone(),
                expected: "`|u1` (u8, numpy uint8)",
            }),
        }
    }
}

/// Bytes of one element of a simple dtype string.
pub fn item_size(descr: &str) -> Option<usize> {
    let rest = descr.strip_prefix(['<', '>', '|', '=']).unwrap_or(descr);
    let mut chars = rest.chars();
    let kind = chars.next()?;
    if !matches!(kind, 'b' | 'i' | 'u' | 'f' | 'c') {
        return None;
    }
    let digits = chars.as_str();
    if digits.is_empty() || digits.len() > 2 || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let n: usize = digits.parse().ok()?;
    match (kind, n) {
        ('b', 1) | ('i' | 'u', 1 | 2 | 4 | 8) | ('f', 2 | 4 | 8) | ('c', 8 | 16) => Some(n),
        _ => None,
    }
}

/// Where the header dictionary lies in a file starting with `prefix` (at least the first 12
/// bytes, or the whole file if shorter): (offset of the dictionary, its length, version).
fn dict_span(prefix: &[u8]) -> Result<(usize, usize, (u8, u8)), NpyError> {
    if prefix.len() < MAGIC.len() || !prefix.starts_with(MAGIC) {
        return Err(NpyError::NotNpy);
    }
    let (major, minor) = match (prefix.get(6), prefix.get(7)) {
        (Some(&a), Some(&b)) => (a, b),
        _ => {
            return Err(NpyError::ShortHeader {
                needed: 8,
                have: prefix.len(),
            })
        }
    };
    let width = match (major, minor) {
        (1, 0) => 2,
        (2, 0) | (3, 0) => 4,
        _ => return Err(NpyError::Version { major, minor }),
    };
    let start = 8 + width;
    let len_bytes = prefix.get(8..start).ok_or(NpyError::ShortHeader {
        needed: start,
        have: prefix.len(),
    })?;
    let len = len_bytes
        .iter()
        .rev()
        .fold(0usize, |acc, &b| (acc << 8) | usize::from(b));
    if len > MAX_HEADER {
        return Err(NpyError::HeaderTooLarge { len });
    }
    Ok((start, len, (major, minor)))
}

/// Parses the header at the start of `bytes` (which may go on with the data).
pub fn parse_header(bytes: &[u8]) -> Result<Header, NpyError> {
    let (start, len, version) = dict_span(bytes)?;
    let end = start + len;
    let dict = bytes.get(start..end).ok_or(NpyError::ShortHeader {
        needed: end,
        have: bytes.len(),
    })?;
    let (descr, fortran_order, shape) = parse_dict(dict)?;
    Ok(Header {
        version,
        descr,
        fortran_order,
        shape,
        data_offset: end,
    })
}

/// Reads a whole in-memory `.npy` of unsigned bytes: (shape, values in C order).
pub fn read_u8(bytes: &[u8]) -> Result<(Vec<usize>, Vec<u8>), NpyError> {
    let header = parse_header(bytes)?;
    header.expect_u8()?;
    let data = bytes.get(header.data_offset..).unwrap_or_default();
    header.check_data_len(data.len() as u64)?;
    let values = in_c_order(&header, data)?;
    Ok((header.shape, values))
}

/// The data of a checked u8 header as a C-order vector (a Fortran-ordered array transposed).
fn in_c_order(header: &Header, data: &[u8]) -> Result<Vec<u8>, NpyError> {
    let mut out = Vec::new();
    out.try_reserve_exact(data.len())
        .map_err(|_| NpyError::Alloc { bytes: data.len() })?;
    if !header.fortran_order || header.shape.len() < 2 {
        out.extend_from_slice(data);
        return Ok(out);
    }
    fortran_to_c(&header.shape, data, &mut out)?;
    Ok(out)
}

/// Appends the Fortran-ordered `data` of `shape` to `out` in C order (last axis fastest).
fn fortran_to_c(shape: &[usize], data: &[u8], out: &mut Vec<u8>) -> Result<(), NpyError> {
    if data.is_empty() {
        return Ok(());
    }
    // Fortran strides: the first axis is contiguous.
    let mut strides = Vec::with_capacity(shape.len());
    let mut s = 1usize;
    for &d in shape {
        strides.push(s);
        s = s.saturating_mul(d);
    }
    let mut index = vec![0usize; shape.len()];
    let mut offset = 0usize;
    let inconsistent = || NpyError::Header("shape does not match the data".into());
    for _ in 0..data.len() {
        out.push(*data.get(offset).ok_or_else(inconsistent)?);
        for k in (0..shape.len()).rev() {
            index[k] += 1;
            offset += strides[k];
            if index[k] < shape[k] {
                break;
            }
            offset -= strides[k] * shape[k];
            index[k] = 0;
        }
    }
    Ok(())
}

/// The header dictionary: exactly the keys `descr`, `fortran_order` and `shape`, as numpy
/// writes them (a Python literal; single or double quotes; trailing commas).
fn parse_dict(dict: &[u8]) -> Result<(String, bool, Vec<usize>), NpyError> {
    if !dict.is_ascii() {
        return Err(NpyError::Header("not ASCII text".into()));
    }
    let mut p = Parser { s: dict, i: 0 };
    let (mut descr, mut fortran, mut shape) = (None, None, None);
    p.expect(b'{')?;
    loop {
        p.skip_ws();
        if p.eat(b'}') {
            break;
        }
        let key = p.string()?;
        p.skip_ws();
        p.expect(b':')?;
        p.skip_ws();
        let seen = match key.as_str() {
            "descr" => {
                if p.peek() == Some(b'[') {
                    return Err(NpyError::Dtype {
                        descr: "a structured dtype (a list of fields)".into(),
                        expected: "a simple dtype",
                    });
                }
                descr.replace(p.string()?).is_some()
            }
            "fortran_order" => fortran.replace(p.boolean()?).is_some(),
            "shape" => shape.replace(p.tuple()?).is_some(),
            other => {
                return Err(NpyError::Header(format!(
                    "unknown key `{other}` (expected descr, fortran_order, shape)"
                )))
            }
        };
        if seen {
            return Err(NpyError::Header(format!("key `{key}` given twice")));
        }
        p.skip_ws();
        if p.eat(b',') {
            continue;
        }
        p.expect(b'}')?;
        break;
    }
    p.skip_ws();
    if p.i != dict.len() {
        return Err(NpyError::Header(format!(
            "unexpected text after the dictionary at byte {}",
            p.i
        )));
    }
    let missing = |k: &str| NpyError::Header(format!("no `{k}` key"));
    Ok((
        descr.ok_or_else(|| missing("descr"))?,
        fortran.ok_or_else(|| missing("fortran_order"))?,
        shape.ok_or_else(|| missing("shape"))?,
    ))
}

struct Parser<'a> {
    s: &'a [u8],
    i: usize,
}

impl Parser<'_> {
    fn peek(&self) -> Option<u8> {
        self.s.get(self.i).copied()
    }
    fn skip_ws(&mut self) {
        while self.peek().is_some_and(|c| c.is_ascii_whitespace()) {
            self.i += 1;
        }
    }
    fn eat(&mut self, c: u8) -> bool {
        if self.peek() == Some(c) {
            self.i += 1;
            true
        } else {
            false
        }
    }
    fn expect(&mut self, c: u8) -> Result<(), NpyError> {
        if self.eat(c) {
            Ok(())
        } else {
            Err(NpyError::Header(format!(
                "expected `{}` at byte {}",
                char::from(c),
                self.i
            )))
        }
    }
    fn string(&mut self) -> Result<String, NpyError> {
        let quote = match self.peek() {
            Some(q @ (b'\'' | b'"')) => q,
            _ => {
                return Err(NpyError::Header(format!(
                    "expected a quoted string at byte {}",
                    self.i
                )))
            }
        };
        self.i += 1;
        let start = self.i;
        while let Some(c) = self.peek() {
            if c == b'\\' {
                return Err(NpyError::Header("escapes in strings are not read".into()));
            }
            if c == quote {
                let text = String::from_utf8_lossy(&self.s[start..self.i]).into_owned();
                self.i += 1;
                return Ok(text);
            }
            self.i += 1;
        }
        Err(NpyError::Header("unterminated string".into()))
    }
    fn boolean(&mut self) -> Result<bool, NpyError> {
        let rest = &self.s[self.i..];
        for (word, value) in [(&b"True"[..], true), (&b"False"[..], false)] {
            if rest.starts_with(word) {
                self.i += word.len();
                return Ok(value);
            }
        }
        Err(NpyError::Header(format!(
            "`fortran_order` at byte {}: expected True or False",
            self.i
        )))
    }
    fn tuple(&mut self) -> Result<Vec<usize>, NpyError> {
        self.expect(b'(')?;
        let mut dims = Vec::new();
        loop {
            self.skip_ws();
            if self.eat(b')') {
                break;
            }
            let start = self.i;
            while self.peek().is_some_and(|c| c.is_ascii_digit()) {
                self.i += 1;
            }
            let digits = std::str::from_utf8(&self.s[start..self.i]).unwrap_or_default();
            if digits.is_empty() {
                return Err(NpyError::Header(format!(
                    "`shape` at byte {start}: expected a non-negative integer"
                )));
            }
            let d: usize = digits.parse().map_err(|_| {
                NpyError::Header(format!("`shape` dimension {digits} is too large"))
            })?;
            // Python 2 wrote long integers with an L suffix.
            self.eat(b'L');
            if dims.len() == MAX_DIMS {
                return Err(NpyError::Header(format!(
                    "`shape` has more than {MAX_DIMS} dimensions"
                )));
            }
            dims.push(d);
            self.skip_ws();
            if self.eat(b',') {
                continue;
            }
            self.expect(b')')?;
            break;
        }
        Ok(dims)
    }
}

/// Why a `.npy` file could not be read: names the file.
#[derive(Debug, thiserror::Error)]
pub enum NpyFileError {
    /// The I/O error is part of the message, not a source, so a report prints it once.
    #[error("cannot read {}: {error}", path.display())]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{}: not a regular file", path.display())]
    NotAFile { path: PathBuf },
    #[error("{}: {error}", path.display())]
    Format { path: PathBuf, error: NpyError },
}

/// An opened `.npy` file whose header is read and whose size on disk matches its shape.
pub struct NpyFile {
    pub path: PathBuf,
    pub header: Header,
    file: File,
}

impl NpyFile {
    /// Opens `path`, reads its header and checks the file's size against the shape; reads no
    /// data. Refuses FIFOs, devices and directories without blocking on them.
    pub fn open(path: &Path) -> Result<NpyFile, NpyFileError> {
        let io = |error| NpyFileError::Io {
            path: path.to_owned(),
            error,
        };
        let format = |error| NpyFileError::Format {
            path: path.to_owned(),
            error,
        };
        let meta = std::fs::metadata(path).map_err(io)?;
        if !meta.is_file() {
            return Err(NpyFileError::NotAFile {
                path: path.to_owned(),
            });
        }
        let mut file = File::open(path).map_err(io)?;
        let mut prefix = Vec::with_capacity(12);
        (&mut file).take(12).read_to_end(&mut prefix).map_err(io)?;
        let (start, len, _) = dict_span(&prefix).map_err(format)?;
        let mut bytes = prefix;
        let end = start + len;
        if bytes.len() < end {
            (&mut file)
                .take((end - bytes.len()) as u64)
                .read_to_end(&mut bytes)
                .map_err(io)?;
        }
        let header = parse_header(&bytes).map_err(format)?;
        let have = meta.len().saturating_sub(header.data_offset as u64);
        if meta.len() < header.data_offset as u64 {
            return Err(format(NpyError::ShortHeader {
                needed: header.data_offset,
                have: meta.len() as usize,
            }));
        }
        header.check_data_len(have).map_err(format)?;
        // The file is positioned after the 12-byte prefix or at the end of the header;
        // `read_u8` seeks to the data itself.
        Ok(NpyFile {
            path: path.to_owned(),
            header,
            file,
        })
    }

    /// Reads the data as unsigned bytes in C order (refusing any other dtype).
    pub fn read_u8(mut self) -> Result<Vec<u8>, NpyFileError> {
        use std::io::{Seek, SeekFrom};
        let format = |error| NpyFileError::Format {
            path: self.path.clone(),
            error,
        };
        self.header.expect_u8().map_err(format)?;
        let len = self.header.checked_data_len().map_err(format)?;
        let mut data = Vec::new();
        data.try_reserve_exact(len)
            .map_err(|_| format(NpyError::Alloc { bytes: len }))?;
        let path = self.path.clone();
        let io = |error| NpyFileError::Io {
            path: path.clone(),
            error,
        };
        self.file
            .seek(SeekFrom::Start(self.header.data_offset as u64))
            .map_err(io)?;
        // One byte more than promised shows a file that grew since it was opened.
        (&mut self.file)
            .take(len as u64 + 1)
            .read_to_end(&mut data)
            .map_err(io)?;
        self.header
            .check_data_len(data.len() as u64)
            .map_err(format)?;
        if !self.header.fortran_order || self.header.shape.len() < 2 {
            return Ok(data);
        }
        in_c_order(&self.header, &data).map_err(format)
    }
}

/// The data of an opened `.npy` file as bytes in C order: streamed from the file when it is
/// stored in C order, read whole and transposed when it is in Fortran order.
pub enum U8Data {
    Stream(std::io::BufReader<std::io::Take<File>>),
    Memory(std::io::Cursor<Vec<u8>>),
}

impl Read for U8Data {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        match self {
            U8Data::Stream(r) => r.read(buf),
            U8Data::Memory(r) => r.read(buf),
        }
    }
}

impl NpyFile {
    /// The unsigned-byte data (refusing any other dtype), without holding a C-ordered file in
    /// memory: a reader yields exactly the bytes the shape promises (a file cut short after
    /// it was opened shows as an early end of file).
    pub fn u8_data(mut self) -> Result<U8Data, NpyFileError> {
        use std::io::{Seek, SeekFrom};
        self.header
            .expect_u8()
            .map_err(|error| NpyFileError::Format {
                path: self.path.clone(),
                error,
            })?;
        if self.header.fortran_order && self.header.shape.len() >= 2 {
            return Ok(U8Data::Memory(std::io::Cursor::new(self.read_u8()?)));
        }
        let len = self.header.data_len().unwrap_or(0) as u64;
        self.file
            .seek(SeekFrom::Start(self.header.data_offset as u64))
            .map_err(|error| NpyFileError::Io {
                path: self.path.clone(),
                error,
            })?;
        Ok(U8Data::Stream(std::io::BufReader::with_capacity(
            1 << 20,
            self.file.take(len),
        )))
    }
}

/// Reads a `.npy` file of unsigned bytes: (shape, values in C order).
pub fn read_u8_file(path: &Path) -> Result<(Vec<usize>, Vec<u8>), NpyFileError> {
    let npy = NpyFile::open(path)?;
    let shape = npy.header.shape.clone();
    Ok((shape, npy.read_u8()?))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn npy(version: (u8, u8), dict: &str, data: &[u8]) -> Vec<u8> {
        let mut out = MAGIC.to_vec();
        out.extend([version.0, version.1]);
        if version.0 == 1 {
            out.extend((dict.len() as u16).to_le_bytes());
        } else {
            out.extend((dict.len() as u32).to_le_bytes());
        }
        out.extend(dict.as_bytes());
        out.extend(data);
        out
    }

    const U8_2X3: &str = "{'descr': '|u1', 'fortran_order': False, 'shape': (2, 3), }   \n";

    #[test]
    fn reads_every_version_and_refuses_others() {
        for v in [(1, 0), (2, 0), (3, 0)] {
            let (shape, data) = read_u8(&npy(v, U8_2X3, &[1, 2, 3, 4, 5, 6])).unwrap();
            assert_eq!((shape, data), (vec![2, 3], vec![1, 2, 3, 4, 5, 6]));
        }
        for v in [(1, 1), (4, 0), (0, 0)] {
            let e = read_u8(&npy(v, U8_2X3, &[0; 6])).unwrap_err();
            assert!(matches!(e, NpyError::Version { .. }), "{e}");
        }
    }

    #[test]
    fn fortran_order_is_transposed() {
        // C order [[1,2,3],[4,5,6]] is 1,4,2,5,3,6 in Fortran order.
        let dict = "{'descr': '|u1', 'fortran_order': True, 'shape': (2, 3), }";
        let (_, data) = read_u8(&npy((1, 0), dict, &[1, 4, 2, 5, 3, 6])).unwrap();
        assert_eq!(data, vec![1, 2, 3, 4, 5, 6]);
        // Three axes: element (i, j, k) of shape (2, 2, 2) sits at i + 2j + 4k.
        let dict = "{'descr': '|u1', 'fortran_order': True, 'shape': (2, 2, 2), }";
        let f: Vec<u8> = (0..8).collect();
        let (_, data) = read_u8(&npy((1, 0), dict, &f)).unwrap();
        let want: Vec<u8> = (0..8u8)
            .map(|c| {
                let (i, j, k) = (c / 4, (c / 2) % 2, c % 2);
                i + 2 * j + 4 * k
            })
            .collect();
        assert_eq!(data, want);
    }

    #[test]
    fn sizes_dtypes_and_headers_are_checked() {
        let e = read_u8(&npy((1, 0), U8_2X3, &[0; 5])).unwrap_err();
        assert!(e.to_string().contains("truncated"), "{e}");
        let e = read_u8(&npy((1, 0), U8_2X3, &[0; 7])).unwrap_err();
        assert!(e.to_string().contains("trailing"), "{e}");
        let huge = "{'descr': '|u1', 'fortran_order': False, 'shape': (100000, 100000, 100000), }";
        let e = read_u8(&npy((1, 0), huge, &[0; 4])).unwrap_err();
        assert!(e.to_string().contains("truncated"), "{e}");
        let over = "{'descr': '|u1', 'fortran_order': False, 'shape': (4294967296, 4294967296, 4294967296), }";
        assert!(matches!(
            read_u8(&npy((1, 0), over, &[])).unwrap_err(),
            NpyError::Overflow { .. }
        ));
        let f4 = "{'descr': '<f4', 'fortran_order': False, 'shape': (2,), }";
        let e = read_u8(&npy((1, 0), f4, &[0; 8])).unwrap_err();
        assert!(e.to_string().contains("<f4"), "{e}");
        assert_eq!(
            parse_header(&npy((1, 0), f4, &[])).unwrap().data_len(),
            Some(8)
        );
        for bad in [
            "{'descr': '|u1', 'shape': (2,), }",
            "{'descr': '|u1', 'fortran_order': 0, 'shape': (2,), }",
            "{'descr': '|u1', 'fortran_order': False, 'shape': (-2,), }",
            "{'descr': '|u1', 'fortran_order': False, 'shape': (2,), 'x': 1}",
            "{'descr': '|u1', 'descr': '|u1', 'fortran_order': False, 'shape': (2,)}",
            "{'descr': [('a', '<u1')], 'fortran_order': False, 'shape': (2,)}",
            "{'descr': '|u1', 'fortran_order': False, 'shape': (2,)} junk",
            "{'descr': '|u1",
        ] {
            assert!(read_u8(&npy((1, 0), bad, &[0, 0])).is_err(), "{bad}");
        }
        let (shape, data) = read_u8(&npy(
            (1, 0),
            "{\"descr\":\"|u1\",\"fortran_order\":False,\"shape\":()}",
            &[9],
        ))
        .unwrap();
        assert_eq!((shape, data), (vec![], vec![9]));
    }

    #[test]
    fn any_prefix_of_a_file_is_refused_not_panicked_on() {
        let whole = npy((2, 0), U8_2X3, &[1, 2, 3, 4, 5, 6]);
        for n in 0..whole.len() {
            assert!(read_u8(&whole[..n]).is_err());
        }
        let mut flipped = whole.clone();
        for i in 0..flipped.len() {
            for b in [0u8, 0xFF, b'(', b')', b',', b'9'] {
                let keep = flipped[i];
                flipped[i] = b;
                let _ = read_u8(&flipped);
                flipped[i] = keep;
            }
        }
    }

    #[test]
    fn files_are_checked_against_their_size_before_reading() {
        let dir = std::env::temp_dir().join(format!("vmsr-npy-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.npy");
        std::fs::write(&path, npy((1, 0), U8_2X3, &[1, 2, 3, 4, 5, 6])).unwrap();
        assert_eq!(read_u8_file(&path).unwrap().1, vec![1, 2, 3, 4, 5, 6]);
        std::fs::write(&path, npy((1, 0), U8_2X3, &[1, 2, 3])).unwrap();
        let e = read_u8_file(&path).unwrap_err().to_string();
        assert!(e.contains("a.npy") && e.contains("truncated"), "{e}");
        let e = read_u8_file(&dir).unwrap_err().to_string();
        assert!(e.contains("not a regular file"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
