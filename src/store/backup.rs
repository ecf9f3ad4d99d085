//! Backups of the embedded store: a snapshot of every tree as one stream,
//! taken while the service runs ([`super::sled_store::SledStore::snapshot`]
//! holds the store's write lock while it reads, so the snapshot is one
//! state: every batch acknowledged before it began, nothing half written),
//! kept as a directory of two files, and made into a new store by
//! [`super::sled_store::SledStore::restore`].
//!
//! The stream is [`MAGIC`], then frames of a kind byte, a big-endian `u32`
//! length and that many bytes: `H` the header (JSON: schema version, the
//! travd that took it, when), then per tree `T` its name and `E` each
//! entry (a `u32` key length, the key, the value), and last `Z` the count
//! of entries per tree (JSON), so a cut-off stream is told from a whole
//! one.

use std::io::{Read, Write};
use std::path::Path;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::{StoreError, StoreResult};

/// The stream's first bytes: its format and version.
pub const MAGIC: &[u8; 8] = b"TRAVDSN1";
/// The stream's file in a backup directory.
pub const STREAM_FILE: &str = "store.bin";
/// The manifest's file in a backup directory.
pub const MANIFEST_FILE: &str = "manifest.json";
/// The manifest's `format`.
pub const FORMAT: &str = "travd-sled-snapshot-1";

/// Larger frames are refused as corrupt (a record is far smaller).
const MAX_FRAME: u32 = 1 << 30;

/// What a snapshot says of itself first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SnapshotHeader {
    /// The store's schema version when it was taken.
    pub schema_version: u32,
    /// The travd that took it.
    pub travd_version: String,
    /// When, Unix seconds.
    pub taken_unix_s: f64,
}

/// How many entries one tree holds in a snapshot.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct TreeCount {
    /// The tree's name.
    pub tree: String,
    /// Its entries.
    pub entries: u64,
}

/// A backup directory's `manifest.json`: what the stream holds and its
/// checksum.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// [`FORMAT`].
    pub format: String,
    /// The stream's header.
    #[serde(flatten)]
    pub header: SnapshotHeader,
    /// Entries per tree.
    pub trees: Vec<TreeCount>,
    /// The stream's size.
    pub bytes: u64,
    /// The stream's SHA-256, hex.
    pub sha256: String,
}

impl Manifest {
    /// Entries in every tree.
    pub fn entries(&self) -> u64 {
        self.trees.iter().map(|t| t.entries).sum()
    }
}

/// Writes a snapshot stream.
pub struct SnapshotWriter<W: Write> {
    out: W,
    counts: Vec<TreeCount>,
}

fn io(e: std::io::Error) -> StoreError {
    StoreError::Backend(format!("writing the snapshot: {e}"))
}

fn frame(out: &mut impl Write, kind: u8, parts: &[&[u8]]) -> std::io::Result<()> {
    let len: usize = parts.iter().map(|p| p.len()).sum();
    out.write_all(&[kind])?;
    out.write_all(&(len as u32).to_be_bytes())?;
    for part in parts {
        out.write_all(part)?;
    }
    Ok(())
}

impl<W: Write> SnapshotWriter<W> {
    /// Starts a stream on `out` with `header`.
    pub fn start(mut out: W, header: &SnapshotHeader) -> StoreResult<Self> {
        out.write_all(MAGIC).map_err(io)?;
        let json = serde_json::to_vec(header).map_err(|e| StoreError::Backend(e.to_string()))?;
        frame(&mut out, b'H', &[&json]).map_err(io)?;
        Ok(Self {
            out,
            counts: Vec::new(),
        })
    }

    /// Starts the next tree.
    pub fn tree(&mut self, name: &[u8]) -> StoreResult<()> {
        self.counts.push(TreeCount {
            tree: String::from_utf8_lossy(name).into_owned(),
            entries: 0,
        });
        frame(&mut self.out, b'T', &[name]).map_err(io)
    }

    /// One entry of the current tree.
    pub fn entry(&mut self, key: &[u8], value: &[u8]) -> StoreResult<()> {
        let Some(current) = self.counts.last_mut() else {
            return Err(StoreError::Backend("an entry before any tree".into()));
        };
        current.entries += 1;
        let key_len = (key.len() as u32).to_be_bytes();
        frame(&mut self.out, b'E', &[&key_len, key, value]).map_err(io)
    }

    /// Ends the stream with its counts; what it holds, per tree.
    pub fn finish(mut self) -> StoreResult<Vec<TreeCount>> {
        let json =
            serde_json::to_vec(&self.counts).map_err(|e| StoreError::Backend(e.to_string()))?;
        frame(&mut self.out, b'Z', &[&json]).map_err(io)?;
        self.out.flush().map_err(io)?;
        Ok(self.counts)
    }
}

/// One item of a snapshot as it is read.
pub enum Item<'a> {
    /// The next tree begins.
    Tree(&'a [u8]),
    /// An entry of the current tree.
    Entry(&'a [u8], &'a [u8]),
}

fn corrupt(reason: impl Into<String>) -> StoreError {
    StoreError::Corrupt {
        tree: "snapshot",
        reason: reason.into(),
    }
}

/// Reads a whole snapshot stream, handing each tree and entry to `visit`;
/// its header and counts. A stream cut short, with a frame of an unknown
/// kind or with counts that do not match what it held is refused.
pub fn read_snapshot(
    mut input: impl Read,
    mut visit: impl FnMut(Item<'_>) -> StoreResult<()>,
) -> StoreResult<(SnapshotHeader, Vec<TreeCount>)> {
    let mut magic = [0u8; 8];
    input
        .read_exact(&mut magic)
        .map_err(|e| corrupt(format!("no snapshot header: {e}")))?;
    if &magic != MAGIC {
        return Err(corrupt("not a travd snapshot (or of another format)"));
    }
    let mut header: Option<SnapshotHeader> = None;
    let mut seen: Vec<TreeCount> = Vec::new();
    let mut payload = Vec::new();
    loop {
        let mut head = [0u8; 5];
        input
            .read_exact(&mut head)
            .map_err(|_| corrupt("the snapshot ends before its last frame: it was cut short"))?;
        let len = u32::from_be_bytes([head[1], head[2], head[3], head[4]]);
        if len > MAX_FRAME {
            return Err(corrupt(format!("a frame of {len} bytes")));
        }
        payload.resize(len as usize, 0);
        input
            .read_exact(&mut payload)
            .map_err(|_| corrupt("the snapshot ends inside a frame: it was cut short"))?;
        match (head[0], &header) {
            (b'H', None) => {
                header = Some(
                    serde_json::from_slice(&payload)
                        .map_err(|e| corrupt(format!("header: {e}")))?,
                );
            }
            (b'T', Some(_)) => {
                seen.push(TreeCount {
                    tree: String::from_utf8_lossy(&payload).into_owned(),
                    entries: 0,
                });
                visit(Item::Tree(&payload))?;
            }
            (b'E', Some(_)) => {
                let Some(current) = seen.last_mut() else {
                    return Err(corrupt("an entry before any tree"));
                };
                current.entries += 1;
                let key_len = payload
                    .get(..4)
                    .map(|b| u32::from_be_bytes([b[0], b[1], b[2], b[3]]) as usize)
                    .filter(|&k| 4 + k <= payload.len())
                    .ok_or_else(|| corrupt("an entry shorter than its key"))?;
                visit(Item::Entry(
                    &payload[4..4 + key_len],
                    &payload[4 + key_len..],
                ))?;
            }
            (b'Z', Some(h)) => {
                let counts: Vec<TreeCount> = serde_json::from_slice(&payload)
                    .map_err(|e| corrupt(format!("counts: {e}")))?;
                if counts != seen {
                    return Err(corrupt("its counts do not match what it holds"));
                }
                let mut rest = [0u8; 1];
                if input.read(&mut rest).map_err(|e| corrupt(e.to_string()))? != 0 {
                    return Err(corrupt("bytes after its last frame"));
                }
                return Ok((h.clone(), counts));
            }
            (kind, _) => {
                return Err(corrupt(format!(
                    "an unexpected frame {:?}",
                    char::from(kind)
                )));
            }
        }
    }
}

/// Writes a backup directory `dir` (made; it must not exist or be empty)
/// from a snapshot stream read from `stream`: the stream as
/// [`STREAM_FILE`], checked whole, then [`MANIFEST_FILE`], both synced to
/// disk. A stream that does not check out leaves no manifest, so it is
/// never restored.
pub fn write_backup_dir(dir: &Path, mut stream: impl Read) -> StoreResult<Manifest> {
    let fail = |what: &str, e: std::io::Error| {
        StoreError::Backend(format!("{what} {}: {e}", dir.display()))
    };
    if dir.exists() {
        let mut entries = std::fs::read_dir(dir).map_err(|e| fail("reading", e))?;
        if entries.next().is_some() {
            return Err(StoreError::Backend(format!(
                "{} is not empty: a backup goes into a new directory",
                dir.display()
            )));
        }
    }
    std::fs::create_dir_all(dir).map_err(|e| fail("creating", e))?;
    let path = dir.join(STREAM_FILE);
    let mut file = std::fs::File::create(&path).map_err(|e| fail("creating a file in", e))?;
    let mut hasher = Sha256::new();
    let mut bytes = 0u64;
    let mut chunk = vec![0u8; 1 << 16];
    loop {
        let n = stream
            .read(&mut chunk)
            .map_err(|e| StoreError::Unavailable(format!("the snapshot stream broke: {e}")))?;
        if n == 0 {
            break;
        }
        hasher.update(&chunk[..n]);
        file.write_all(&chunk[..n])
            .map_err(|e| fail("writing to", e))?;
        bytes += n as u64;
    }
    file.sync_all().map_err(|e| fail("syncing", e))?;
    drop(file);
    let reread = std::fs::File::open(&path).map_err(|e| fail("reading", e))?;
    let (header, trees) = read_snapshot(std::io::BufReader::new(reread), |_| Ok(()))?;
    let manifest = Manifest {
        format: FORMAT.to_string(),
        header,
        trees,
        bytes,
        sha256: hex(&hasher.finalize()),
    };
    let json =
        serde_json::to_vec_pretty(&manifest).map_err(|e| StoreError::Backend(e.to_string()))?;
    let manifest_path = dir.join(MANIFEST_FILE);
    let mut out = std::fs::File::create(&manifest_path).map_err(|e| fail("writing to", e))?;
    out.write_all(&json).map_err(|e| fail("writing to", e))?;
    out.sync_all().map_err(|e| fail("syncing", e))?;
    Ok(manifest)
}

/// A backup directory's manifest, with its stream checked against it
/// (size and SHA-256).
pub fn checked_manifest(dir: &Path) -> StoreResult<Manifest> {
    let manifest_path = dir.join(MANIFEST_FILE);
    let text = std::fs::read(&manifest_path).map_err(|e| {
        StoreError::Backend(format!(
            "{} is not a backup (no readable {MANIFEST_FILE}: {e})",
            dir.display()
        ))
    })?;
    let manifest: Manifest = serde_json::from_slice(&text)
        .map_err(|e| corrupt(format!("{}: {e}", manifest_path.display())))?;
    if manifest.format != FORMAT {
        return Err(corrupt(format!(
            "{} is a backup of format {:?}; this travd reads {FORMAT:?}",
            dir.display(),
            manifest.format
        )));
    }
    let mut file = std::fs::File::open(dir.join(STREAM_FILE))
        .map_err(|e| StoreError::Backend(format!("{}: {e}", dir.join(STREAM_FILE).display())))?;
    let mut hasher = Sha256::new();
    let bytes = std::io::copy(&mut file, &mut hasher)
        .map_err(|e| StoreError::Backend(format!("reading the backup: {e}")))?;
    let sha256 = hex(&hasher.finalize());
    if bytes != manifest.bytes || sha256 != manifest.sha256 {
        return Err(corrupt(format!(
            "{} does not match its manifest ({bytes} bytes, SHA-256 {sha256}; the manifest says {} bytes, {})",
            dir.join(STREAM_FILE).display(),
            manifest.bytes,
            manifest.sha256
        )));
    }
    Ok(manifest)
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> SnapshotHeader {
        SnapshotHeader {
            schema_version: 3,
            travd_version: "0.0.0".into(),
            taken_unix_s: 1.5,
        }
    }

    fn stream() -> Vec<u8> {
        let mut out = Vec::new();
        let mut w = SnapshotWriter::start(&mut out, &header()).unwrap();
        w.tree(b"missions").unwrap();
        w.entry(b"m1", b"{}").unwrap();
        w.entry(b"m2", b"").unwrap();
        w.tree(b"meta").unwrap();
        let counts = w.finish().unwrap();
        assert_eq!(counts[0].entries, 2);
        out
    }

    #[test]
    fn a_snapshot_reads_back_as_written_and_a_cut_or_altered_one_is_refused() {
        let bytes = stream();
        let mut items = Vec::new();
        let (h, counts) = read_snapshot(&bytes[..], |item| {
            items.push(match item {
                Item::Tree(name) => format!("T {}", String::from_utf8_lossy(name)),
                Item::Entry(k, v) => format!(
                    "E {}={}",
                    String::from_utf8_lossy(k),
                    String::from_utf8_lossy(v)
                ),
            });
            Ok(())
        })
        .unwrap();
        assert_eq!(h, header());
        assert_eq!(items, ["T missions", "E m1={}", "E m2=", "T meta"]);
        assert_eq!(
            counts,
            [
                TreeCount {
                    tree: "missions".into(),
                    entries: 2
                },
                TreeCount {
                    tree: "meta".into(),
                    entries: 0
                }
            ]
        );
        for cut in [8, 20, bytes.len() - 1] {
            let e = read_snapshot(&bytes[..cut], |_| Ok(())).unwrap_err();
            assert!(e.to_string().contains("cut short"), "{cut}: {e}");
        }
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(read_snapshot(&longer[..], |_| Ok(())).is_err());
        let mut other = bytes;
        other[0] = b'X';
        assert!(read_snapshot(&other[..], |_| Ok(())).is_err());
    }

    #[test]
    fn a_backup_directory_keeps_its_checksum_and_refuses_a_changed_stream() {
        let dir = std::env::temp_dir().join(format!("travd-backup-unit-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let manifest = write_backup_dir(&dir, &stream()[..]).unwrap();
        assert_eq!(manifest.entries(), 2);
        assert_eq!(checked_manifest(&dir).unwrap(), manifest);
        let again = write_backup_dir(&dir, &stream()[..]).unwrap_err();
        assert!(again.to_string().contains("not empty"), "{again}");
        let path = dir.join(STREAM_FILE);
        let mut bytes = std::fs::read(&path).unwrap();
        let last = bytes.len() - 3;
        bytes[last] ^= 1;
        std::fs::write(&path, bytes).unwrap();
        let changed = checked_manifest(&dir).unwrap_err();
        assert!(changed.to_string().contains("does not match"), "{changed}");
        std::fs::remove_dir_all(&dir).unwrap();
        // A stream cut short leaves no manifest behind.
        let cut = stream();
        assert!(write_backup_dir(&dir, &cut[..cut.len() - 2]).is_err());
        assert!(!dir.join(MANIFEST_FILE).exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
