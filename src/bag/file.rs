//! An MCAP file opened for reading: mapped, its footer and summary checked, and the messages
//! of a channel read chunk by chunk with bounded, CRC-checked decompression. [`super::Bag`]
//! (a rounD recording) and the levelX recordings are read through it.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use mcap::Summary;

use super::BagError;

/// The largest chunk (uncompressed) roundview reads; its writer's chunks are a few MB.
const MAX_CHUNK_BYTES: u64 = 1 << 30;

/// An MCAP file opened for reading.
pub(crate) struct McapFile {
    pub(crate) path: PathBuf,
    pub(crate) data: memmap2::Mmap,
    pub(crate) summary: Summary,
}

impl McapFile {
    /// Maps `path` and reads its summary.
    pub(crate) fn open(path: &Path) -> Result<McapFile, BagError> {
        let io_error = |source| BagError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = File::open(path).map_err(io_error)?;
        // SAFETY: the map is read-only and roundview never writes a file while reading it;
        // a file truncated by another process can at worst fail a read, which the MCAP
        // library reports as an error.
        let data = unsafe { memmap2::Mmap::map(&file) }.map_err(io_error)?;
        let fail = |source| BagError::Mcap {
            path: path.to_path_buf(),
            source,
        };
        mcap::read::footer(&data).map_err(fail)?;
        let summary = Summary::read(&data).map_err(fail)?.ok_or_else(|| {
            BagError::content(
                path,
                "the MCAP file has no summary section (was it written completely?)",
            )
        })?;
        Ok(McapFile {
            path: path.to_path_buf(),
            data,
            summary,
        })
    }

    /// The id of the channel on `topic`.
    pub(crate) fn channel(&self, topic: &str) -> Option<u16> {
        self.summary
            .channels
            .values()
            .find(|c| c.topic == topic)
            .map(|c| c.id)
    }

    /// Every channel with its schema and message count, in topic order.
    pub(crate) fn channel_infos(&self) -> Vec<super::ChannelInfo> {
        let stats = self.summary.stats.clone().unwrap_or_default();
        let mut channels: Vec<super::ChannelInfo> = self
            .summary
            .channels
            .values()
            .map(|c| super::ChannelInfo {
                topic: c.topic.clone(),
                schema: c
                    .schema
                    .as_ref()
                    .map(|s| s.name.clone())
                    .unwrap_or_default(),
                encoding: c.message_encoding.clone(),
                messages: stats
                    .channel_message_counts
                    .get(&c.id)
                    .copied()
                    .unwrap_or(0),
            })
            .collect();
        channels.sort_by(|a, b| a.topic.cmp(&b.topic));
        channels
    }

    /// Every attachment: (name, media type, bytes).
    pub(crate) fn attachment_infos(&self) -> Vec<(String, String, u64)> {
        self.summary
            .attachment_indexes
            .iter()
            .map(|a| (a.name.clone(), a.media_type.clone(), a.data_size))
            .collect()
    }

    /// The first attachment of media type `media_type`: its name and bytes.
    pub(crate) fn attachment_of_type(
        &self,
        media_type: &str,
    ) -> Result<Option<(String, Vec<u8>)>, BagError> {
        let Some(index) = self
            .summary
            .attachment_indexes
            .iter()
            .find(|a| a.media_type == media_type)
        else {
            return Ok(None);
        };
        let attachment = mcap::read::attachment(&self.data, index).map_err(self.fail())?;
        Ok(Some((index.name.clone(), attachment.data.into_owned())))
    }

    /// The fields of the metadata record `name`, if the file has one.
    pub(crate) fn metadata(
        &self,
        name: &str,
    ) -> Result<Option<BTreeMap<String, String>>, BagError> {
        match self
            .summary
            .metadata_indexes
            .iter()
            .find(|m| m.name == name)
        {
            Some(index) => Ok(Some(
                mcap::read::metadata(&self.data, index)
                    .map_err(self.fail())?
                    .metadata,
            )),
            None => Ok(None),
        }
    }

    pub(crate) fn fail(&self) -> impl Fn(mcap::McapError) -> BagError + '_ {
        move |source| BagError::Mcap {
            path: self.path.clone(),
            source,
        }
    }

    /// Unmaps every page of the file from the process's memory (they stay in the page
    /// cache). Reading a chunk unmaps its own range, but the kernel also maps the pages
    /// around each one read (its fault-around), among them the message indexes between the
    /// chunks, which nothing reads: a long read chunk by chunk kept them mapped for good
    /// (replay of a 60-minute recording: 14 MB of the file after 25 s, and growing). For a
    /// caller that reads on one thread: a reader of a chunk on another thread would lose the
    /// pages it is reading (and read them again).
    pub(crate) fn unmap_pages(&self) {
        #[cfg(unix)]
        // SAFETY: the mapping is read-only and of a file; what still refers into it reads
        // the same bytes back from the file on its next access.
        unsafe {
            let _ = self.data.unchecked_advise_range(
                memmap2::UncheckedAdvice::DontNeed,
                0,
                self.data.len(),
            );
        }
    }

    /// The (log time, payload) of the messages of one channel in one chunk, in the chunk's
    /// order.
    ///
    /// The chunk is decompressed whole into a buffer of the size its index and its header
    /// agree on, its CRC checked, and only then its records parsed, each bounded by that
    /// buffer: a damaged file is an error, never an unbounded allocation.
    pub(crate) fn chunk_messages(
        &self,
        index: &mcap::records::ChunkIndex,
        channel: u16,
    ) -> Result<Vec<(u64, Vec<u8>)>, BagError> {
        let damaged = |what: String| {
            BagError::content(
                &self.path,
                format!(
                    "chunk at byte {}: {what} (the file is damaged)",
                    index.chunk_start_offset
                ),
            )
        };
        let start = usize::try_from(index.chunk_start_offset).unwrap_or(usize::MAX);
        let end = start.saturating_add(usize::try_from(index.chunk_length).unwrap_or(usize::MAX));
        // The chunk record: opcode (1 byte), record length (8 bytes), then its body.
        let body = self
            .data
            .get(start.saturating_add(9)..end)
            .filter(|_| self.data.get(start) == Some(&mcap::records::op::CHUNK))
            .ok_or_else(|| {
                damaged("the chunk index points outside the file or not at a chunk".into())
            })?;
        let (header, compressed) =
            match mcap::parse_record(mcap::records::op::CHUNK, body).map_err(self.fail())? {
                mcap::records::Record::Chunk { header, data } => (header, data),
                _ => return Err(damaged("not a chunk record".into())),
            };
        if header.uncompressed_size != index.uncompressed_size
            || header.uncompressed_size > MAX_CHUNK_BYTES
        {
            return Err(damaged(format!(
                "its header claims {} bytes uncompressed, its index {} (at most {} expected)",
                header.uncompressed_size, index.uncompressed_size, MAX_CHUNK_BYTES
            )));
        }
        let size = header.uncompressed_size as usize;
        let records = match header.compression.as_str() {
            "zstd" => zstd::bulk::decompress(&compressed, size)
                .map_err(|e| damaged(format!("zstd: {e}")))?,
            "" => compressed.into_owned(),
            other => return Err(damaged(format!("unsupported compression `{other}`"))),
        };
        // The chunk's pages leave the process's memory (they stay in the page cache), so a
        // long recording read chunk by chunk keeps about one chunk of it resident.
        #[cfg(unix)]
        // SAFETY: the mapping is read-only and of a file; nothing refers into these pages
        // any more (the chunk is decompressed or copied), and an access would read them
        // back from the file.
        unsafe {
            let _ = self.data.unchecked_advise_range(
                memmap2::UncheckedAdvice::DontNeed,
                start,
                end - start,
            );
        }
        if records.len() != size {
            return Err(damaged(format!(
                "{} bytes uncompressed, its header says {size}",
                records.len()
            )));
        }
        if header.uncompressed_crc != 0 && crc32fast::hash(&records) != header.uncompressed_crc {
            return Err(damaged("CRC mismatch".into()));
        }
        let mut out = Vec::new();
        for record in mcap::read::LinearReader::sans_magic(&records) {
            if let mcap::records::Record::Message { header, data } = record.map_err(self.fail())?
                && header.channel_id == channel
            {
                out.push((header.log_time, data.into_owned()));
            }
        }
        Ok(out)
    }

    /// The messages of one channel within a time range, decoded chunk by chunk.
    pub(crate) fn messages_in(
        &self,
        channel: u16,
        from_ns: u64,
        to_ns: u64,
    ) -> Result<Vec<(u64, Vec<u8>)>, BagError> {
        let mut out = Vec::new();
        // Only the chunks whose message index lists the channel hold its messages: the
        // tracksMeta message at time 0 is in the first, not in every chunk of the file.
        let holds = |index: &&mcap::records::ChunkIndex| {
            index.message_index_offsets.is_empty()
                || index.message_index_offsets.contains_key(&channel)
        };
        for index in self.chunks_in(from_ns, to_ns).into_iter().filter(holds) {
            for (log_time, data) in self.chunk_messages(index, channel)? {
                if (from_ns..=to_ns).contains(&log_time) {
                    out.push((log_time, data));
                }
            }
        }
        Ok(out)
    }

    pub(crate) fn chunks_in(&self, from_ns: u64, to_ns: u64) -> Vec<&mcap::records::ChunkIndex> {
        let mut chunks: Vec<_> = self
            .summary
            .chunk_indexes
            .iter()
            .filter(|c| c.message_end_time >= from_ns && c.message_start_time <= to_ns)
            .collect();
        chunks.sort_by_key(|c| (c.message_start_time, c.chunk_start_offset));
        chunks
    }
}
