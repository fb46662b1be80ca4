//! Writing the .rrd file: the stream without its footer while it is logged, then the footer
//! (the manifest of every chunk: its entity, its time ranges, where it lies in the file),
//! which the viewer reads to load a large recording piece by piece.
//!
//! Rerun's `FileSink` builds the manifest in memory while the stream is written and writes
//! it when the stream closes, so a replay held memory in proportion to the recording's
//! length on top of its window (about 25 MB of replay's peak at 60 minutes). roundview writes the stream
//! without it and appends the same footer afterwards, in a pass that reads the finished
//! stream back message by message: rerun's own manifest builder is fed each chunk with its
//! byte span, and the tail is framed as rerun's encoder frames it (`Encoder::finish` in
//! re_log_encoding 0.36.3: an `End` message header, the `RrdFooter` protobuf, then the
//! `StreamFooter` that points at it).

use std::collections::HashMap;
use std::io::{BufReader, Write as _};
use std::path::Path;

use re_log_encoding::{
    Decodable as _, Encodable as _, MessageHeader, MessageKind, RrdFooter, RrdManifestBuilder,
    StreamFooter, StreamHeader, ToApplication as _, ToTransport as _,
};
use re_log_types::StoreId;
use re_protos::external::prost::Message as _;
use re_protos::log_msg::v1alpha1::log_msg::Msg;

use rerun::RecordingStream;

use super::{VizError, rerun_error};

/// A sink that writes the stream to `path` without its footer, which [`finish`] appends (so
/// that the footer's manifest is not held in memory while the stream is written).
pub(super) fn file_sink(path: &Path) -> Result<rerun::sink::FileSink, VizError> {
    let options = rerun::sink::FileSinkOptions {
        write_footer: false,
    };
    rerun::sink::FileSink::with_options(path, options).map_err(rerun_error)
}

/// Closes a stream from [`super::create`] that writes `path`: everything logged is written,
/// then the footer is appended.
pub fn finish(rec: RecordingStream, path: &Path) -> Result<(), VizError> {
    rec.flush_blocking().map_err(rerun_error)?;
    // The last handle: dropping it joins the threads that write the file.
    drop(rec);
    append_footer(path)
}

/// Why the footer pass failed: an error of the file, of rerun's codec, or a message.
type Cause = Box<dyn std::error::Error + Send + Sync + 'static>;

/// What the footer pass read from a stream: each store's manifest, and the stream's length.
struct Manifests {
    by_store: HashMap<StoreId, RrdManifestBuilder>,
    stream_bytes: u64,
}

/// Appends the footer to the .rrd stream at `path`, written without one (a stream that
/// already ends in a footer is an error, so nothing is appended twice).
fn append_footer(path: &Path) -> Result<(), VizError> {
    let fail = |source: Cause| VizError::Footer {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::options()
        .read(true)
        .append(true)
        .open(path)
        .map_err(|e| fail(e.into()))?;
    let manifests = read_manifests(&mut BufReader::with_capacity(1 << 20, &file), &fail)?;
    let footer = RrdFooter {
        manifests: manifests
            .by_store
            .into_iter()
            .map(|(store, builder)| Ok((store.clone(), builder.build(store)?)))
            .collect::<Result<_, re_log_encoding::CodecError>>()
            .map_err(|e| fail(e.into()))?,
    };
    // Each form of the footer is dropped as soon as the next is made, and the bytes are
    // written as they are, so that the pass holds about two copies of the manifest at most.
    let footer = footer.to_transport(()).map_err(|e| fail(e.into()))?;
    let mut footer_bytes = Vec::with_capacity(footer.encoded_len());
    footer
        .to_rrd_bytes(&mut footer_bytes)
        .map_err(|e| fail(e.into()))?;
    drop(footer);
    let (head, tail) =
        frame_footer(&footer_bytes, manifests.stream_bytes).map_err(|e| fail(e.into()))?;
    let mut out = &file;
    out.write_all(&head)
        .and_then(|()| out.write_all(&footer_bytes))
        .and_then(|()| out.write_all(&tail))
        .and_then(|()| file.sync_data())
        .map_err(|e| fail(e.into()))
}

/// Reads every message of the stream, feeding each data chunk to its store's manifest.
fn read_manifests(
    reader: &mut impl std::io::Read,
    fail: &dyn Fn(Cause) -> VizError,
) -> Result<Manifests, VizError> {
    let mut header = [0u8; StreamHeader::ENCODED_SIZE_BYTES];
    reader
        .read_exact(&mut header)
        .map_err(|e| fail(format!("no stream header: {e}").into()))?;
    StreamHeader::from_rrd_bytes(&header).map_err(|e| fail(e.into()))?;
    let mut manifests = Manifests {
        by_store: HashMap::new(),
        stream_bytes: header.len() as u64,
    };
    let mut message = Vec::new();
    loop {
        let mut head = [0u8; MessageHeader::ENCODED_SIZE_BYTES];
        let got = read_full(reader, &mut head).map_err(|e| fail(e.into()))?;
        if got == 0 {
            return Ok(manifests);
        }
        if got < head.len() {
            return Err(fail(
                format!(
                    "a message header cut short at byte {}",
                    manifests.stream_bytes
                )
                .into(),
            ));
        }
        let header = MessageHeader::from_rrd_bytes(&head).map_err(|e| fail(e.into()))?;
        if header.kind == MessageKind::End {
            return Err(fail("the stream is already finished".into()));
        }
        message.clear();
        message.extend_from_slice(&head);
        message.resize(head.len() + header.len as usize, 0);
        reader
            .read_exact(&mut message[head.len()..])
            .map_err(|e| fail(format!("a message cut short: {e}").into()))?;
        let span =
            re_span::Span::from_start_len(manifests.stream_bytes + head.len() as u64, header.len);
        manifests.stream_bytes += message.len() as u64;
        let Some(Msg::ArrowMsg(chunk)) =
            Option::<Msg>::from_rrd_bytes(&message).map_err(|e| fail(e.into()))?
        else {
            continue;
        };
        let store: StoreId = chunk
            .store_id
            .clone()
            .ok_or_else(|| fail("a chunk without a store id".into()))?
            .try_into()
            .map_err(|e: re_protos::common::v1alpha1::ext::StoreIdFromProtoError| fail(e.into()))?;
        let batch = chunk.to_application(()).map_err(|e| fail(e.into()))?;
        let batch = re_sorbet::ChunkBatch::try_from(&batch.batch).map_err(|e| fail(e.into()))?;
        manifests
            .by_store
            .entry(store)
            .or_default()
            .append(&batch, span, chunk.uncompressed_size)
            .map_err(|e| fail(e.into()))?;
    }
}

/// Reads until `buf` is full or the stream ends; the bytes read.
fn read_full(reader: &mut impl std::io::Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match reader.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

/// The bytes before and after `footer_bytes` (an encoded `RrdFooter`) that end a stream of
/// `stream_bytes` bytes: the `End` message header, and the stream footer that points at it.
fn frame_footer(
    footer_bytes: &[u8],
    stream_bytes: u64,
) -> Result<(Vec<u8>, Vec<u8>), re_log_encoding::CodecError> {
    let mut head = Vec::new();
    MessageHeader {
        kind: MessageKind::End,
        len: footer_bytes.len() as u64,
    }
    .to_rrd_bytes(&mut head)?;
    let footer_start = stream_bytes + head.len() as u64;
    let mut tail = Vec::new();
    StreamFooter::from_rrd_footer_bytes(footer_start, footer_bytes).to_rrd_bytes(&mut tail)?;
    Ok((head, tail))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A recording of a few entities over two timelines, written by rerun's own `FileSink`
    /// (with its footer).
    fn rerun_written(path: &Path) {
        let rec = rerun::RecordingStreamBuilder::new("roundview-test")
            .recording_id("footer")
            .save(path)
            .unwrap();
        for frame in 0..300i64 {
            rec.set_time_sequence("frame", frame);
            rec.set_duration_secs("time", frame as f64 / 25.0);
            for id in 0..(frame % 7) {
                let points = rerun::Points2D::new([(frame as f32, id as f32)]);
                rec.log(format!("world/agents/{id}"), &points).unwrap();
            }
            if frame % 50 == 0 {
                rec.flush_blocking().unwrap();
            }
        }
        rec.log_static("world/site", &rerun::TextDocument::new("site"))
            .unwrap();
        rec.flush_blocking().unwrap();
    }

    /// An error and its sources, as the command line prints them.
    fn chain(error: &VizError) -> String {
        let mut text = error.to_string();
        let mut source = std::error::Error::source(error);
        while let Some(cause) = source {
            text += &format!(": {cause}");
            source = cause.source();
        }
        text
    }

    /// A file `name` in a new folder, written by [`rerun_written`], and its bytes.
    fn written(name: &str) -> (tempfile::TempDir, std::path::PathBuf, Vec<u8>) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(name);
        rerun_written(&path);
        let bytes = std::fs::read(&path).unwrap();
        (dir, path, bytes)
    }

    /// The footer that a stream's stream footer points at.
    fn decode_footer(stream: &[u8]) -> RrdFooter {
        let stream_footer = &stream[stream.len() - StreamFooter::ENCODED_SIZE_BYTES..];
        let start = u64::from_le_bytes(stream_footer[..8].try_into().unwrap()) as usize;
        let len = u64::from_le_bytes(stream_footer[8..16].try_into().unwrap()) as usize;
        let footer = re_protos::log_msg::v1alpha1::RrdFooter::decode(&stream[start..start + len]);
        footer.unwrap().to_application(()).unwrap()
    }

    #[test]
    fn the_appended_footer_is_the_one_rerun_writes() {
        let (_dir, path, original) = written("a.rrd");
        // Cut rerun's tail off: its stream footer points at the footer, after an End header.
        let stream_footer = &original[original.len() - StreamFooter::ENCODED_SIZE_BYTES..];
        let footer_start = u64::from_le_bytes(stream_footer[..8].try_into().unwrap());
        let end = footer_start as usize - MessageHeader::ENCODED_SIZE_BYTES;
        assert!(end < original.len() - 1000, "a footer of a few chunks");
        std::fs::write(&path, &original[..end]).unwrap();
        append_footer(&path).unwrap();
        let appended = std::fs::read(&path).unwrap();
        assert!(
            appended[..end] == original[..end],
            "the stream itself is untouched"
        );
        // Rerun's own footers differ from run to run in the order of the schema's fields
        // (it gathers them in hash maps), and so by a few bytes of padding in length: the
        // same fields, and the same manifest rows.
        let (ours, theirs) = (decode_footer(&appended), decode_footer(&original));
        assert_eq!(ours.manifests.len(), 1);
        for (store, mine) in &ours.manifests {
            let rerun = &theirs.manifests[store];
            assert_eq!(mine.data, rerun.data);
            let fields = |m: &re_log_encoding::RawRrdManifest| {
                let mut f: Vec<_> = m.sorbet_schema.fields().iter().cloned().collect();
                f.sort_by(|a, b| a.name().cmp(b.name()));
                f
            };
            assert_eq!(fields(mine), fields(rerun));
            assert!(mine.data.num_rows() > 20, "{} chunks", mine.data.num_rows());
        }
        // A finished stream gets no second footer.
        let err = chain(&append_footer(&path).unwrap_err());
        assert!(err.contains("already finished"), "{err}");
        assert!(std::fs::read(&path).unwrap() == appended);
    }

    #[test]
    fn a_stream_cut_short_is_an_error_that_names_the_file() {
        let (_dir, path, bytes) = written("cut.rrd");
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let err = chain(&append_footer(&path).unwrap_err());
        assert!(
            err.contains("cut.rrd") && err.contains("cut short"),
            "{err}"
        );
        std::fs::write(&path, b"not a stream").unwrap();
        let err = chain(&append_footer(&path).unwrap_err());
        assert!(err.contains("cut.rrd"), "{err}");
    }
}
