//! MCAP, read natively with the `mcap` crate: profiles `ros2` (schemas `ros2msg`, messages `cdr`) and
//! `ros1` (`ros1msg`, `ros1`); zstd, lz4 and uncompressed chunks; indexed files (a summary with
//! statistics and chunk indexes) and unindexed ones (read by a linear scan).
//!
//! A file that ends early (a recorder that crashed: no summary, no footer, no end magic, maybe a partial
//! record) is read up to its last complete record: [`damage`] finds that point, every message before it
//! is recovered, and the loss is reported ([`Damage::note`]) instead of failing the file.
//!
//! The schemas are not parsed: satdata decodes the message types it knows by name, so a schema that other
//! tools fail to parse (service events, IDL) does not stop a file from being inspected or ingested.
//!
//! Passes over a file. An indexed read with a window uses the summary (footer, chunk indexes) and then
//! only the chunks it needs. The linear read (`scan`) makes two passes, and needs both:
//! - the first walks the top-level records only (no chunk is decompressed) and checks the
//!   `uncompressed_size` every chunk header claims against the memory budget;
//! - the second reads every record, chunks unpacked, with record lengths bounded.
//!
//! One pass cannot give the same errors: the bounded reader of the `mcap` crate
//! (`sans_io::LinearReader`) unpacks chunks without showing their headers, so a lying
//! `uncompressed_size` would surface as some other decompression error (or none), and a file with a bad
//! record before a chunk that claims too much would report the bad record, where two passes report the
//! claim first, before anything is decompressed. The first pass reads only the record headers of the
//! mapped file (no decompression, no copy).

use std::borrow::Cow;
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::Path;
use std::sync::Arc;

use mcap::records::Record;

use super::container::{FileInfo, RawMessage, ReadRequest, ReadResult};
use super::decode::Encoding;
use crate::sources::SourceError;

/// A read-only memory map of `path`.
fn map(path: &Path) -> Result<memmap2::Mmap, SourceError> {
    let file = std::fs::File::open(path).map_err(SourceError::io(path))?;
    // SAFETY: the map is read-only and private to this process; satdata never writes recordings it reads.
    // A file truncated by another process while mapped would fault, as with any memory-mapped reader.
    unsafe { memmap2::Mmap::map(&file) }.map_err(SourceError::io(path))
}

fn mcap_error(path: &Path, what: &str, e: mcap::McapError) -> SourceError {
    SourceError::format(path, format!("MCAP {what}: {e}"))
}

/// Channel id -> (topic, schema name, message encoding).
type Channels = HashMap<u16, (Arc<str>, String, String)>;

/// Where a file that does not end with the MCAP end magic stops being readable.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Damage {
    /// Bytes of the file.
    pub len: usize,
    /// Bytes up to the end of the last complete top-level record (the rest is lost).
    pub readable: usize,
}

impl Damage {
    /// A one-line warning for the summary: what was lost and how to rebuild the index.
    pub fn note(&self, path: &Path, recovered: u64) -> String {
        format!(
            "{}: MCAP truncated (no end magic, summary or footer: the recorder did not finish it):              recovered {recovered} messages from the first {} of {} bytes; the last {} bytes (a partial              record, and any message in it) are lost. `mcap recover` rewrites such a file with an index",
            path.display(),
            self.readable,
            self.len,
            self.len - self.readable
        )
    }
}

/// None for a file that ends with the end magic; otherwise where its last complete top-level record ends
/// (records are opcode u8, length u64 little-endian, body).
pub fn damage(buf: &[u8]) -> Option<Damage> {
    let magic = mcap::MAGIC.len();
    if buf.len() >= 2 * magic && buf.ends_with(mcap::MAGIC) {
        return None;
    }
    let mut pos = magic.min(buf.len());
    while let Some(head) = buf.get(pos..pos + 9) {
        let mut len = [0u8; 8];
        len.copy_from_slice(&head[1..9]);
        let end = usize::try_from(u64::from_le_bytes(len))
            .ok()
            .and_then(|l| (pos + 9).checked_add(l));
        match end {
            Some(end) if end <= buf.len() => pos = end,
            _ => break,
        }
    }
    Some(Damage {
        len: buf.len(),
        readable: pos,
    })
}

/// The damage of the MCAP file at `path`, as a warning naming how many messages were recovered.
pub(crate) fn damage_note(path: &Path) -> Result<Option<String>, SourceError> {
    let buf = map(path)?;
    let Some(d) = damage(&buf) else {
        return Ok(None);
    };
    let mut n = 0u64;
    scan(path, &buf, |_, _, _, _| {
        n += 1;
        Ok(())
    })?;
    Ok(Some(d.note(path, n)))
}

/// The profile of the header record.
fn profile(buf: &[u8]) -> Option<String> {
    mcap::read::LinearReader::new(buf)
        .ok()?
        .next()
        .and_then(|r| match r {
            Ok(Record::Header(h)) => Some(h.profile),
            _ => None,
        })
}

/// Topics, counts and time range of one MCAP file (from its summary statistics when it has them).
pub(crate) fn info(path: &Path) -> Result<FileInfo, SourceError> {
    guard(path, || info_unguarded(path))
}

fn info_unguarded(path: &Path) -> Result<FileInfo, SourceError> {
    let buf = map(path)?;
    let mut out = FileInfo {
        profile: profile(&buf),
        ..FileInfo::default()
    };
    if let Ok(Some(summary)) = mcap::Summary::read(&buf)
        && let Some(stats) = &summary.stats
    {
        out.indexed = true;
        out.messages = stats.message_count;
        if stats.message_count > 0 {
            out.start_ns = Some(stats.message_start_time);
            out.end_ns = Some(stats.message_end_time);
        }
        for (id, ch) in &summary.channels {
            let ty = ch
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default();
            let n = stats.channel_message_counts.get(id).copied().unwrap_or(0);
            let e = out
                .topics
                .entry((ch.topic.clone(), ty, ch.message_encoding.clone()))
                .or_insert((0, 0));
            e.0 += n;
            e.1 += 1;
        }
        out.compression = summary
            .chunk_indexes
            .iter()
            .map(|c| compression_name(&c.compression))
            .collect();
        return Ok(out);
    }
    // No summary (or no statistics): scan every record.
    let mut counts: BTreeMap<u16, u64> = BTreeMap::new();
    let channels = scan(path, &buf, |_, ch, log_time, _| {
        *counts.entry(ch).or_insert(0) += 1;
        out.messages += 1;
        out.start_ns = Some(out.start_ns.map_or(log_time, |s| s.min(log_time)));
        out.end_ns = Some(out.end_ns.map_or(log_time, |s| s.max(log_time)));
        Ok(())
    })?;
    if let Some(d) = damage(&buf) {
        out.notes.push(d.note(path, out.messages));
    }
    for (id, (topic, ty, enc)) in &channels {
        let e = out
            .topics
            .entry((topic.to_string(), ty.clone(), enc.clone()))
            .or_insert((0, 0));
        e.0 += counts.get(id).copied().unwrap_or(0);
        e.1 += 1;
    }
    out.compression = chunk_compressions(&buf);
    Ok(out)
}

fn compression_name(c: &str) -> String {
    if c.is_empty() {
        "none".into()
    } else {
        c.to_string()
    }
}

fn chunk_compressions(buf: &[u8]) -> BTreeSet<String> {
    let (buf, options) = match damage(buf) {
        Some(d) => (
            &buf[..d.readable],
            enumset::EnumSet::only(mcap::read::Options::IgnoreEndMagic),
        ),
        None => (buf, enumset::EnumSet::empty()),
    };
    let Ok(reader) = mcap::read::LinearReader::new_with_options(buf, options) else {
        return BTreeSet::new();
    };
    // A reader error repeats forever: stop at the first one.
    reader
        .map_while(Result::ok)
        .filter_map(|r| match r {
            Record::Chunk { header, .. } => Some(compression_name(&header.compression)),
            _ => None,
        })
        .collect()
}

/// Checks the uncompressed size every chunk header claims against the memory budget before a chunk is
/// decompressed (the crate sizes its output buffer from it). Records that do not parse are left for the
/// reading pass to report.
fn check_chunk_sizes(path: &Path, buf: &[u8]) -> Result<(), SourceError> {
    let Ok(reader) = mcap::read::LinearReader::new(buf) else {
        return Ok(());
    };
    for record in reader {
        match record {
            Ok(Record::Chunk { header, .. }) => {
                crate::limits::check_budget(
                    path,
                    "chunk uncompressed_size",
                    header.uncompressed_size,
                )
                .map_err(|e| SourceError::format(path, e.to_string()))?;
            }
            Ok(_) => {}
            Err(_) => break,
        }
    }
    Ok(())
}

/// Every record of a file, chunks unpacked (what `mcap::read::ChunkFlattener` yields), with the record and
/// chunk sizes limited to the memory budget: the flattener sizes its buffers from lengths in the file
/// without a limit.
struct BoundedRecords<'a> {
    buf: &'a [u8],
    reader: mcap::sans_io::LinearReader,
}

impl<'a> BoundedRecords<'a> {
    fn new(buf: &'a [u8], skip_end_magic: bool) -> Self {
        let limit = usize::try_from(crate::limits::memory_budget()).unwrap_or(usize::MAX);
        BoundedRecords {
            buf,
            reader: mcap::sans_io::LinearReader::new_with_options(
                mcap::sans_io::LinearReaderOptions::default()
                    .with_record_length_limit(limit)
                    .with_skip_end_magic(skip_end_magic),
            ),
        }
    }
}

impl Iterator for BoundedRecords<'_> {
    type Item = Result<Record<'static>, mcap::McapError>;

    fn next(&mut self) -> Option<Self::Item> {
        while let Some(event) = self.reader.next_event() {
            match event {
                Ok(mcap::sans_io::LinearReadEvent::ReadRequest(need)) => {
                    let len = need.min(self.buf.len());
                    self.reader.insert(len).copy_from_slice(&self.buf[..len]);
                    self.reader.notify_read(len);
                    self.buf = &self.buf[len..];
                }
                Ok(mcap::sans_io::LinearReadEvent::Record { data, opcode }) => {
                    return Some(mcap::parse_record(opcode, data).map(|r| r.into_owned()));
                }
                Err(e) => return Some(Err(e)),
            }
        }
        None
    }
}

/// Why a message of an MCAP file cannot be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MessageError {
    /// The message's channel record did not come before it.
    #[error("a message refers to channel {0}, which was not declared before it")]
    UndeclaredChannel(u16),
}

/// Reads every record (inside chunks too), calling `on_message(channels so far, channel, log_time, data)`
/// for each message; returns the channels. A file without its end (see [`damage`]) is read up to its last
/// complete record; a corrupt record before that is an error that says how far it got.
fn scan(
    path: &Path,
    buf: &[u8],
    mut on_message: impl FnMut(&Channels, u16, u64, Cow<'_, [u8]>) -> Result<(), MessageError>,
) -> Result<Channels, SourceError> {
    let mut schemas: HashMap<u16, String> = HashMap::new();
    let mut channels: Channels = HashMap::new();
    let mut seen = 0u64;
    let damaged = damage(buf);
    let whole = match &damaged {
        Some(d) => &buf[..d.readable],
        None => buf,
    };
    check_chunk_sizes(path, whole)?;
    let mut handle = |record: Record<'_>, seen: &mut u64| -> Result<(), SourceError> {
        match record {
            Record::Schema { header, .. } => {
                schemas.insert(header.id, header.name);
            }
            Record::Channel(ch) => {
                let ty = schemas.get(&ch.schema_id).cloned().unwrap_or_default();
                channels.insert(
                    ch.id,
                    (Arc::from(ch.topic.as_str()), ty, ch.message_encoding),
                );
            }
            Record::Message { header, data } => {
                *seen += 1;
                on_message(&channels, header.channel_id, header.log_time, data)
                    .map_err(SourceError::invalid(path, format!("MCAP message {seen}: ")))?;
            }
            _ => {}
        }
        Ok(())
    };
    // Chunk and record sizes are bounded by the memory budget (the crate's own flattener sizes its buffers
    // from lengths in the file without a limit).
    for record in BoundedRecords::new(whole, damaged.is_some()) {
        let record = record.map_err(SourceError::invalid(
            path,
            format!("MCAP damaged or truncated after {seen} messages: "),
        ))?;
        handle(record, &mut seen)?;
    }
    // The record the file breaks in: a chunk's complete inner records are recovered.
    if let Some(d) = &damaged {
        for (op, body) in partial_chunk_records(&buf[d.readable..]) {
            match mcap::read::parse_record(op, &body) {
                Ok(record) => handle(record, &mut seen)?,
                Err(_) => break,
            }
        }
    }
    Ok(channels)
}

/// The complete records inside a chunk cut off by the end of the file (`tail` starts at the chunk's
/// opcode): uncompressed chunks directly, zstd chunks through a streaming decoder that yields the
/// decompressed prefix. Any other record, or an lz4 chunk, gives nothing.
fn partial_chunk_records(tail: &[u8]) -> Vec<(u8, Vec<u8>)> {
    const CHUNK: u8 = 0x06;
    let mut out = Vec::new();
    if tail.first() != Some(&CHUNK) || tail.len() < 9 {
        return out;
    }
    let body = &tail[9..];
    let u64_at = |b: &[u8], at: usize| -> Option<u64> {
        let mut x = [0u8; 8];
        x.copy_from_slice(b.get(at..at + 8)?);
        Some(u64::from_le_bytes(x))
    };
    // message_start_time, message_end_time, uncompressed_size (u64 each), uncompressed_crc (u32),
    // compression (u32 length + bytes), records length (u64), records.
    let Some(uncompressed) = u64_at(body, 16) else {
        return out;
    };
    let Some(name_len) = body
        .get(28..32)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    else {
        return out;
    };
    let name_end = 32 + name_len as usize;
    let Some(compression) = body.get(32..name_end) else {
        return out;
    };
    let Some(records) = body.get(name_end + 8..) else {
        return out;
    };
    let data: Vec<u8> = match compression {
        b"" => records.to_vec(),
        b"zstd" => {
            use std::io::Read;
            let mut data = Vec::new();
            if let Ok(d) = zstd::stream::read::Decoder::new(records) {
                // A read error marks the cut; what was decoded before it is kept. Bounded by the size
                // the chunk header declares (at most 1 GiB).
                let limit = uncompressed.min(1 << 30);
                let _ = d.take(limit).read_to_end(&mut data);
            }
            data
        }
        _ => return out,
    };
    let mut pos = 0usize;
    while let Some(head) = data.get(pos..pos + 9) {
        let len = u64::from_le_bytes([
            head[1], head[2], head[3], head[4], head[5], head[6], head[7], head[8],
        ]);
        let Some(end) = usize::try_from(len)
            .ok()
            .and_then(|l| (pos + 9).checked_add(l))
            .filter(|&e| e <= data.len())
        else {
            break;
        };
        out.push((head[0], data[pos + 9..end].to_vec()));
        pos = end;
    }
    out
}

fn encoding_of(path: &Path, topic: &str, message_encoding: &str) -> Result<Encoding, SourceError> {
    Encoding::from_name(message_encoding).ok_or_else(|| {
        SourceError::format(
            path,
            format!(
                "topic {topic}: message encoding `{message_encoding}`: satdata decodes `cdr` (ROS2) and `ros1`"
            ),
        )
    })
}

/// Reads the messages `request` asks for. With a window and chunk indexes, only the chunks that overlap the
/// window (or hold a topic read whole) are decompressed.
pub(crate) fn read(path: &Path, request: &ReadRequest) -> Result<ReadResult, SourceError> {
    guard(path, || read_unguarded(path, request))
}

/// Runs `f` and turns a panic inside the `mcap` crate into an error naming the file: with some damaged
/// files it panics on an arithmetic overflow (seen with satdata's mutation tests on mcap 0.26).
fn guard<T>(path: &Path, f: impl FnOnce() -> Result<T, SourceError>) -> Result<T, SourceError> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).unwrap_or_else(|_| {
        Err(SourceError::format(
            path,
            "MCAP damaged: the reader failed on an inconsistent record length",
        ))
    })
}

fn read_unguarded(path: &Path, request: &ReadRequest) -> Result<ReadResult, SourceError> {
    let buf = map(path)?;
    let wanted = request.topics();
    let mut result = ReadResult::default();
    let summary = match request.window {
        Some(_) => mcap::Summary::read(&buf).ok().flatten(),
        None => None,
    };
    if let (Some(summary), Some((start, end))) = (&summary, request.window)
        && !summary.chunk_indexes.is_empty()
    {
        let whole_ids: BTreeSet<u16> = summary
            .channels
            .iter()
            .filter(|(_, c)| request.whole.contains(&c.topic))
            .map(|(id, _)| *id)
            .collect();
        let wanted_ids: BTreeSet<u16> = summary
            .channels
            .iter()
            .filter(|(_, c)| wanted.contains(&c.topic))
            .map(|(id, _)| *id)
            .collect();
        for ch in summary.channels.values() {
            let ty = ch
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default();
            result
                .topics
                .insert(ch.topic.clone(), (ty, ch.message_encoding.clone()));
        }
        let mut chunks: Vec<_> = summary
            .chunk_indexes
            .iter()
            .filter(|c| {
                // Without message indexes a chunk's channels are unknown: it may hold any of them.
                let channels = &c.message_index_offsets;
                let holds = |ids: &BTreeSet<u16>| {
                    channels.is_empty() || channels.keys().any(|id| ids.contains(id))
                };
                (c.message_end_time >= start && c.message_start_time < end && holds(&wanted_ids))
                    || (!whole_ids.is_empty() && holds(&whole_ids))
            })
            .collect();
        chunks.sort_by_key(|c| c.chunk_start_offset);
        let mut topics: HashMap<u16, (Arc<str>, Encoding)> = HashMap::new();
        for index in chunks {
            crate::limits::check_budget(
                path,
                &format!(
                    "chunk at offset {}: uncompressed_size",
                    index.chunk_start_offset
                ),
                index.uncompressed_size,
            )
            .map_err(|e| SourceError::format(path, e.to_string()))?;
            let messages = summary
                .stream_chunk(&buf, index)
                .map_err(|e| mcap_error(path, "chunk", e))?;
            for m in messages {
                let m = m.map_err(|e| mcap_error(path, "chunk", e))?;
                if !request.wants(&m.channel.topic, m.log_time) {
                    continue;
                }
                let (topic, encoding) = match topics.get(&m.channel.id) {
                    Some(t) => t.clone(),
                    None => {
                        let t = (
                            Arc::<str>::from(m.channel.topic.as_str()),
                            encoding_of(path, &m.channel.topic, &m.channel.message_encoding)?,
                        );
                        topics.insert(m.channel.id, t.clone());
                        t
                    }
                };
                result.messages.push(RawMessage {
                    topic,
                    log_time: m.log_time,
                    encoding,
                    data: m.data.into_owned(),
                });
            }
        }
        return Ok(result);
    }

    // Linear scan: channels are declared before their messages.
    let mut pending: Vec<(u16, u64, Vec<u8>)> = Vec::new();
    let channels = scan(path, &buf, |channels, id, log_time, data| {
        let Some((topic, _, _)) = channels.get(&id) else {
            return Err(MessageError::UndeclaredChannel(id));
        };
        if wanted.contains(topic.as_ref()) && request.wants(topic, log_time) {
            pending.push((id, log_time, data.into_owned()));
        }
        Ok(())
    })?;
    let mut encodings: HashMap<u16, Encoding> = HashMap::new();
    for (id, (topic, ty, enc)) in &channels {
        result
            .topics
            .insert(topic.to_string(), (ty.clone(), enc.clone()));
        if wanted.contains(topic.as_ref()) {
            encodings.insert(*id, encoding_of(path, topic, enc)?);
        }
    }
    result.messages = pending
        .into_iter()
        .map(|(id, log_time, data)| RawMessage {
            topic: channels[&id].0.clone(),
            log_time,
            encoding: encodings[&id],
            data,
        })
        .collect();
    Ok(result)
}
