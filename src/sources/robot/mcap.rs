//! MCAP, read natively with the `mcap` crate: profiles `ros2` (schemas `ros2msg`, messages `cdr`) and
//! `ros1` (`ros1msg`, `ros1`); zstd, lz4 and uncompressed chunks; indexed files (a summary with
//! statistics and chunk indexes) and unindexed ones (read by a linear scan).
//!
//! The schemas are not parsed: satdata decodes the message types it knows by name, so a schema that other
//! tools fail to parse (service events, IDL) does not stop a file from being inspected or ingested.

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
    let Ok(reader) = mcap::read::LinearReader::new(buf) else {
        return BTreeSet::new();
    };
    reader
        .filter_map(|r| match r {
            Ok(Record::Chunk { header, .. }) => Some(compression_name(&header.compression)),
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
    fn new(buf: &'a [u8]) -> Self {
        let limit = usize::try_from(crate::limits::memory_budget()).unwrap_or(usize::MAX);
        BoundedRecords {
            buf,
            reader: mcap::sans_io::LinearReader::new_with_options(
                mcap::sans_io::LinearReaderOptions::default().with_record_length_limit(limit),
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

/// Reads every record (inside chunks too), calling `on_message(channels so far, channel, log_time, data)`
/// for each message; returns the channels. A truncated or corrupt file is an error that says how far it got.
fn scan(
    path: &Path,
    buf: &[u8],
    mut on_message: impl FnMut(&Channels, u16, u64, Cow<'_, [u8]>) -> Result<(), String>,
) -> Result<Channels, SourceError> {
    let mut schemas: HashMap<u16, String> = HashMap::new();
    let mut channels: Channels = HashMap::new();
    let mut seen = 0u64;
    check_chunk_sizes(path, buf)?;
    for record in BoundedRecords::new(buf) {
        let record = record.map_err(|e| {
            SourceError::format(
                path,
                format!("MCAP damaged or truncated after {seen} messages: {e}"),
            )
        })?;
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
                seen += 1;
                on_message(&channels, header.channel_id, header.log_time, data)
                    .map_err(|m| SourceError::format(path, format!("MCAP message {seen}: {m}")))?;
            }
            _ => {}
        }
    }
    Ok(channels)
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
            return Err(format!(
                "a message refers to channel {id}, which was not declared before it"
            ));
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
