//! The writer against the `mcap` crate's readers: layouts, threads, whole messages, sizes.

use super::seal::zstd_compressor;
use super::*;
use crate::ros2::{PoseStamped, TFMessage};

#[test]
fn tuned_zstd_shrinks_point_clouds_at_least_as_much_and_round_trips() {
    let params = crate::synth::SynthParams {
        scans: 1,
        ..Default::default()
    };
    let world = crate::synth::world(&params);
    let lidar = crate::synth::LidarParams::default();
    let scan = crate::synth::simulate(&world.scene, &world.world_from_lidar[0], &lidar, 1);
    let bytes: &[u8] = bytemuck::cast_slice(&scan.points);
    for level in [2, 3] {
        let tuned = zstd_compressor(level).unwrap().compress(bytes).unwrap();
        let plain = zstd::bulk::Compressor::new(level)
            .unwrap()
            .compress(bytes)
            .unwrap();
        assert!(
            tuned.len() <= plain.len(),
            "level {level}: {} tuned, {} plain",
            tuned.len(),
            plain.len()
        );
        assert_eq!(zstd::decode_all(&tuned[..]).unwrap(), bytes);
    }
}

fn write_log(path: &Path, params: &WriterParams) -> Vec<(u16, u64, Vec<u8>)> {
    let mut log = LogWriter::create(path, params).unwrap();
    let a = log.add_channel::<TFMessage>("/a").unwrap();
    let b = log.add_channel::<PoseStamped>("/b").unwrap();
    assert_eq!(log.add_channel::<TFMessage>("/a").unwrap(), a);
    assert_eq!(log.add_channel::<TFMessage>("/c").unwrap(), 3);
    let mut written = Vec::new();
    for i in 0..200u64 {
        let channel = if i % 3 == 0 { b } else { a };
        let data: Vec<u8> = (0..(i * 97 % 5000)).map(|j| (i + j) as u8).collect();
        log.write(channel, 1_000 + i * 10, &data).unwrap();
        written.push((channel, 1_000 + i * 10, data));
    }
    log.finish().unwrap();
    written
}

fn check_log(bytes: &[u8], written: &[(u16, u64, Vec<u8>)], compression: &str) {
    // A linear read returns every message, in order, with its bytes.
    let linear: Vec<_> = mcap::MessageStream::new(bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.channel.id, m.log_time, m.data.into_owned())
        })
        .collect();
    assert_eq!(linear, written);

    // The summary agrees, and every message index entry finds its message.
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    let stats = summary.stats.as_ref().unwrap();
    assert_eq!(stats.message_count, written.len() as u64);
    assert_eq!(
        (stats.message_start_time, stats.message_end_time),
        (1_000, 2_990)
    );
    assert_eq!(summary.channels.len(), 3);
    assert_eq!(summary.schemas.len(), 2);
    assert!(summary.chunk_indexes.len() > 1);
    let mut found = 0;
    for chunk in &summary.chunk_indexes {
        assert_eq!(chunk.compression, compression);
        assert!(chunk.uncompressed_size <= 64 << 10);
        for (_, entries) in summary.read_message_indexes(bytes, chunk).unwrap() {
            for entry in entries {
                let m = summary.seek_message(bytes, chunk, &entry).unwrap();
                assert!(written.iter().any(|w| w.1 == m.log_time && w.2 == *m.data));
                found += 1;
            }
        }
    }
    assert_eq!(found, written.len());

    // The data-section and summary CRCs are those of the bytes.
    let footer = mcap::read::footer(bytes).unwrap();
    let summary_end = bytes.len() - mcap::MAGIC.len() - 4;
    let crc = u32::from_le_bytes(bytes[summary_end..summary_end + 4].try_into().unwrap());
    assert_eq!(
        crc,
        crc32fast::hash(&bytes[footer.summary_start as usize..summary_end])
    );
    let data_end = footer.summary_start as usize - 13;
    assert_eq!(bytes[data_end], op::DATA_END);
    let data_crc = u32::from_le_bytes(bytes[data_end + 9..data_end + 13].try_into().unwrap());
    assert_eq!(data_crc, crc32fast::hash(&bytes[..data_end]));
}

#[test]
fn a_multi_chunk_log_reads_back_linearly_and_through_its_indexes() {
    let dir = tempfile::tempdir().unwrap();
    for (compression, name) in [
        (Compression::Zstd, "zstd"),
        (Compression::Lz4, "lz4"),
        (Compression::None, ""),
    ] {
        let path = dir.path().join(format!("{name}.mcap"));
        let params = WriterParams {
            compression,
            chunk_size: 64 << 10,
            threads: 3,
            ..Default::default()
        };
        let written = write_log(&path, &params);
        check_log(&std::fs::read(&path).unwrap(), &written, name);
    }
}

#[test]
fn the_thread_count_does_not_change_the_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let (one, four) = (dir.path().join("1.mcap"), dir.path().join("4.mcap"));
    let params = |threads| WriterParams {
        chunk_size: 64 << 10,
        threads,
        ..Default::default()
    };
    write_log(&one, &params(1));
    write_log(&four, &params(4));
    assert!(std::fs::read(one).unwrap() == std::fs::read(four).unwrap());
}

#[test]
fn messages_handed_over_whole_are_written_as_if_copied() {
    let dir = tempfile::tempdir().unwrap();
    for compression in [Compression::None, Compression::Zstd, Compression::Lz4] {
        let params = WriterParams {
            compression,
            chunk_size: 1 << 20,
            threads: 2,
            ..Default::default()
        };
        let (copied, whole) = (
            dir.path().join("copied.mcap"),
            dir.path().join("whole.mcap"),
        );
        let mut a = LogWriter::create(&copied, &params).unwrap();
        let mut b = LogWriter::create(&whole, &params).unwrap();
        let (ca, cb) = (
            a.add_channel::<TFMessage>("/a").unwrap(),
            b.add_channel::<TFMessage>("/a").unwrap(),
        );
        // Large bodies (some with their CRC, some without; two in a row; one first in its
        // chunk, one larger than a chunk) between small messages, and small ones whole.
        let sizes = [
            10,
            300 << 10,
            20,
            400 << 10,
            500 << 10,
            7,
            2 << 20,
            300 << 10,
            1000,
        ];
        let mut large = Vec::new();
        let mut returned = Vec::new();
        for (i, &size) in sizes.iter().enumerate() {
            let data: Vec<u8> = (0..size).map(|j| (i * 31 + j * 7) as u8).collect();
            let t = 100 + i as u64;
            a.write(ca, t, &data).unwrap();
            if size >= OWNED_MIN {
                large.push(data.clone());
            }
            let crc = (i % 2 == 0).then(|| {
                let mut crc = crc32fast::Hasher::new();
                crc.update(&data);
                crc
            });
            b.write_owned(cb, t, data, crc).unwrap();
            returned.extend(
                b.take_returned()
                    .into_iter()
                    .filter(|r| r.len() >= OWNED_MIN),
            );
        }
        a.finish().unwrap();
        b.finish().unwrap();
        let (copied, whole) = (
            std::fs::read(copied).unwrap(),
            std::fs::read(whole).unwrap(),
        );
        assert!(copied == whole, "{compression:?}: the files differ");
        let read: Vec<usize> = mcap::MessageStream::new(&whole)
            .unwrap()
            .map(|m| m.unwrap().data.len())
            .collect();
        assert_eq!(read, sizes);
        // The buffers come back in order, once written.
        assert!(!returned.is_empty(), "{compression:?}: none came back");
        assert_eq!(returned[..], large[..returned.len()], "{compression:?}");
    }
}

#[test]
fn a_message_larger_than_a_chunk_gets_a_chunk_of_its_own() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("big.mcap");
    let params = WriterParams {
        chunk_size: 1 << 10,
        ..Default::default()
    };
    let mut log = LogWriter::create(&path, &params).unwrap();
    let a = log.add_channel::<TFMessage>("/a").unwrap();
    log.write(a, 1, &[7u8; 10]).unwrap();
    log.write(a, 2, &[8u8; 5000]).unwrap();
    log.write(a, 3, &[9u8; 10]).unwrap();
    log.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert_eq!(summary.chunk_indexes.len(), 3);
    assert_eq!(mcap::MessageStream::new(&bytes).unwrap().count(), 3);
}

#[test]
fn an_unfinished_log_leaves_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.mcap");
    let mut log = LogWriter::create(&path, &WriterParams::default()).unwrap();
    let a = log.add_channel::<TFMessage>("/a").unwrap();
    log.write(a, 1, b"abc").unwrap();
    drop(log);
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

/// Writes messages of 10 to 5000 bytes through `write_with`, in pieces of 7 bytes, into
/// chunks of 1 KiB, after schemas and channels added in between.
fn write_pieces(path: &Path, compression: Compression) -> Vec<(u16, u64, Vec<u8>)> {
    let params = WriterParams {
        compression,
        chunk_size: 1 << 10,
        ..Default::default()
    };
    let mut log = LogWriter::create(path, &params).unwrap();
    let a = log.add_channel::<TFMessage>("/a").unwrap();
    let mut written = Vec::new();
    for i in 0..40u64 {
        let channel = if i == 20 {
            // A channel added just before a large message goes in its chunk.
            log.add_channel::<PoseStamped>("/b").unwrap()
        } else {
            a
        };
        let len = [10, 5000, 900, 3000][i as usize % 4] + i as usize;
        let data: Vec<u8> = (0..len).map(|j| (i as usize * 31 + j * j) as u8).collect();
        log.write_with(channel, 100 + i, len, &mut |out| {
            data.chunks(7).try_for_each(|piece| out.write_all(piece))
        })
        .unwrap();
        written.push((channel, 100 + i, data));
    }
    log.finish().unwrap();
    written
}

#[test]
fn messages_made_piece_by_piece_read_back_whole_in_any_compression() {
    let dir = tempfile::tempdir().unwrap();
    for compression in [Compression::Zstd, Compression::Lz4, Compression::None] {
        let path = dir.path().join(format!("{compression:?}.mcap"));
        let written = write_pieces(&path, compression);
        let bytes = std::fs::read(&path).unwrap();
        let linear: Vec<_> = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| {
                let m = m.unwrap();
                (m.channel.id, m.log_time, m.data.into_owned())
            })
            .collect();
        assert_eq!(linear, written, "{compression:?}");
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        assert_eq!(summary.stats.as_ref().unwrap().message_count, 40);
        let mut found = 0;
        for chunk in &summary.chunk_indexes {
            assert_eq!(chunk.compression, compression.record_name());
            for (_, entries) in summary.read_message_indexes(&bytes, chunk).unwrap() {
                for entry in entries {
                    let m = summary.seek_message(&bytes, chunk, &entry).unwrap();
                    assert_eq!(written[(m.log_time - 100) as usize].2, *m.data);
                    found += 1;
                }
            }
        }
        assert_eq!(found, 40, "{compression:?}");
        let footer = mcap::read::footer(&bytes).unwrap();
        let data_end = footer.summary_start as usize - 13;
        let data_crc = u32::from_le_bytes(bytes[data_end + 9..data_end + 13].try_into().unwrap());
        assert_eq!(
            data_crc,
            crc32fast::hash(&bytes[..data_end]),
            "{compression:?}"
        );
    }
}

#[test]
fn a_message_made_piece_by_piece_is_never_whole_in_the_chunk() {
    // The large messages have chunks of their own, holding each one message.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("big.mcap");
    write_pieces(&path, Compression::Zstd);
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let mut alone = 0;
    for chunk in &summary.chunk_indexes {
        let entries: Vec<_> = summary
            .read_message_indexes(&bytes, chunk)
            .unwrap()
            .into_values()
            .flatten()
            .collect();
        let sizes: Vec<usize> = entries
            .iter()
            .map(|e| summary.seek_message(&bytes, chunk, e).unwrap().data.len())
            .collect();
        if sizes.iter().any(|&n| n > 1 << 10) {
            assert_eq!(
                sizes.len(),
                1,
                "a large message shares its chunk: {sizes:?}"
            );
            alone += 1;
        }
    }
    assert_eq!(alone, 20, "5000- and 3000-byte messages");
}

#[test]
fn small_messages_made_piece_by_piece_are_the_bytes_of_whole_ones() {
    let dir = tempfile::tempdir().unwrap();
    let mut logs = Vec::new();
    for pieces in [false, true] {
        let path = dir.path().join(format!("{pieces}.mcap"));
        let mut log = LogWriter::create(&path, &WriterParams::default()).unwrap();
        let a = log.add_channel::<TFMessage>("/a").unwrap();
        for i in 0..50u64 {
            let data = vec![i as u8; 1000 + i as usize];
            if pieces {
                log.write_with(a, i, data.len(), &mut |out| out.write_all(&data))
                    .unwrap();
            } else {
                log.write(a, i, &data).unwrap();
            }
        }
        log.finish().unwrap();
        logs.push(std::fs::read(&path).unwrap());
    }
    assert_eq!(logs[0], logs[1]);
}
