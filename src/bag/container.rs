//! The MCAP container as roundview writes it, with its chunks compressed on several threads.
//!
//! The layout follows the spec (<https://mcap.dev/spec>) and the `mcap` crate's writer: the
//! magic, a Header record, then the data section (the schemas and channels where they are
//! added, metadata and attachments where they are written, and the messages in zstd chunks of
//! about [`CHUNK_SIZE`] bytes, each followed by its message indexes), a DataEnd record with the
//! data section's CRC, the summary (schemas, channels, statistics, chunk, attachment and
//! metadata indexes, each group listed in a summary offset), the Footer with the summary's
//! CRC, and the magic again. One difference from that writer: it writes the schema and channel
//! records into the chunk it has open (starting one), this one outside any chunk, which the
//! spec allows as well. The records are the `mcap` crate's own types and serialisations; what
//! is roundview's is where the compression runs. That crate's writer compresses each chunk as
//! a stream on the writing thread, message by message, and has no way to take a chunk
//! compressed elsewhere; here a chunk's records are gathered uncompressed, handed whole to a
//! pool of compression threads, and written in order as they come back, so that a conversion
//! compresses on every core while the frames are still being encoded.

use std::collections::{BTreeMap, VecDeque};
use std::io::{self, Cursor, Write};
use std::sync::{Arc, Mutex, mpsc};
use std::thread::JoinHandle;

use binrw::BinWrite;
use mcap::records::{
    self, AttachmentIndex, ChunkHeader, ChunkIndex, MessageHeader, MessageIndex, MessageIndexEntry,
    MetadataIndex, SummaryOffset, op,
};
use mcap::{Attachment, McapError, records::Metadata};

/// Uncompressed bytes of records after which a chunk is closed (the `mcap` crate's rule: the
/// chunk that passes it ends with the message that passed it).
pub(crate) const CHUNK_SIZE: usize = 4 * 1024 * 1024;

/// zstd level of the chunks: level 1, the fastest of the standard levels (roundview's MCAP
/// has always been written at it).
const ZSTD_LEVEL: i32 = 1;

/// The chunks' compression, as the Chunk record and the chunk index name it.
const COMPRESSION: &str = "zstd";

/// Writes an MCAP file (see the module): schemas and channels, messages on them, attachments
/// and metadata, then [`McapWriter::finish`] writes the summary and the footer.
pub(crate) struct McapWriter<W: Write> {
    out: Counted<W>,
    library: String,
    schemas: Vec<(records::SchemaHeader, Vec<u8>)>,
    channels: Vec<records::Channel>,
    chunk: OpenChunk,
    pending: VecDeque<PendingChunk>,
    compressors: Compressors,
    spare: Vec<Buffers>,
    chunk_indexes: Vec<ChunkIndex>,
    attachment_indexes: Vec<AttachmentIndex>,
    metadata_indexes: Vec<MetadataIndex>,
    message_counts: BTreeMap<u16, u64>,
    message_bounds: Option<(u64, u64)>,
    scratch: Vec<u8>,
}

/// Everything written goes through here: its position and the CRC of the data section.
struct Counted<W: Write> {
    inner: W,
    position: u64,
    crc: crc32fast::Hasher,
}

impl<W: Write> Counted<W> {
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.inner.write_all(bytes)?;
        self.crc.update(bytes);
        self.position += bytes.len() as u64;
        Ok(())
    }
}

/// The chunk being filled: its records uncompressed, their times and the message indexes.
#[derive(Default)]
struct OpenChunk {
    records: Vec<u8>,
    bounds: Option<(u64, u64)>,
    indexes: BTreeMap<u16, Vec<MessageIndexEntry>>,
}

/// A chunk handed to the compression threads, waiting to be written in its turn.
struct PendingChunk {
    compressed: mpsc::Receiver<io::Result<Compressed>>,
    bounds: (u64, u64),
    indexes: BTreeMap<u16, Vec<MessageIndexEntry>>,
}

/// A chunk's two buffers, reused from chunk to chunk so that a conversion does not touch fresh
/// memory for every chunk.
#[derive(Default)]
struct Buffers {
    records: Vec<u8>,
    compressed: Vec<u8>,
}

/// A compressed chunk: its buffers (the records still in theirs) and the records' CRC.
struct Compressed {
    buffers: Buffers,
    crc: u32,
}

type Job = (Buffers, mpsc::SyncSender<io::Result<Compressed>>);

/// The compression threads, one zstd context each, fed chunk by chunk from one queue.
struct Compressors {
    jobs: Option<mpsc::Sender<Job>>,
    threads: Vec<JoinHandle<()>>,
}

impl Compressors {
    fn start(count: usize) -> io::Result<Compressors> {
        let (jobs, queue) = mpsc::channel::<Job>();
        let queue = Arc::new(Mutex::new(queue));
        let threads = (0..count)
            .map(|i| {
                let queue = Arc::clone(&queue);
                std::thread::Builder::new()
                    .name(format!("mcap-zstd-{i}"))
                    .spawn(move || compress_jobs(&queue))
            })
            .collect::<io::Result<Vec<_>>>()?;
        Ok(Compressors {
            jobs: Some(jobs),
            threads,
        })
    }

    fn submit(&self, buffers: Buffers) -> io::Result<mpsc::Receiver<io::Result<Compressed>>> {
        let (done, compressed) = mpsc::sync_channel(1);
        self.jobs
            .as_ref()
            .and_then(|jobs| jobs.send((buffers, done)).ok())
            .ok_or_else(|| io::Error::other("the MCAP compression threads stopped"))?;
        Ok(compressed)
    }
}

impl Drop for Compressors {
    fn drop(&mut self) {
        self.jobs = None;
        for thread in self.threads.drain(..) {
            let _ = thread.join();
        }
    }
}

fn compress_jobs(queue: &Mutex<mpsc::Receiver<Job>>) {
    let mut compressor = zstd::bulk::Compressor::new(ZSTD_LEVEL).ok();
    loop {
        let job = match queue.lock() {
            Ok(queue) => queue.recv(),
            Err(_) => return,
        };
        let Ok((mut buffers, done)) = job else {
            return;
        };
        let result = match compressor.as_mut() {
            None => Err(io::Error::other("cannot start a zstd compression context")),
            Some(compressor) => {
                let crc = crc32fast::hash(&buffers.records);
                buffers.compressed.clear();
                buffers
                    .compressed
                    .reserve(zstd::zstd_safe::compress_bound(buffers.records.len()));
                compressor
                    .compress_to_buffer(&buffers.records, &mut buffers.compressed)
                    .map(|_| Compressed { buffers, crc })
            }
        };
        let _ = done.send(result);
    }
}

/// Serialises one record: its opcode, its length, then `body` (a record type of the `mcap`
/// crate) into `out`, through `scratch`.
fn put_record<T>(out: &mut Vec<u8>, scratch: &mut Vec<u8>, opcode: u8, body: &T)
where
    T: for<'a> BinWrite<Args<'a> = ()>,
{
    scratch.clear();
    body.write_le(&mut Cursor::new(&mut *scratch))
        .expect("serialising into memory cannot fail");
    out.push(opcode);
    out.extend_from_slice(&(scratch.len() as u64).to_le_bytes());
    out.extend_from_slice(scratch);
}

fn put_schema(
    out: &mut Vec<u8>,
    scratch: &mut Vec<u8>,
    header: &records::SchemaHeader,
    data: &[u8],
) {
    scratch.clear();
    header
        .write_le(&mut Cursor::new(&mut *scratch))
        .expect("serialising into memory cannot fail");
    out.push(op::SCHEMA);
    out.extend_from_slice(&((scratch.len() + 4 + data.len()) as u64).to_le_bytes());
    out.extend_from_slice(scratch);
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(data);
}

impl<W: Write> McapWriter<W> {
    /// Starts an MCAP file in `out`: the magic and the Header (the empty profile, roundview
    /// named as the library), with as many compression threads as the machine has cores.
    pub(crate) fn new(out: W) -> Result<McapWriter<W>, McapError> {
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get().min(8));
        McapWriter::with_threads(out, threads)
    }

    /// As [`McapWriter::new`], with `threads` compression threads (the file is the same,
    /// byte for byte, whatever their number).
    pub(crate) fn with_threads(out: W, threads: usize) -> Result<McapWriter<W>, McapError> {
        let mut writer = McapWriter {
            out: Counted {
                inner: out,
                position: 0,
                crc: crc32fast::Hasher::new(),
            },
            library: format!("roundview {}", env!("CARGO_PKG_VERSION")),
            schemas: Vec::new(),
            channels: Vec::new(),
            chunk: OpenChunk::default(),
            pending: VecDeque::new(),
            compressors: Compressors::start(threads.max(1))?,
            spare: Vec::new(),
            chunk_indexes: Vec::new(),
            attachment_indexes: Vec::new(),
            metadata_indexes: Vec::new(),
            message_counts: BTreeMap::new(),
            message_bounds: None,
            scratch: Vec::new(),
        };
        let mut head = mcap::MAGIC.to_vec();
        let header = records::Header {
            profile: String::new(),
            library: writer.library.clone(),
        };
        put_record(&mut head, &mut writer.scratch, op::HEADER, &header);
        writer.out.write_all(&head)?;
        Ok(writer)
    }

    /// Adds a schema and returns its id; the same schema added again gets the same id.
    pub(crate) fn add_schema(
        &mut self,
        name: &str,
        encoding: &str,
        data: &[u8],
    ) -> Result<u16, McapError> {
        if let Some((header, _)) = self.schemas.iter().find(|(header, known)| {
            header.name == name && header.encoding == encoding && known == data
        }) {
            return Ok(header.id);
        }
        let id = u16::try_from(self.schemas.len() + 1).map_err(|_| McapError::TooManySchemas)?;
        let header = records::SchemaHeader {
            id,
            name: name.to_string(),
            encoding: encoding.to_string(),
        };
        self.write_outside_chunks(|bytes, scratch| put_schema(bytes, scratch, &header, data))?;
        self.schemas.push((header, data.to_vec()));
        Ok(id)
    }

    /// Adds a channel on a schema added before and returns its id; the same channel added
    /// again gets the same id.
    pub(crate) fn add_channel(
        &mut self,
        schema_id: u16,
        topic: &str,
        message_encoding: &str,
        metadata: &BTreeMap<String, String>,
    ) -> Result<u16, McapError> {
        if schema_id != 0 && usize::from(schema_id) > self.schemas.len() {
            return Err(McapError::UnknownSchema(topic.to_string(), schema_id));
        }
        if let Some(channel) = self.channels.iter().find(|c| {
            c.schema_id == schema_id
                && c.topic == topic
                && c.message_encoding == message_encoding
                && &c.metadata == metadata
        }) {
            return Ok(channel.id);
        }
        let id = u16::try_from(self.channels.len() + 1).map_err(|_| McapError::TooManyChannels)?;
        let channel = records::Channel {
            id,
            schema_id,
            topic: topic.to_string(),
            message_encoding: message_encoding.to_string(),
            metadata: metadata.clone(),
        };
        self.write_outside_chunks(|bytes, scratch| {
            put_record(bytes, scratch, op::CHANNEL, &channel)
        })?;
        self.channels.push(channel);
        Ok(id)
    }

    /// Writes one message on a channel added before, its bytes appended by `encode` straight
    /// into the open chunk (no copy of them on the way); a chunk past [`CHUNK_SIZE`] goes to
    /// the compression threads.
    pub(crate) fn write_encoded(
        &mut self,
        header: &MessageHeader,
        encode: impl FnOnce(&mut Vec<u8>),
    ) -> Result<(), McapError> {
        if header.channel_id == 0 || usize::from(header.channel_id) > self.channels.len() {
            return Err(McapError::UnknownChannel(
                header.sequence,
                header.channel_id,
            ));
        }
        let chunk = &mut self.chunk;
        if chunk.records.capacity() == 0 {
            chunk.records = self.spare.pop().unwrap_or_default().records;
            chunk.records.clear();
            chunk.records.reserve(CHUNK_SIZE + CHUNK_SIZE / 4);
        }
        let time = header.log_time;
        chunk
            .indexes
            .entry(header.channel_id)
            .or_default()
            .push(MessageIndexEntry {
                log_time: time,
                offset: chunk.records.len() as u64,
            });
        let records = &mut chunk.records;
        let start = records.len();
        records.push(op::MESSAGE);
        records.extend_from_slice(&[0; 8]);
        records.extend_from_slice(&header.channel_id.to_le_bytes());
        records.extend_from_slice(&header.sequence.to_le_bytes());
        records.extend_from_slice(&header.log_time.to_le_bytes());
        records.extend_from_slice(&header.publish_time.to_le_bytes());
        encode(records);
        // The record's length: everything after its opcode and the length itself.
        let length = (records.len() - start - 9) as u64;
        records[start + 1..start + 9].copy_from_slice(&length.to_le_bytes());
        chunk.bounds = Some(widen(chunk.bounds, time));
        self.message_bounds = Some(widen(self.message_bounds, time));
        *self.message_counts.entry(header.channel_id).or_default() += 1;
        if self.chunk.records.len() > CHUNK_SIZE {
            self.close_chunk()?;
        }
        Ok(())
    }

    /// Writes an attachment (after the chunks written so far).
    pub(crate) fn attach(&mut self, attachment: &Attachment) -> Result<(), McapError> {
        let header = records::AttachmentHeader {
            log_time: attachment.log_time,
            create_time: attachment.create_time,
            name: attachment.name.clone(),
            media_type: attachment.media_type.clone(),
        };
        let data = &attachment.data;
        let (offset, length) = self.write_outside_chunks(|bytes, scratch| {
            scratch.clear();
            header
                .write_le(&mut Cursor::new(&mut *scratch))
                .expect("serialising into memory cannot fail");
            bytes.push(op::ATTACHMENT);
            bytes.extend_from_slice(&((scratch.len() + 8 + data.len() + 4) as u64).to_le_bytes());
            let fields = bytes.len();
            bytes.extend_from_slice(scratch);
            bytes.extend_from_slice(&(data.len() as u64).to_le_bytes());
            bytes.extend_from_slice(data);
            let crc = crc32fast::hash(&bytes[fields..]);
            bytes.extend_from_slice(&crc.to_le_bytes());
        })?;
        self.attachment_indexes.push(AttachmentIndex {
            offset,
            length,
            log_time: attachment.log_time,
            create_time: attachment.create_time,
            data_size: data.len() as u64,
            name: attachment.name.clone(),
            media_type: attachment.media_type.clone(),
        });
        Ok(())
    }

    /// Writes a metadata record (after the chunks written so far).
    pub(crate) fn write_metadata(&mut self, metadata: &Metadata) -> Result<(), McapError> {
        let (offset, length) = self.write_outside_chunks(|bytes, scratch| {
            put_record(bytes, scratch, op::METADATA, metadata)
        })?;
        self.metadata_indexes.push(MetadataIndex {
            offset,
            length,
            name: metadata.name.clone(),
        });
        Ok(())
    }

    /// Writes the last chunk, the DataEnd record, the summary and the footer, and gives back
    /// the output, flushed.
    pub(crate) fn finish(mut self) -> Result<W, McapError> {
        self.close_chunk()?;
        self.drain(0)?;
        let mut bytes = Vec::new();
        let data_end = records::DataEnd {
            data_section_crc: self.out.crc.clone().finalize(),
        };
        put_record(&mut bytes, &mut self.scratch, op::DATA_END, &data_end);
        self.out.write_all(&bytes)?;
        let summary_start = self.out.position;
        let summary = self.summary(summary_start);
        self.out.write_all(&summary)?;
        self.out.write_all(mcap::MAGIC)?;
        self.out.inner.flush()?;
        let McapWriter { out, .. } = self;
        Ok(out.inner)
    }

    /// The summary section from `start`, through the footer (its CRC covers the section and
    /// the footer's fields before it).
    fn summary(&mut self, start: u64) -> Vec<u8> {
        let scratch = &mut self.scratch;
        let mut bytes = Vec::new();
        let mut offsets = Vec::new();
        let mut group = |bytes: &mut Vec<u8>, opcode: u8, from: usize| {
            if bytes.len() > from {
                offsets.push(SummaryOffset {
                    group_opcode: opcode,
                    group_start: start + from as u64,
                    group_length: (bytes.len() - from) as u64,
                });
            }
        };
        let from = bytes.len();
        for (header, data) in &self.schemas {
            put_schema(&mut bytes, scratch, header, data);
        }
        group(&mut bytes, op::SCHEMA, from);
        let from = bytes.len();
        for channel in &self.channels {
            put_record(&mut bytes, scratch, op::CHANNEL, channel);
        }
        group(&mut bytes, op::CHANNEL, from);
        let (message_start_time, message_end_time) = self.message_bounds.unwrap_or((0, 0));
        let statistics = records::Statistics {
            message_count: self.message_counts.values().sum(),
            schema_count: self.schemas.len() as u16,
            channel_count: self.channels.len() as u32,
            attachment_count: self.attachment_indexes.len() as u32,
            metadata_count: self.metadata_indexes.len() as u32,
            chunk_count: self.chunk_indexes.len() as u32,
            message_start_time,
            message_end_time,
            channel_message_counts: self.message_counts.clone(),
        };
        let from = bytes.len();
        put_record(&mut bytes, scratch, op::STATISTICS, &statistics);
        group(&mut bytes, op::STATISTICS, from);
        let from = bytes.len();
        for index in &self.chunk_indexes {
            put_record(&mut bytes, scratch, op::CHUNK_INDEX, index);
        }
        group(&mut bytes, op::CHUNK_INDEX, from);
        let from = bytes.len();
        for index in &self.attachment_indexes {
            put_record(&mut bytes, scratch, op::ATTACHMENT_INDEX, index);
        }
        group(&mut bytes, op::ATTACHMENT_INDEX, from);
        let from = bytes.len();
        for index in &self.metadata_indexes {
            put_record(&mut bytes, scratch, op::METADATA_INDEX, index);
        }
        group(&mut bytes, op::METADATA_INDEX, from);
        let summary_offset_start = start + bytes.len() as u64;
        for offset in &offsets {
            put_record(&mut bytes, scratch, op::SUMMARY_OFFSET, offset);
        }
        bytes.push(op::FOOTER);
        bytes.extend_from_slice(&20u64.to_le_bytes());
        bytes.extend_from_slice(&start.to_le_bytes());
        bytes.extend_from_slice(&summary_offset_start.to_le_bytes());
        let crc = crc32fast::hash(&bytes);
        bytes.extend_from_slice(&crc.to_le_bytes());
        bytes
    }

    /// Writes what `put` serialises after every chunk so far; returns its offset and length.
    fn write_outside_chunks(
        &mut self,
        put: impl FnOnce(&mut Vec<u8>, &mut Vec<u8>),
    ) -> Result<(u64, u64), McapError> {
        self.close_chunk()?;
        self.drain(0)?;
        let mut bytes = Vec::new();
        put(&mut bytes, &mut self.scratch);
        let offset = self.out.position;
        self.out.write_all(&bytes)?;
        Ok((offset, bytes.len() as u64))
    }

    /// Hands the open chunk, if it holds anything, to the compression threads, and writes the
    /// chunks before it while more are in flight than there are threads.
    fn close_chunk(&mut self) -> Result<(), McapError> {
        let Some(bounds) = self.chunk.bounds else {
            return Ok(());
        };
        let chunk = std::mem::take(&mut self.chunk);
        let compressed = self.spare.pop().unwrap_or_default().compressed;
        let receiver = self.compressors.submit(Buffers {
            records: chunk.records,
            compressed,
        })?;
        self.pending.push_back(PendingChunk {
            compressed: receiver,
            bounds,
            indexes: chunk.indexes,
        });
        self.drain(self.compressors.threads.len())
    }

    /// Writes pending chunks in order until at most `keep` are left in flight.
    fn drain(&mut self, keep: usize) -> Result<(), McapError> {
        while self.pending.len() > keep {
            let pending = self.pending.pop_front().expect("a pending chunk");
            let compressed = pending
                .compressed
                .recv()
                .map_err(|_| io::Error::other("an MCAP compression thread stopped"))??;
            self.write_chunk(pending.bounds, &pending.indexes, &compressed)?;
            self.spare.push(compressed.buffers);
        }
        Ok(())
    }

    /// Writes a compressed chunk and its message indexes, and indexes it.
    fn write_chunk(
        &mut self,
        (message_start_time, message_end_time): (u64, u64),
        indexes: &BTreeMap<u16, Vec<MessageIndexEntry>>,
        compressed: &Compressed,
    ) -> Result<(), McapError> {
        let data = &compressed.buffers.compressed;
        let header = ChunkHeader {
            message_start_time,
            message_end_time,
            uncompressed_size: compressed.buffers.records.len() as u64,
            uncompressed_crc: compressed.crc,
            compression: COMPRESSION.to_string(),
            compressed_size: data.len() as u64,
        };
        let chunk_start_offset = self.out.position;
        let mut head = Vec::new();
        let scratch = &mut self.scratch;
        scratch.clear();
        header
            .write_le(&mut Cursor::new(&mut *scratch))
            .expect("serialising into memory cannot fail");
        head.push(op::CHUNK);
        head.extend_from_slice(&((scratch.len() + data.len()) as u64).to_le_bytes());
        head.extend_from_slice(scratch);
        self.out.write_all(&head)?;
        self.out.write_all(data)?;
        let chunk_length = self.out.position - chunk_start_offset;
        let mut index_bytes = Vec::new();
        let mut message_index_offsets = BTreeMap::new();
        for (&channel_id, entries) in indexes {
            message_index_offsets.insert(channel_id, self.out.position + index_bytes.len() as u64);
            let index = MessageIndex {
                channel_id,
                records: entries.clone(),
            };
            put_record(&mut index_bytes, scratch, op::MESSAGE_INDEX, &index);
        }
        self.out.write_all(&index_bytes)?;
        self.chunk_indexes.push(ChunkIndex {
            message_start_time,
            message_end_time,
            chunk_start_offset,
            chunk_length,
            message_index_offsets,
            message_index_length: index_bytes.len() as u64,
            compression: COMPRESSION.to_string(),
            compressed_size: data.len() as u64,
            uncompressed_size: compressed.buffers.records.len() as u64,
        });
        Ok(())
    }
}

fn widen(bounds: Option<(u64, u64)>, time: u64) -> (u64, u64) {
    match bounds {
        None => (time, time),
        Some((start, end)) => (start.min(time), end.max(time)),
    }
}

#[cfg(test)]
mod tests;
