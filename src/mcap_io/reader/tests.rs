//! The reader's message order and chunk choice on logs the `mcap` crate writes.

use super::*;

/// A log of `topics` whose chunks hold `chunks`' messages (topic, log time), one chunk
/// each, in that order, compressed with zstd or not. Each message's sequence number is its
/// place in the file, and its data that number.
fn write_log(
    path: &Path,
    topics: &[&str],
    chunks: &[Vec<(usize, u64)>],
    compression: Option<mcap::Compression>,
) {
    let file = std::io::BufWriter::new(File::create(path).unwrap());
    let mut log = mcap::WriteOptions::new()
        .compression(compression)
        .chunk_size(None)
        .create(file)
        .unwrap();
    let schema = log.add_schema("s", "ros2msg", b"uint8 x").unwrap();
    let channels: Vec<u16> = (topics.iter())
        .map(|t| {
            log.add_channel(schema, t, "cdr", &Default::default())
                .unwrap()
        })
        .collect();
    let mut sequence = 0u32;
    for chunk in chunks {
        for &(topic, log_time) in chunk {
            let header = mcap::records::MessageHeader {
                channel_id: channels[topic],
                sequence,
                log_time,
                publish_time: log_time + 1,
            };
            log.write_to_known_channel(&header, &sequence.to_le_bytes())
                .unwrap();
            sequence += 1;
        }
        log.flush().unwrap();
    }
    log.finish().unwrap();
}

#[test]
fn a_pass_over_some_topics_skips_the_chunks_without_them() {
    // Chunks of /a, of /b, and of both, apart in time.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("topics.mcap");
    let chunks = [
        vec![(0, 0), (0, 1)],
        vec![(1, 2)],
        vec![(1, 3), (0, 4)],
        vec![(1, 5)],
    ];
    write_log(&path, &["/a", "/b"], &chunks, None);
    let reader = LogReader::open(&path).unwrap();
    for (topics, chunks_read, times) in [
        (Some(&["/a"][..]), 2, vec![0, 1, 3, 4]),
        (Some(&["/b"][..]), 3, vec![2, 3, 4, 5]),
        (Some(&[][..]), 0, vec![]),
        (None, 4, vec![0, 1, 2, 3, 4, 5]),
    ] {
        for readers in [0, 1, 2] {
            let (mut read, mut seen) = (0, Vec::new());
            reader
                .for_each_read_ahead_of(topics, readers, |event| {
                    match event {
                        LogEvent::Chunk(_) => read += 1,
                        LogEvent::Message(m) => seen.push(m.log_time),
                        LogEvent::Damaged(d) => panic!("{d}"),
                    }
                    Ok(())
                })
                .unwrap();
            assert_eq!(
                (read, &seen),
                (chunks_read, &times),
                "{topics:?}, {readers} readers"
            );
        }
    }
}

#[test]
fn messages_come_by_log_time_then_file_order_however_the_chunks_lie() {
    let cases: [&[&[u64]]; 4] = [
        // Apart, with a time shared across a chunk boundary.
        &[&[0, 10, 20], &[20, 30], &[40]],
        // Out of order within a chunk, with ties.
        &[&[0, 30, 10, 10, 5], &[30, 40]],
        // Overlapping: merged.
        &[&[0, 50], &[10, 60], &[5, 70]],
        // Written out of time order, apart once sorted by time.
        &[&[20, 30], &[0, 10]],
    ];
    let dir = tempfile::tempdir().unwrap();
    for (n, chunks) in cases.iter().enumerate() {
        for compression in [None, Some(mcap::Compression::Zstd)] {
            let path = dir.path().join(format!("{n}.mcap"));
            let in_chunks: Vec<Vec<(usize, u64)>> = (chunks.iter())
                .map(|c| c.iter().map(|&t| (0, t)).collect())
                .collect();
            write_log(&path, &["/t"], &in_chunks, compression);
            let mut expected: Vec<(u32, u64)> = chunks
                .iter()
                .flat_map(|c| c.iter())
                .enumerate()
                .map(|(i, &t)| (i as u32, t))
                .collect();
            expected.sort_by_key(|&(_, t)| t);
            let reader = LogReader::open(&path).unwrap();
            for readers in [0, 1, 2] {
                let mut seen = Vec::new();
                let mut chunks_seen = 0;
                reader
                    .for_each_read_ahead(readers, |event| {
                        match event {
                            LogEvent::Chunk(_) => chunks_seen += 1,
                            LogEvent::Message(m) => {
                                assert_eq!(m.data, m.sequence.to_le_bytes());
                                assert_eq!(m.publish_time, m.log_time + 1);
                                assert_eq!(m.channel.topic, "/t");
                                seen.push((m.sequence, m.log_time));
                            }
                            LogEvent::Damaged(d) => panic!("{d}"),
                        }
                        Ok(())
                    })
                    .unwrap();
                assert_eq!(
                    seen, expected,
                    "case {n}, {readers} readers, {compression:?}"
                );
                assert_eq!(chunks_seen, chunks.len());
            }
        }
    }
}
