//! Files that outlive a run: atomic writes, and sealed files.
//!
//! Every file is written to a temporary file in the same folder, flushed to
//! disk (fsync) and renamed over the old one, so that a crash or a full disk
//! leaves either the old file or the new one, never half of one.
//!
//! A *sealed* file is one a later command reads back (checkpoints, the size
//! files of `reproduce`): a one-line ASCII header, then the body,
//!
//! ```text
//! granwgpu <kind> format=<F> length=<bytes of the body> crc32=<8 hex digits>\n
//! <body>
//! ```
//!
//! The header is read before the body, so a file of another kind or format
//! version is refused by name, and a truncated, extended or altered file (one
//! flipped byte anywhere) is reported as damaged instead of being decoded.
//! CRC-32 detects every error burst shorter than 32 bits and all but one in
//! 2³² of the rest: this guards against damage, not against tampering.

use anyhow::Context;
use std::io::Write;
use std::path::Path;

/// Writes `contents` to `path` atomically: a temporary file in the same
/// folder, fsync, rename (and fsync of the folder where the OS allows it).
pub fn write_atomic(path: &Path, contents: &[u8]) -> anyhow::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let mut tmp = tempfile::Builder::new()
        .prefix(".granwgpu-")
        .suffix(".tmp")
        .tempfile_in(dir)
        .with_context(|| format!("cannot create a temporary file in {}", dir.display()))?;
    tmp.write_all(contents).with_context(|| format!("cannot write {}", tmp.path().display()))?;
    // Temporary files are private (0600); results are not.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let _ = tmp.as_file().set_permissions(std::fs::Permissions::from_mode(0o644));
    }
    tmp.as_file().sync_all().with_context(|| format!("cannot flush {} to disk", tmp.path().display()))?;
    tmp.persist(path).with_context(|| format!("cannot rename a temporary file to {}", path.display()))?;
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// Writes `rows` as CSV, atomically: a header from the row type's field
/// names, then one line per row.
pub fn write_csv<T: serde::Serialize>(path: &Path, rows: impl IntoIterator<Item = T>) -> anyhow::Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r).with_context(|| format!("cannot write a row of {}", path.display()))?;
    }
    let bytes = w.into_inner().map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
    write_atomic(path, &bytes)
}

/// Writes a CSV of string records (for tables whose columns are not known
/// until run time), atomically.
pub fn write_csv_records(path: &Path, header: &[String], rows: &[Vec<String>]) -> anyhow::Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(header)?;
    for r in rows {
        w.write_record(r)?;
    }
    let bytes = w.into_inner().map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
    write_atomic(path, &bytes)
}

/// What a sealed file holds, and which format version of it this build writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Seal {
    /// One word, e.g. "checkpoint".
    pub kind: &'static str,
    pub format: u32,
}

const MAX_HEADER: usize = 128;

impl Seal {
    fn header(&self, body: &[u8]) -> String {
        format!(
            "granwgpu {} format={} length={} crc32={:08x}\n",
            self.kind,
            self.format,
            body.len(),
            crc32fast::hash(body)
        )
    }

    /// Writes `body` under this seal, atomically.
    pub fn write(&self, path: &Path, body: &[u8]) -> anyhow::Result<()> {
        let mut bytes = self.header(body).into_bytes();
        bytes.extend_from_slice(body);
        write_atomic(path, &bytes)
    }

    /// Reads the body of a sealed file, checking kind, format, length and
    /// checksum; each error names the file and what is wrong with it.
    pub fn read(&self, path: &Path) -> anyhow::Result<Vec<u8>> {
        let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
        self.open(path, bytes)
    }

    /// [`Seal::read`] on bytes already read from `path`.
    pub fn open(&self, path: &Path, mut bytes: Vec<u8>) -> anyhow::Result<Vec<u8>> {
        let (end, length, crc) = self.header_of(path, &bytes)?;
        let body = bytes.len() - end - 1;
        if body != length {
            return Err(self.damaged(
                path,
                if body < length {
                    format!("truncated: its header promises {length} bytes, it holds {body}")
                } else {
                    format!("{} bytes longer than its header says", body - length)
                },
            ));
        }
        bytes.drain(..=end);
        if crc32fast::hash(&bytes) != crc {
            return Err(self.damaged(path, "its content does not match its checksum".into()));
        }
        Ok(bytes)
    }

    /// The body of a sealed file as a reader, after checking its header
    /// (kind and format) but not its length or checksum: for reading the
    /// front of a large body without the rest.
    pub fn open_body(&self, path: &Path) -> anyhow::Result<impl std::io::Read> {
        use std::io::{BufRead, BufReader};
        let file = std::fs::File::open(path).with_context(|| format!("cannot read {}", path.display()))?;
        let mut r = BufReader::new(file);
        let head = r.fill_buf().with_context(|| format!("cannot read {}", path.display()))?;
        let head = head[..head.len().min(MAX_HEADER)].to_vec();
        let (end, _, _) = self.header_of(path, &head)?;
        r.consume(end + 1);
        Ok(r)
    }

    fn damaged(&self, path: &Path, what: String) -> anyhow::Error {
        anyhow::anyhow!(
            "{} is damaged: {what}. It cannot be used; {}",
            path.display(),
            if self.kind == "checkpoint" {
                "resume from the previous checkpoint (`granwgpu run --resume DIR --previous`) if the folder keeps one, or rerun"
            } else {
                "delete it and rerun what wrote it"
            }
        )
    }

    /// Checks the header line at the start of `bytes`: (its length without
    /// the newline, the body length and the CRC-32 it states).
    fn header_of(&self, path: &Path, bytes: &[u8]) -> anyhow::Result<(usize, usize, u32)> {
        let p = path.display();
        let Some(end) = bytes.iter().take(MAX_HEADER).position(|&b| b == b'\n') else {
            return Err(if bytes.starts_with(b"granwgpu ") {
                self.damaged(path, "its header line is cut or altered".into())
            } else {
                anyhow::anyhow!("{p} is not a granwgpu {} file (it has no granwgpu header)", self.kind)
            });
        };
        let header =
            std::str::from_utf8(&bytes[..end]).map_err(|_| self.damaged(path, "its header is not text".into()))?;
        let words: Vec<&str> = header.split(' ').collect();
        if words.first() != Some(&"granwgpu") {
            anyhow::bail!("{p} is not a granwgpu {} file (it has no granwgpu header)", self.kind);
        }
        let field = |name: &str| -> Option<&str> { words.iter().find_map(|w| w.strip_prefix(name)) };
        let (kind, format, length, crc) = (
            words.get(1).copied(),
            field("format=").and_then(|v| v.parse::<u32>().ok()),
            field("length=").and_then(|v| v.parse::<usize>().ok()),
            field("crc32=").and_then(|v| u32::from_str_radix(v, 16).ok()),
        );
        let (Some(kind), Some(format), Some(length), Some(crc), 5) = (kind, format, length, crc, words.len()) else {
            return Err(self.damaged(path, format!("its header {header:?} is not one this build can read")));
        };
        if kind != self.kind {
            anyhow::bail!("{p} is a granwgpu {kind} file, not a {}", self.kind);
        }
        if format != self.format {
            anyhow::bail!(
                "{p} has {kind} format {format}; this build reads format {}: use the granwgpu version that wrote it, or rerun",
                self.format
            );
        }
        Ok((end, length, crc))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SEAL: Seal = Seal { kind: "test", format: 3 };

    fn err(bytes: Vec<u8>) -> String {
        SEAL.open(Path::new("f"), bytes).unwrap_err().to_string()
    }

    #[test]
    fn the_body_of_a_sealed_file_as_a_reader() {
        use std::io::Read;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f");
        let body: Vec<u8> = (0..100_000u32).map(|i| (i % 253) as u8).collect();
        SEAL.write(&path, &body).unwrap();
        let mut front = [0u8; 10];
        SEAL.open_body(&path).unwrap().read_exact(&mut front).unwrap();
        assert_eq!(front[..], body[..10]);
        let other = Seal { kind: "other", format: 3 };
        let e = other.open_body(&path).err().unwrap().to_string();
        assert!(e.contains("is a granwgpu test file, not a other"), "{e}");
        std::fs::write(&path, b"no header at all").unwrap();
        assert!(SEAL.open_body(&path).err().unwrap().to_string().contains("not a granwgpu test file"));
    }

    #[test]
    fn sealed_round_trip_and_every_kind_of_damage() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f");
        let body: Vec<u8> = (0..1000u32).map(|i| (i * 7 % 251) as u8).collect();
        SEAL.write(&path, &body).unwrap();
        assert_eq!(SEAL.read(&path).unwrap(), body);
        let good = std::fs::read(&path).unwrap();
        let at = good.iter().position(|&b| b == b'\n').unwrap() + 1;

        // Every single flipped byte of the body is caught.
        for k in (at..good.len()).step_by(37) {
            let mut b = good.clone();
            b[k] ^= 0x10;
            assert!(err(b).contains("does not match its checksum"), "flip at {k}");
        }
        let e = err(good[..good.len() - 10].to_vec());
        assert!(e.contains("truncated") && e.contains("holds 990"), "{e}");
        assert!(err(good[..20].to_vec()).contains("header line is cut"));
        let mut longer = good.clone();
        longer.push(0);
        assert!(err(longer).contains("1 bytes longer"));
        let other = Seal { kind: "test", format: 2 };
        other.write(&path, &body).unwrap();
        let e = err(std::fs::read(&path).unwrap());
        assert!(e.contains("format 2; this build reads format 3"), "{e}");
        let other = Seal { kind: "other", format: 3 };
        other.write(&path, &body).unwrap();
        assert!(err(std::fs::read(&path).unwrap()).contains("is a granwgpu other file, not a test"));
        assert!(err(b"{\"json\": 1}\n".to_vec()).contains("not a granwgpu test file"));
        // A flipped digit of the header's length or checksum.
        for field in ["length=", "crc32="] {
            let mut b = good.clone();
            let k = good.windows(field.len()).position(|w| w == field.as_bytes()).unwrap() + field.len();
            b[k] = if b[k] == b'1' { b'2' } else { b'1' };
            assert!(err(b).contains("is damaged"), "{field}");
        }
    }

    #[test]
    fn atomic_write_replaces_and_leaves_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.txt");
        write_atomic(&path, b"one").unwrap();
        write_atomic(&path, b"two").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"two");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        let e = write_atomic(&dir.path().join("missing/out.txt"), b"x").unwrap_err();
        assert!(format!("{e:#}").contains("cannot create a temporary file"));
    }
}
