//! LZF decompression (Marc Lehmann's format), as PCD's `binary_compressed` data uses it.
//!
//! A control byte below 32 starts a literal run of `control + 1` bytes. Otherwise its top 3
//! bits are a length (7: add the next byte) plus 2, and the low 5 bits with the next byte an
//! offset minus 1 back into what is already out; the copy may overlap what it writes.

/// `input` decompressed into exactly `size` bytes, or what is wrong with it, with the byte.
pub fn decompress(input: &[u8], size: usize) -> Result<Vec<u8>, String> {
    // A reference of 3 bytes gives at most 264: the size promised is the file's word.
    let mut out = Vec::with_capacity(size.min(input.len().saturating_mul(88)));
    let mut at = 0;
    let byte = |at: usize| {
        input
            .get(at)
            .copied()
            .ok_or_else(|| format!("the compressed data ends inside a run at byte {at}"))
    };
    while at < input.len() {
        let control = input[at] as usize;
        at += 1;
        if control < 32 {
            let run = control + 1;
            let Some(literal) = input.get(at..at + run) else {
                return Err(format!(
                    "a literal run of {run} bytes at byte {} passes the end ({} bytes)",
                    at - 1,
                    input.len()
                ));
            };
            if out.len() + run > size {
                return Err(format!("more than the {size} bytes promised, at byte {at}"));
            }
            out.extend_from_slice(literal);
            at += run;
            continue;
        }
        let mut len = control >> 5;
        if len == 7 {
            len += byte(at)? as usize;
            at += 1;
        }
        len += 2;
        let back = ((control & 0x1f) << 8) + byte(at)? as usize + 1;
        at += 1;
        if back > out.len() {
            return Err(format!(
                "a reference {back} bytes back at byte {}, with {} bytes out",
                at - 2,
                out.len()
            ));
        }
        if out.len() + len > size {
            return Err(format!("more than the {size} bytes promised, at byte {at}"));
        }
        let from = out.len() - back;
        for k in 0..len {
            out.push(out[from + k]);
        }
    }
    if out.len() != size {
        return Err(format!("{} bytes decompressed, {size} promised", out.len()));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn literals_and_overlapping_back_references_decompress() {
        // "abc", then 6 bytes from 3 back (overlapping: "abcabc"), then literal "Z".
        let input = [2, b'a', b'b', b'c', (4 << 5), 2, 0, b'Z'];
        assert_eq!(decompress(&input, 10).unwrap(), b"abcabcabcZ");
        // A long reference: length 7 + 10 + 2 = 19 of the one byte before.
        let input = [0, b'x', (7 << 5), 10, 0];
        assert_eq!(decompress(&input, 20).unwrap(), vec![b'x'; 20]);
    }

    #[test]
    fn bad_streams_name_the_byte() {
        assert!(decompress(&[5, 1, 2], 6).unwrap_err().contains("byte 0"));
        assert!(
            decompress(&[0, 1, (1 << 5), 9], 4)
                .unwrap_err()
                .contains("10 bytes back")
        );
        assert!(decompress(&[0, 1], 2).unwrap_err().contains("2 promised"));
        assert!(decompress(&[1, 1, 2], 1).unwrap_err().contains("promised"));
        assert!(
            decompress(&[0, 1, (1 << 5)], 4)
                .unwrap_err()
                .contains("ends inside")
        );
    }
}
