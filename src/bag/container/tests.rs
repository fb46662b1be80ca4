//! The container against the `mcap` crate's reader.

use std::borrow::Cow;

use super::*;

/// A message as written and as read: its channel, its log time and its bytes.
type Sent = (u16, u64, Vec<u8>);

/// A file of several chunks on two channels, an attachment and metadata among them.
fn written() -> (Vec<u8>, Vec<Sent>) {
    written_on(2)
}

fn written_on(threads: usize) -> (Vec<u8>, Vec<Sent>) {
    let mut writer = McapWriter::with_threads(Vec::new(), threads).unwrap();
    let schema = writer
        .add_schema("test.Bytes", "protobuf", b"schema")
        .unwrap();
    assert_eq!(
        writer
            .add_schema("test.Bytes", "protobuf", b"schema")
            .unwrap(),
        schema
    );
    let latched = BTreeMap::from([("latched".to_string(), "true".to_string())]);
    let a = writer
        .add_channel(schema, "/a", "protobuf", &latched)
        .unwrap();
    let b = writer
        .add_channel(0, "/b", "json", &BTreeMap::new())
        .unwrap();
    assert_eq!(
        writer
            .add_channel(schema, "/a", "protobuf", &latched)
            .unwrap(),
        a
    );
    writer
        .write_metadata(&Metadata {
            name: "first".into(),
            metadata: BTreeMap::from([("k".to_string(), "v".to_string())]),
        })
        .unwrap();
    writer
        .attach(&Attachment {
            log_time: 5,
            create_time: 6,
            name: "x.png".into(),
            media_type: "image/png".into(),
            data: Cow::Borrowed(b"not really a png"),
        })
        .unwrap();
    let mut sent = Vec::new();
    // About 13 MB: four chunks, the messages' bytes differing so that zstd has work.
    for i in 0..3300u64 {
        let channel = if i % 3 == 0 { b } else { a };
        let data: Vec<u8> = (0..4000u64)
            .map(|j| ((i * 31 + j * j) % 251) as u8)
            .collect();
        writer
            .write_encoded(
                &MessageHeader {
                    channel_id: channel,
                    sequence: i as u32,
                    log_time: 1000 + i * 40,
                    publish_time: 1000 + i * 40,
                },
                |out| out.extend_from_slice(&data),
            )
            .unwrap();
        sent.push((channel, 1000 + i * 40, data));
    }
    writer
        .write_metadata(&Metadata {
            name: "last".into(),
            metadata: BTreeMap::new(),
        })
        .unwrap();
    (writer.finish().unwrap(), sent)
}

#[test]
fn the_mcap_crate_reads_back_every_message_and_record() {
    let (file, sent) = written();
    let read: Vec<Sent> = mcap::MessageStream::new(&file)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.channel.id, m.log_time, m.data.into_owned())
        })
        .collect();
    assert_eq!(read, sent);
    let summary = mcap::Summary::read(&file).unwrap().unwrap();
    let stats = summary.stats.clone().unwrap();
    assert_eq!(
        (stats.message_count, stats.schema_count, stats.channel_count),
        (3300, 1, 2)
    );
    assert_eq!((stats.attachment_count, stats.metadata_count), (1, 2));
    assert_eq!(stats.chunk_count as usize, summary.chunk_indexes.len());
    assert!(summary.chunk_indexes.len() >= 3);
    assert_eq!(
        (stats.message_start_time, stats.message_end_time),
        (1000, 1000 + 3299 * 40)
    );
    assert_eq!(stats.channel_message_counts.values().sum::<u64>(), 3300);
    // Each chunk by its index, and each message by its message index.
    let mut by_chunks = 0;
    for index in &summary.chunk_indexes {
        let messages: Vec<_> = summary
            .stream_chunk(&file, index)
            .unwrap()
            .map(Result::unwrap)
            .collect();
        let first = messages.first().unwrap().log_time;
        assert_eq!(first, index.message_start_time);
        let indexed = summary.read_message_indexes(&file, index).unwrap();
        for (channel, entries) in indexed {
            for entry in entries {
                let message = summary.seek_message(&file, index, &entry).unwrap();
                assert_eq!(
                    (message.channel.id, message.log_time),
                    (channel.id, entry.log_time)
                );
            }
        }
        by_chunks += messages.len();
    }
    assert_eq!(by_chunks, 3300);
    let attachment = &summary.attachment_indexes[0];
    let read = mcap::read::attachment(&file, attachment).unwrap();
    assert_eq!(
        (read.name.as_str(), &read.data[..]),
        ("x.png", &b"not really a png"[..])
    );
    let names: Vec<_> = summary
        .metadata_indexes
        .iter()
        .map(|m| m.name.as_str())
        .collect();
    assert_eq!(names, ["first", "last"]);
    let first = mcap::read::metadata(&file, &summary.metadata_indexes[0]).unwrap();
    assert_eq!(first.metadata["k"], "v");
}

#[test]
fn the_data_section_and_the_summary_carry_their_crcs() {
    let (file, _) = written();
    // The footer: opcode, length, summary start, summary offset start, summary CRC, magic.
    let footer = file.len() - 8 - 29;
    assert_eq!(file[footer], op::FOOTER);
    let field = |at: usize| u64::from_le_bytes(file[at..at + 8].try_into().unwrap());
    let summary_start = field(footer + 9) as usize;
    let summary_crc = u32::from_le_bytes(file[footer + 25..footer + 29].try_into().unwrap());
    assert_eq!(
        crc32fast::hash(&file[summary_start..footer + 25]),
        summary_crc
    );
    // DataEnd (opcode, length 4, CRC) right before the summary.
    let data_end = summary_start - 13;
    assert_eq!(file[data_end], op::DATA_END);
    let crc = u32::from_le_bytes(file[data_end + 9..summary_start].try_into().unwrap());
    assert_eq!(crc32fast::hash(&file[..data_end]), crc);
    // A chunk whose records are damaged is refused by its CRC.
    let summary = mcap::Summary::read(&file).unwrap().unwrap();
    let index = &summary.chunk_indexes[1];
    let mut damaged = file.clone();
    let at = index.chunk_start_offset as usize + 60;
    damaged[at] ^= 0xff;
    let outcome: Result<Vec<_>, _> = summary
        .stream_chunk(&damaged, index)
        .and_then(|messages| messages.collect());
    assert!(outcome.is_err());
}

#[test]
fn the_file_is_the_same_whatever_the_number_of_compression_threads() {
    let (one, _) = written_on(1);
    assert_eq!(written_on(3).0, one);
    assert_eq!(written_on(2).0, one);
}

#[test]
fn unknown_ids_are_errors() {
    let mut writer = McapWriter::new(Vec::new()).unwrap();
    assert!(matches!(
        writer.add_channel(3, "/a", "json", &BTreeMap::new()),
        Err(McapError::UnknownSchema(..))
    ));
    let header = MessageHeader {
        channel_id: 1,
        sequence: 7,
        log_time: 0,
        publish_time: 0,
    };
    assert!(matches!(
        writer.write_encoded(&header, |_| {}),
        Err(McapError::UnknownChannel(7, 1))
    ));
}
