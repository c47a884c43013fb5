//! Reading MCAP files as they come from the field: one linear pass over the records, in bounded
//! memory (one record or one chunk at a time), whether or not the file has a summary section.
//!
//! Records are parsed by the `mcap` crate (`parse_record`); chunks are decompressed (zstd, lz4,
//! with a bound on the output) and their CRCs checked here. The outer record framing (opcode, u64
//! length, body) is read here rather than with the crate's linear readers because those stop at
//! the first error: a field log must yield every complete message before a truncation, skip a
//! chunk whose CRC does not match and go on, and say at which byte offset each problem is.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

use mcap::records::Record;

use crate::{Error, Result};

/// MCAP magic: `\x89MCAP0\r\n`.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Largest uncompressed chunk read, bytes. Recorders write chunks of 1 to a few MiB (rosbag2
/// 768 KiB, the mcap CLI 4 MiB); a chunk's uncompressed bytes are held while it is checked,
/// and nothing else of it is, so this bounds the memory one chunk takes.
pub const MAX_CHUNK_BYTES: u64 = 256 << 20;

/// The uncompressed records of one chunk, checked against its header: a chunk that claims
/// more than [`MAX_CHUNK_BYTES`], or whose payload decompresses to another size than its
/// `uncompressed_size` (a decompression bomb, a corrupt header), or whose CRC does not match,
/// is an error. The bytes are then walked once to check that every record parses
/// ([`chunk_walk`]) before [`chunk_walk`] delivers them: records borrow the bytes, so memory is
/// the chunk's size whatever its records are (tiny records used to cost ten times their bytes
/// as owned values).
///
/// Compressed chunks are decompressed here, reading at most one byte past the claimed size:
/// mcap 0.25's streaming chunk decompressor subtracts what it wrote from what the header
/// claimed without a check (`linear_reader.rs`), which wraps (release) or panics (debug) on a
/// bomb.
fn chunk_bytes<'d>(
    header: &mcap::records::ChunkHeader,
    data: &'d [u8],
) -> std::result::Result<std::borrow::Cow<'d, [u8]>, String> {
    use std::borrow::Cow;
    let claimed = header.uncompressed_size;
    if claimed > MAX_CHUNK_BYTES {
        return Err(format!(
            "claims {claimed} bytes uncompressed, more than the {} MiB cf-scan reads per chunk",
            MAX_CHUNK_BYTES >> 20
        ));
    }
    let bytes: Cow<'d, [u8]> = match header.compression.as_str() {
        "" => Cow::Borrowed(data),
        _ if claimed == 0 && data.is_empty() => Cow::Borrowed(data),
        c @ ("zstd" | "lz4") => {
            let mut out = Vec::with_capacity(claimed as usize);
            let r: std::io::Result<usize> = if c == "zstd" {
                zstd::stream::read::Decoder::new(data)
                    .and_then(|d| d.take(claimed + 1).read_to_end(&mut out))
            } else {
                lz4::Decoder::new(data).and_then(|d| d.take(claimed + 1).read_to_end(&mut out))
            };
            r.map_err(|e| format!("{c} payload does not decompress: {e}"))?;
            Cow::Owned(out)
        }
        other => return Err(format!("unsupported compression `{other}`")),
    };
    let size = bytes.len() as u64;
    if size > claimed {
        return Err(format!(
            "decompresses past its declared uncompressed_size of {claimed} bytes"
        ));
    }
    if size < claimed {
        return Err(format!(
            "holds {size} bytes uncompressed, its header says {claimed} (uncompressed_size)"
        ));
    }
    // A CRC of 0 means none was written (MCAP spec).
    if header.uncompressed_crc != 0 {
        let crc = crc32fast::hash(&bytes);
        if crc != header.uncompressed_crc {
            return Err(format!(
                "CRC 0x{crc:08x} of its uncompressed records, the header says 0x{:08x}",
                header.uncompressed_crc
            ));
        }
    }
    Ok(bytes)
}

/// Walks the records of a chunk's uncompressed bytes, handing each to `each` (borrowed).
fn chunk_walk<'b>(
    mut b: &'b [u8],
    each: &mut dyn FnMut(Record<'b>) -> Result<()>,
) -> std::result::Result<Result<()>, String> {
    let mut at = 0usize;
    while !b.is_empty() {
        if b.len() < 9 {
            return Err(format!("{} stray bytes after the last record", b.len()));
        }
        let op = b[0];
        let len = u64::from_le_bytes(b[1..9].try_into().expect("8 bytes"));
        let body = usize::try_from(len)
            .ok()
            .and_then(|n| b.get(9..9usize.checked_add(n)?))
            .ok_or_else(|| {
                format!(
                    "record at offset {at} of the chunk (opcode 0x{op:02x}) claims {len} bytes, {} are left",
                    b.len() - 9
                )
            })?;
        let rec = mcap::parse_record(op, body).map_err(|e| {
            format!("record at offset {at} of the chunk (opcode 0x{op:02x}) does not parse: {e}")
        })?;
        if let Err(e) = each(rec) {
            return Ok(Err(e));
        }
        at += 9 + body.len();
        b = &b[9 + body.len()..];
    }
    Ok(Ok(()))
}

/// A channel as declared in the file.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ChannelInfo {
    pub id: u16,
    pub topic: String,
    pub message_encoding: String,
    pub schema_id: u16,
    pub schema_name: String,
    pub schema_encoding: String,
    pub message_count: u64,
}

/// A schema as declared in the file.
#[derive(Debug, Clone, PartialEq)]
pub struct SchemaInfo {
    pub id: u16,
    pub name: String,
    pub encoding: String,
    pub data: Vec<u8>,
}

/// What one pass over a file found.
#[derive(Debug, Clone, Default)]
pub struct FileInfo {
    pub message_count: u64,
    /// Smallest and largest message log time, ns.
    pub start_time_ns: Option<u64>,
    pub end_time_ns: Option<u64>,
    pub channels: BTreeMap<u16, ChannelInfo>,
    pub schemas: BTreeMap<u16, SchemaInfo>,
    /// Attachment names.
    pub attachments: Vec<String>,
    /// Metadata record names.
    pub metadata: Vec<String>,
    /// Metadata records (name and key/value pairs), in file order.
    pub metadata_records: Vec<(String, BTreeMap<String, String>)>,
    pub chunks: u64,
    /// Compression names of the chunks seen.
    pub compressions: Vec<String>,
    pub has_summary: bool,
    /// The file ended before its footer and closing magic.
    pub truncated: bool,
    /// Problems that did not stop the read (truncation, skipped chunks), each naming the offset.
    pub warnings: Vec<String>,
}

/// One message handed to the caller.
#[derive(Debug)]
pub struct MessageRef<'a> {
    pub channel: &'a ChannelInfo,
    pub schema: Option<&'a SchemaInfo>,
    pub log_time: u64,
    pub data: &'a [u8],
    /// The metadata records read so far (name, key/values).
    pub metadata: &'a [(String, BTreeMap<String, String>)],
}

/// Reads `path` and calls `on_message` for every message, in file order.
///
/// Errors: the file cannot be opened, is empty or is not MCAP (bad magic); with `strict`, also a
/// chunk whose CRC does not match or that does not decompress. A truncated file is not an error:
/// every complete message before the cut is delivered and `truncated` is set, with a warning.
pub fn read_mcap(
    path: &Path,
    strict: bool,
    on_message: &mut dyn FnMut(&MessageRef) -> Result<()>,
) -> Result<FileInfo> {
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    let size = file.metadata().map_err(|e| Error::io(path, e))?.len();
    let mut r = BufReader::with_capacity(1 << 20, file);
    let mut info = FileInfo::default();
    let mut magic = [0u8; 8];
    let got = read_full(&mut r, &mut magic).map_err(|e| Error::io(path, e))?;
    if got == 0 {
        return Err(Error::input(path, "empty file, not an MCAP log"));
    }
    if got < 8 || &magic != MAGIC {
        return Err(Error::input(
            path,
            "not an MCAP file (the file does not start with the MCAP magic bytes)",
        ));
    }
    let mut offset = 8u64;
    let mut body = Vec::new();
    let mut in_summary = false;
    loop {
        let mut head = [0u8; 9];
        let n = read_full(&mut r, &mut head).map_err(|e| Error::io(path, e))?;
        if n == 0 {
            info.truncated = true;
            info.warnings.push(format!(
                "truncated at byte {offset} (no footer): {} complete messages read before the cut",
                info.message_count
            ));
            break;
        }
        if n < 9 {
            // Perhaps the closing magic, or a record cut inside its header.
            if n == 8 && head[..8] == MAGIC[..] {
                break;
            }
            info.truncated = true;
            info.warnings.push(format!(
                "truncated inside the record header at byte {offset}: {} complete messages read before the cut",
                info.message_count
            ));
            break;
        }
        let op = head[0];
        let len = u64::from_le_bytes(head[1..9].try_into().expect("8 bytes"));
        if len > size.saturating_sub(offset + 9) {
            info.truncated = true;
            info.warnings.push(format!(
                "truncated in the record at byte {offset} (opcode 0x{op:02x}, {len} bytes declared, {} left): {} complete messages read before the cut",
                size.saturating_sub(offset + 9),
                info.message_count
            ));
            break;
        }
        body.clear();
        body.resize(len as usize, 0);
        r.read_exact(&mut body).map_err(|e| Error::io(path, e))?;
        let rec_offset = offset;
        offset += 9 + len;
        let rec = match mcap::parse_record(op, &body) {
            Ok(rec) => rec,
            Err(e) => {
                let msg =
                    format!("record at byte {rec_offset} (opcode 0x{op:02x}) does not parse: {e}");
                if strict {
                    return Err(Error::input(path, msg));
                }
                info.warnings.push(format!("{msg}; skipped"));
                continue;
            }
        };
        match rec {
            Record::Footer(_) => {
                let mut end = [0u8; 8];
                let n = read_full(&mut r, &mut end).map_err(|e| Error::io(path, e))?;
                if n < 8 || &end != MAGIC {
                    // Every record is there; only the closing magic is cut or wrong.
                    info.truncated = true;
                    info.warnings.push(format!(
                        "truncated after the footer at byte {offset}: the closing magic is missing ({} messages read)",
                        info.message_count
                    ));
                }
                break;
            }
            Record::DataEnd(_) => in_summary = true,
            Record::Chunk { header, data } => {
                info.chunks += 1;
                if !info.compressions.contains(&header.compression) {
                    info.compressions.push(header.compression.clone());
                }
                // Validate the whole chunk before delivering any of its messages.
                // Checked whole (size, CRC, every record parses) before any of its messages is
                // delivered.
                let checked = chunk_bytes(&header, &data).and_then(|bytes| {
                    chunk_walk(&bytes, &mut |_| Ok(()))?.ok();
                    Ok(bytes)
                });
                match checked {
                    Ok(bytes) => {
                        match chunk_walk(&bytes, &mut |rec| {
                            handle(rec, &mut info, in_summary, on_message)
                        }) {
                            Ok(delivered) => delivered?,
                            // Not reached: the same records parsed in the check.
                            Err(e) => {
                                return Err(Error::input(
                                    path,
                                    format!("chunk at byte {rec_offset}: {e}"),
                                ));
                            }
                        }
                    }
                    Err(e) => {
                        let msg = format!("chunk at byte {rec_offset}: {e}");
                        if strict {
                            return Err(Error::input(path, msg));
                        }
                        info.warnings.push(format!("{msg}; chunk skipped"));
                    }
                }
            }
            other => handle(other, &mut info, in_summary, on_message)?,
        }
    }
    Ok(info)
}

fn handle(
    rec: Record<'_>,
    info: &mut FileInfo,
    in_summary: bool,
    on_message: &mut dyn FnMut(&MessageRef) -> Result<()>,
) -> Result<()> {
    match rec {
        Record::Schema { header, data } => {
            info.schemas.entry(header.id).or_insert(SchemaInfo {
                id: header.id,
                name: header.name.clone(),
                encoding: header.encoding.clone(),
                data: data.into_owned(),
            });
            // A channel declared before its schema (only possible in the summary) picks it up.
            for c in info.channels.values_mut() {
                if c.schema_id == header.id && c.schema_name.is_empty() {
                    c.schema_name = header.name.clone();
                    c.schema_encoding = header.encoding.clone();
                }
            }
        }
        Record::Channel(c) => {
            let (sn, se) = info
                .schemas
                .get(&c.schema_id)
                .map(|s| (s.name.clone(), s.encoding.clone()))
                .unwrap_or_default();
            info.channels.entry(c.id).or_insert(ChannelInfo {
                id: c.id,
                topic: c.topic,
                message_encoding: c.message_encoding,
                schema_id: c.schema_id,
                schema_name: sn,
                schema_encoding: se,
                message_count: 0,
            });
        }
        Record::Message { header, data } => {
            if in_summary {
                return Ok(());
            }
            info.message_count += 1;
            let t = header.log_time;
            info.start_time_ns = Some(info.start_time_ns.map_or(t, |s| s.min(t)));
            info.end_time_ns = Some(info.end_time_ns.map_or(t, |s| s.max(t)));
            match info.channels.get_mut(&header.channel_id) {
                Some(c) => {
                    c.message_count += 1;
                    let c = info.channels.get(&header.channel_id).expect("present");
                    let schema = info.schemas.get(&c.schema_id);
                    on_message(&MessageRef {
                        channel: c,
                        schema,
                        log_time: t,
                        data: &data,
                        metadata: &info.metadata_records,
                    })?;
                }
                None => {
                    if info.warnings.len() < 100 {
                        info.warnings.push(format!(
                            "message on undeclared channel {} skipped",
                            header.channel_id
                        ));
                    }
                }
            }
        }
        Record::Attachment { header, .. } if !in_summary => info.attachments.push(header.name),
        Record::Metadata(m) if !in_summary => {
            info.metadata.push(m.name.clone());
            info.metadata_records.push((m.name, m.metadata));
        }
        Record::Statistics(_)
        | Record::ChunkIndex(_)
        | Record::AttachmentIndex(_)
        | Record::MetadataIndex(_)
        | Record::SummaryOffset(_) => info.has_summary = true,
        _ => {}
    }
    Ok(())
}

/// Reads until `buf` is full or the input ends; returns the bytes read.
fn read_full(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

#[cfg(test)]
mod bomb_tests {
    use super::*;

    /// An MCAP file with one zstd chunk of `zeros` bytes of zeros that claims
    /// `claimed` bytes uncompressed.
    fn bomb(zeros: usize, claimed: u64) -> Vec<u8> {
        let z = zstd::encode_all(std::io::repeat(0).take(zeros as u64), 3).unwrap();
        let s = |b: &[u8]| [&(b.len() as u32).to_le_bytes()[..], b].concat();
        let r = |op: u8, b: &[u8]| [&[op][..], &(b.len() as u64).to_le_bytes(), b].concat();
        let mut chunk = Vec::new();
        for x in [0u64, 0, claimed] {
            chunk.extend_from_slice(&x.to_le_bytes());
        }
        chunk.extend_from_slice(&0u32.to_le_bytes());
        chunk.extend(s(b"zstd"));
        chunk.extend_from_slice(&(z.len() as u64).to_le_bytes());
        chunk.extend(z);
        let mut f = MAGIC.to_vec();
        f.extend(r(0x01, &[s(b""), s(b"")].concat()));
        f.extend(r(0x06, &chunk));
        f.extend(r(0x0f, &0u32.to_le_bytes()));
        f.extend(r(0x02, &[0u8; 20]));
        f.extend_from_slice(MAGIC);
        f
    }

    /// A chunk that decompresses far past its declared size, or claims more than cf-scan reads
    /// per chunk, is an error naming the chunk (strict) or a skipped chunk (lenient), found
    /// after at most its claimed size: 64 MiB of zeros claimed as 1000 bytes used to be held as
    /// seven million empty records.
    #[test]
    fn decompression_bombs_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        for (zeros, claimed, why) in [
            (
                64 << 20,
                1000,
                "decompresses past its declared uncompressed_size of 1000",
            ),
            (1 << 10, 1 << 60, "more than the 256 MiB"),
            (
                1 << 10,
                5000,
                "holds 1024 bytes uncompressed, its header says 5000",
            ),
        ] {
            let p = dir.path().join("bomb.mcap");
            std::fs::write(&p, bomb(zeros, claimed)).unwrap();
            let e = read_mcap(&p, true, &mut |_| Ok(()))
                .unwrap_err()
                .to_string();
            assert!(e.contains("bomb.mcap") && e.contains(why), "{e}");
            let info = read_mcap(&p, false, &mut |_| Ok(())).unwrap();
            assert!(
                info.warnings
                    .iter()
                    .any(|w| w.contains(why) && w.contains("skipped")),
                "{:?}",
                info.warnings
            );
        }
    }
}
