//! The two wire formats of ROS messages, behind one reader.
//!
//! - ROS1 serialization: little-endian, no padding, `time` as two `uint32` (secs, nsecs), strings and
//!   arrays prefixed with a `uint32` length (strings without a terminating NUL), and a `uint32 seq` at the
//!   start of every `std_msgs/Header`.
//! - CDR (ROS2, XCDR1 plain encapsulation): a 4-byte encapsulation header (`00 00` big-endian, `00 01`
//!   little-endian, then two option bytes); every primitive is aligned to its size relative to the end of
//!   that header; strings carry their terminating NUL in the length; `builtin_interfaces/Time` is
//!   (`int32 sec`, `uint32 nanosec`); headers have no `seq`.
//!
//! The message decoders in [`super::messages`] are written once against [`Wire`], so the same code reads
//! both formats.

use super::DecodeError;

/// The serialization of a message's bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Encoding {
    /// ROS1 serialization (`.bag`, MCAP `ros1`).
    Ros1,
    /// CDR (ROS2 `.db3`, MCAP `cdr`).
    Cdr,
}

impl Encoding {
    /// The encoding of an MCAP channel's `message_encoding` or a rosbag2 `serialization_format`.
    pub fn from_name(name: &str) -> Option<Encoding> {
        match name {
            "ros1" => Some(Encoding::Ros1),
            "cdr" => Some(Encoding::Cdr),
            _ => None,
        }
    }
    /// Name as MCAP writes it.
    pub fn as_str(self) -> &'static str {
        match self {
            Encoding::Ros1 => "ros1",
            Encoding::Cdr => "cdr",
        }
    }
}

/// A cursor over one serialized message.
pub struct Wire<'a> {
    buf: &'a [u8],
    pos: usize,
    /// Offset that alignment is counted from (after the CDR encapsulation header).
    base: usize,
    /// CDR aligns primitives; ROS1 does not.
    aligned: bool,
    big_endian: bool,
    encoding: Encoding,
}

impl<'a> Wire<'a> {
    /// A reader over `data` in `encoding` (for CDR, checks the encapsulation header).
    pub fn new(data: &'a [u8], encoding: Encoding) -> Result<Self, DecodeError> {
        match encoding {
            Encoding::Ros1 => Ok(Wire {
                buf: data,
                pos: 0,
                base: 0,
                aligned: false,
                big_endian: false,
                encoding,
            }),
            Encoding::Cdr => {
                if data.len() < 4 {
                    return Err(DecodeError::new(
                        "encapsulation header",
                        0,
                        format!("{} bytes, a CDR message has at least 4", data.len()),
                    ));
                }
                let big_endian = match (data[0], data[1]) {
                    (0, 0) => true,
                    (0, 1) => false,
                    (a, b) => {
                        return Err(DecodeError::new(
                            "encapsulation header",
                            0,
                            format!(
                                "representation {a:#04x} {b:#04x}: only plain CDR (00 00 big-endian, 00 01 \
                                 little-endian) is supported, not parameter lists or XCDR2"
                            ),
                        ));
                    }
                };
                Ok(Wire {
                    buf: data,
                    pos: 4,
                    base: 4,
                    aligned: true,
                    big_endian,
                    encoding,
                })
            }
        }
    }

    /// The wire format.
    pub fn encoding(&self) -> Encoding {
        self.encoding
    }

    /// Current byte offset in the message.
    pub fn position(&self) -> usize {
        self.pos
    }

    /// Bytes left after the cursor.
    pub fn remaining(&self) -> usize {
        self.buf.len().saturating_sub(self.pos)
    }

    fn align(&mut self, n: usize) {
        if self.aligned {
            let off = self.pos - self.base;
            self.pos += (n - off % n) % n;
        }
    }

    fn take(&mut self, n: usize, field: &'static str) -> Result<&'a [u8], DecodeError> {
        if self.pos > self.buf.len() || self.buf.len() - self.pos < n {
            return Err(DecodeError::new(
                field,
                self.pos,
                format!(
                    "needs {n} bytes, the message ends after {} (truncated or not this type)",
                    self.remaining()
                ),
            ));
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn array<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N], DecodeError> {
        self.align(N);
        let s = self.take(N, field)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        if self.big_endian {
            a.reverse();
        }
        Ok(a)
    }

    /// A `uint8` (also `byte`, `char`).
    pub fn u8(&mut self, field: &'static str) -> Result<u8, DecodeError> {
        Ok(self.take(1, field)?[0])
    }

    /// A `bool` (one byte).
    pub fn bool(&mut self, field: &'static str) -> Result<bool, DecodeError> {
        Ok(self.u8(field)? != 0)
    }

    /// A `uint32`.
    pub fn u32(&mut self, field: &'static str) -> Result<u32, DecodeError> {
        self.array::<4>(field).map(u32::from_le_bytes)
    }

    /// An `int32`.
    pub fn i32(&mut self, field: &'static str) -> Result<i32, DecodeError> {
        self.array::<4>(field).map(i32::from_le_bytes)
    }

    /// A `float64`.
    pub fn f64(&mut self, field: &'static str) -> Result<f64, DecodeError> {
        self.array::<8>(field).map(f64::from_le_bytes)
    }

    /// Several `float64` in a row (a fixed-size array or a struct of doubles).
    pub fn f64s<const N: usize>(&mut self, field: &'static str) -> Result<[f64; N], DecodeError> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64(field)?;
        }
        Ok(out)
    }

    /// The length of a sequence whose elements take at least `min_element_bytes` each (checked against the
    /// bytes left, so a corrupt length fails here instead of allocating).
    pub fn sequence_len(
        &mut self,
        field: &'static str,
        min_element_bytes: usize,
    ) -> Result<usize, DecodeError> {
        let at = self.pos;
        let n = self.u32(field)? as usize;
        if n.saturating_mul(min_element_bytes) > self.remaining() {
            return Err(DecodeError::new(
                field,
                at,
                format!(
                    "sequence of {n} elements does not fit in the {} bytes left (truncated or not this type)",
                    self.remaining()
                ),
            ));
        }
        Ok(n)
    }

    /// A `string`.
    pub fn string(&mut self, field: &'static str) -> Result<String, DecodeError> {
        let at = self.pos;
        let n = self.sequence_len(field, 1)?;
        let mut bytes = self.take(n, field)?;
        if self.encoding == Encoding::Cdr {
            // The length counts the terminating NUL.
            match bytes.split_last() {
                Some((0, rest)) => bytes = rest,
                Some(_) => {
                    return Err(DecodeError::new(
                        field,
                        at,
                        "CDR string without its terminating NUL",
                    ));
                }
                None => {}
            }
        }
        String::from_utf8(bytes.to_vec())
            .map_err(|e| DecodeError::new(field, at, format!("not UTF-8: {e}")))
    }

    /// A `string[]`.
    pub fn strings(&mut self, field: &'static str) -> Result<Vec<String>, DecodeError> {
        let n = self.sequence_len(field, 4)?;
        (0..n).map(|_| self.string(field)).collect()
    }

    /// A `float64[]`.
    pub fn f64_sequence(&mut self, field: &'static str) -> Result<Vec<f64>, DecodeError> {
        let n = self.sequence_len(field, 8)?;
        if n == 0 {
            return Ok(Vec::new());
        }
        self.align(8);
        let bytes = self.take(n * 8, field)?;
        let big = self.big_endian;
        Ok(bytes
            .chunks_exact(8)
            .map(|c| {
                let mut a = [0u8; 8];
                a.copy_from_slice(c);
                if big {
                    f64::from_be_bytes(a)
                } else {
                    f64::from_le_bytes(a)
                }
            })
            .collect())
    }

    /// A `uint8[]` (borrowed, not copied).
    pub fn byte_sequence(&mut self, field: &'static str) -> Result<&'a [u8], DecodeError> {
        let n = self.sequence_len(field, 1)?;
        self.take(n, field)
    }

    /// A `time` (ROS1: `uint32 secs, uint32 nsecs`; ROS2 `builtin_interfaces/Time`: `int32 sec, uint32
    /// nanosec`).
    pub fn time(&mut self, field: &'static str) -> Result<super::Stamp, DecodeError> {
        let sec = match self.encoding {
            Encoding::Ros1 => i64::from(self.u32(field)?),
            Encoding::Cdr => i64::from(self.i32(field)?),
        };
        let nsec = self.u32(field)?;
        Ok(super::Stamp { sec, nsec })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cdr_aligns_relative_to_the_encapsulation_header() {
        // 00 01 (LE) 00 00 | u8 7 | pad 3 | u32 5 | pad 0 | f64 1.5 (offset 8 from base -> aligned)
        let mut b = vec![0, 1, 0, 0, 7, 0, 0, 0];
        b.extend(5u32.to_le_bytes());
        b.extend(1.5f64.to_le_bytes());
        let mut w = Wire::new(&b, Encoding::Cdr).unwrap();
        assert_eq!(w.u8("a").unwrap(), 7);
        assert_eq!(w.u32("b").unwrap(), 5);
        assert_eq!(w.f64("c").unwrap(), 1.5);
        assert_eq!(w.remaining(), 0);
    }

    #[test]
    fn big_endian_cdr_and_ros1_strings() {
        let mut b = vec![0, 0, 0, 0];
        b.extend(3u32.to_be_bytes());
        b.extend(b"ab\0");
        let mut w = Wire::new(&b, Encoding::Cdr).unwrap();
        assert_eq!(w.string("s").unwrap(), "ab");
        let mut r = 2u32.to_le_bytes().to_vec();
        r.extend(b"ab");
        let mut w = Wire::new(&r, Encoding::Ros1).unwrap();
        assert_eq!(w.string("s").unwrap(), "ab");
    }

    #[test]
    fn corrupt_lengths_and_truncation_are_errors() {
        let mut b = vec![0, 1, 0, 0];
        b.extend(1_000_000u32.to_le_bytes());
        let mut w = Wire::new(&b, Encoding::Cdr).unwrap();
        let e = w.f64_sequence("position").unwrap_err().to_string();
        assert!(e.contains("position") && e.contains("1000000"), "{e}");
        let mut w = Wire::new(&[0, 1, 0, 0, 1], Encoding::Cdr).unwrap();
        assert!(w.u32("x").unwrap_err().to_string().contains("truncated"));
        assert!(Wire::new(&[0, 7, 0, 0], Encoding::Cdr).is_err());
    }
}
