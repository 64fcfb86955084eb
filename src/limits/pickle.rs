//! A pre-scan of a pickle's opcode stream that bounds the size of the value it decodes to, before
//! `serde-pickle` builds it.
//!
//! `serde-pickle` resolves every memo reference (`GET`, `BINGET`, `LONG_BINGET`) by cloning the memoized
//! value, so a pickle of a few hundred bytes that nests references (`L1 = [L0, L0]; L2 = [L1, L1]; ...`)
//! decodes to a value exponentially larger than itself. The scan runs the pickle machine on sizes only:
//! each stack item is an estimated decoded size in bytes (a memo reference stays a reference until it is
//! put into a container, as in `serde-pickle`), and the scan fails as soon as one value exceeds the limit.
//!
//! Opcode arguments follow CPython's `Lib/pickletools.py` (protocols 0 to 5). A stream the scan does not
//! understand (an unknown opcode, a truncation) is left for `serde-pickle` to report.

use std::collections::HashMap;

/// Estimated bytes of one decoded `serde_pickle::Value` node besides its payload.
const NODE_BYTES: u64 = 48;

#[derive(Clone, Copy)]
enum Item {
    Size(u64),
    Memo(u64),
}

struct Machine {
    stack: Vec<Item>,
    marks: Vec<usize>,
    memo: HashMap<u64, u64>,
    limit: u64,
}

/// A pickle that decodes to more than the memory limit allows.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TooLarge {
    /// A value on the stack would exceed the limit.
    #[error(
        "the pickle decodes to more than {limit} bytes (a value of about {size} bytes is built at byte {pos}; memo references are expanded by copying)"
    )]
    Value {
        /// The limit in bytes.
        limit: u64,
        /// The estimated size of the value.
        size: u64,
        /// The byte offset of the opcode that builds it.
        pos: usize,
    },
    /// A container would grow past the limit.
    #[error(
        "the pickle decodes to more than {limit} bytes (a container grows to about {size} bytes at byte {pos}; memo references are expanded by copying)"
    )]
    Container {
        /// The limit in bytes.
        limit: u64,
        /// The estimated size of the container.
        size: u64,
        /// The byte offset of the opcode that grows it.
        pos: usize,
    },
}

/// Why the scan stopped early.
enum Stop {
    /// The value would exceed the limit.
    TooLarge(TooLarge),
    /// The stream is malformed in a way `serde-pickle` reports better.
    Defer,
}

impl Machine {
    fn size(&self, item: Item) -> u64 {
        match item {
            Item::Size(s) => s,
            Item::Memo(id) => self.memo.get(&id).copied().unwrap_or(NODE_BYTES),
        }
    }
    fn push(&mut self, size: u64, pos: usize) -> Result<(), Stop> {
        if size > self.limit {
            return Err(Stop::TooLarge(TooLarge::Value {
                limit: self.limit,
                size,
                pos,
            }));
        }
        self.stack.push(Item::Size(size));
        Ok(())
    }
    fn pop(&mut self) -> Result<u64, Stop> {
        let item = self.stack.pop().ok_or(Stop::Defer)?;
        Ok(self.size(item))
    }
    fn pop_mark(&mut self) -> Result<u64, Stop> {
        let mark = self.marks.pop().ok_or(Stop::Defer)?;
        if mark > self.stack.len() {
            return Err(Stop::Defer);
        }
        let items: Vec<Item> = self.stack.drain(mark..).collect();
        Ok(items
            .into_iter()
            .fold(0u64, |a, i| a.saturating_add(self.size(i))))
    }
    /// Adds `extra` bytes to the stack top (APPEND, SETITEM, BUILD and their batch forms).
    fn grow_top(&mut self, extra: u64, pos: usize) -> Result<(), Stop> {
        let top = *self.stack.last().ok_or(Stop::Defer)?;
        let new = self.size(top).saturating_add(extra);
        if new > self.limit {
            return Err(Stop::TooLarge(TooLarge::Container {
                limit: self.limit,
                size: new,
                pos,
            }));
        }
        match top {
            Item::Memo(id) => {
                self.memo.insert(id, new);
            }
            Item::Size(_) => {
                if let Some(last) = self.stack.last_mut() {
                    *last = Item::Size(new);
                }
            }
        }
        Ok(())
    }
    fn memoize(&mut self, id: u64) -> Result<(), Stop> {
        let top = self.stack.pop().ok_or(Stop::Defer)?;
        let size = self.size(top);
        self.memo.insert(id, size);
        self.stack.push(Item::Memo(id));
        Ok(())
    }
}

/// Checks that the pickle `bytes` decodes to at most `limit` bytes (estimated); the error says why not.
pub fn check(bytes: &[u8], limit: u64) -> Result<(), TooLarge> {
    let mut m = Machine {
        stack: Vec::new(),
        marks: Vec::new(),
        memo: HashMap::new(),
        limit,
    };
    match run(&mut m, bytes) {
        Err(Stop::TooLarge(message)) => Err(message),
        _ => Ok(()),
    }
}

fn take(bytes: &[u8], pos: &mut usize, n: usize) -> Result<u64, Stop> {
    let end = pos
        .checked_add(n)
        .filter(|&e| e <= bytes.len())
        .ok_or(Stop::Defer)?;
    let mut v = 0u64;
    for (i, b) in bytes[*pos..end].iter().enumerate().take(8) {
        v |= u64::from(*b) << (8 * i);
    }
    *pos = end;
    Ok(v)
}

fn skip(bytes: &[u8], pos: &mut usize, n: u64) -> Result<(), Stop> {
    let n = usize::try_from(n).map_err(|_| Stop::Defer)?;
    let end = pos
        .checked_add(n)
        .filter(|&e| e <= bytes.len())
        .ok_or(Stop::Defer)?;
    *pos = end;
    Ok(())
}

fn line<'a>(bytes: &'a [u8], pos: &mut usize) -> Result<&'a [u8], Stop> {
    let rest = &bytes[*pos..];
    let n = rest.iter().position(|&b| b == b'\n').ok_or(Stop::Defer)?;
    *pos += n + 1;
    Ok(&rest[..n])
}

fn run(m: &mut Machine, bytes: &[u8]) -> Result<(), Stop> {
    let mut pos = 0usize;
    while pos < bytes.len() {
        let at = pos;
        let op = bytes[pos];
        pos += 1;
        let payload = |n: u64| NODE_BYTES.saturating_add(n);
        match op {
            b'.' => return Ok(()),               // STOP
            b'(' => m.marks.push(m.stack.len()), // MARK
            b'0' => drop(m.pop()?),              // POP
            b'1' => drop(m.pop_mark()?),         // POP_MARK
            b'2' => {
                // DUP
                let top = *m.stack.last().ok_or(Stop::Defer)?;
                let s = m.size(top);
                m.push(s, at)?;
            }
            // Constants without arguments: NONE, NEWTRUE, NEWFALSE, EMPTY_DICT, EMPTY_LIST, EMPTY_TUPLE,
            // EMPTY_SET, NEXT_BUFFER.
            b'N' | 0x88 | 0x89 | b'}' | b']' | b')' | 0x8f | 0x97 => m.push(NODE_BYTES, at)?,
            0x98 => {} // READONLY_BUFFER
            // One-line arguments: INT, LONG, FLOAT, STRING, UNICODE, PERSID.
            b'I' | b'L' | b'F' | b'S' | b'V' | b'P' => {
                let l = line(bytes, &mut pos)?;
                m.push(payload(l.len() as u64), at)?;
            }
            b'c' => {
                // GLOBAL: module and name lines
                line(bytes, &mut pos)?;
                line(bytes, &mut pos)?;
                m.push(NODE_BYTES, at)?;
            }
            b'i' => {
                // INST: module and name lines, arguments since the mark
                line(bytes, &mut pos)?;
                line(bytes, &mut pos)?;
                let args = m.pop_mark()?;
                m.push(NODE_BYTES.saturating_add(args), at)?;
            }
            b'g' => {
                // GET
                let l = line(bytes, &mut pos)?;
                let id = std::str::from_utf8(l)
                    .ok()
                    .and_then(|t| t.trim().parse().ok());
                m.stack.push(Item::Memo(id.ok_or(Stop::Defer)?));
            }
            b'p' => {
                // PUT
                let l = line(bytes, &mut pos)?;
                let id = std::str::from_utf8(l)
                    .ok()
                    .and_then(|t| t.trim().parse().ok());
                m.memoize(id.ok_or(Stop::Defer)?)?;
            }
            b'K' | 0x82 => {
                // BININT1, EXT1
                take(bytes, &mut pos, 1)?;
                m.push(NODE_BYTES, at)?;
            }
            b'M' | 0x83 => {
                // BININT2, EXT2
                take(bytes, &mut pos, 2)?;
                m.push(NODE_BYTES, at)?;
            }
            b'J' | 0x84 => {
                // BININT, EXT4
                take(bytes, &mut pos, 4)?;
                m.push(NODE_BYTES, at)?;
            }
            b'G' => {
                // BINFLOAT
                take(bytes, &mut pos, 8)?;
                m.push(NODE_BYTES, at)?;
            }
            // Counted data, 1-byte length: SHORT_BINSTRING, SHORT_BINBYTES, SHORT_BINUNICODE, LONG1.
            b'U' | b'C' | 0x8c | 0x8a => {
                let n = take(bytes, &mut pos, 1)?;
                skip(bytes, &mut pos, n)?;
                m.push(payload(n), at)?;
            }
            // 4-byte length: BINSTRING, BINBYTES, BINUNICODE, LONG4.
            b'T' | b'B' | b'X' | 0x8b => {
                let n = take(bytes, &mut pos, 4)?;
                skip(bytes, &mut pos, n)?;
                m.push(payload(n), at)?;
            }
            // 8-byte length: BINUNICODE8, BINBYTES8, BYTEARRAY8.
            0x8d | 0x8e | 0x96 => {
                let n = take(bytes, &mut pos, 8)?;
                skip(bytes, &mut pos, n)?;
                m.push(payload(n), at)?;
            }
            0x80 => drop(take(bytes, &mut pos, 1)?), // PROTO
            0x95 => drop(take(bytes, &mut pos, 8)?), // FRAME (its opcodes follow inline)
            b'h' => {
                // BINGET
                let id = take(bytes, &mut pos, 1)?;
                m.stack.push(Item::Memo(id));
            }
            b'j' => {
                // LONG_BINGET
                let id = take(bytes, &mut pos, 4)?;
                m.stack.push(Item::Memo(id));
            }
            b'q' => {
                // BINPUT
                let id = take(bytes, &mut pos, 1)?;
                m.memoize(id)?;
            }
            b'r' => {
                // LONG_BINPUT
                let id = take(bytes, &mut pos, 4)?;
                m.memoize(id)?;
            }
            0x94 => {
                // MEMOIZE: the next free id
                let id = m.memo.len() as u64;
                m.memoize(id)?;
            }
            b'Q' => {
                // BINPERSID
                m.pop()?;
                m.push(NODE_BYTES, at)?;
            }
            b'R' | 0x81 => {
                // REDUCE, NEWOBJ: two items become one (serde-pickle keeps the arguments)
                let a = m.pop()?;
                let b = m.pop()?;
                m.push(NODE_BYTES.saturating_add(a).saturating_add(b), at)?;
            }
            0x92 => {
                // NEWOBJ_EX
                let a = m.pop()?;
                let b = m.pop()?;
                let c = m.pop()?;
                m.push(
                    NODE_BYTES
                        .saturating_add(a)
                        .saturating_add(b)
                        .saturating_add(c),
                    at,
                )?;
            }
            0x93 => {
                // STACK_GLOBAL
                m.pop()?;
                m.pop()?;
                m.push(NODE_BYTES, at)?;
            }
            0x85..=0x87 => {
                // TUPLE1, TUPLE2, TUPLE3
                let mut s = NODE_BYTES;
                for _ in 0..(op - 0x84) {
                    s = s.saturating_add(m.pop()?);
                }
                m.push(s, at)?;
            }
            // Containers from the items since the mark: TUPLE, LIST, DICT, FROZENSET, OBJ.
            b't' | b'l' | b'd' | 0x91 | b'o' => {
                let s = m.pop_mark()?;
                m.push(NODE_BYTES.saturating_add(s), at)?;
            }
            b'a' | b'b' => {
                // APPEND, BUILD
                let x = m.pop()?;
                m.grow_top(x, at)?;
            }
            b's' => {
                // SETITEM
                let v = m.pop()?;
                let k = m.pop()?;
                m.grow_top(v.saturating_add(k), at)?;
            }
            b'e' | b'u' | 0x90 => {
                // APPENDS, SETITEMS, ADDITEMS
                let s = m.pop_mark()?;
                m.grow_top(s, at)?;
            }
            _ => return Err(Stop::Defer),
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `L0 = []`, then `L_{k+1} = [L_k, L_k]` by memo references, `levels` times (protocol 2 opcodes as
    /// CPython's pickletools documents them): a few bytes per level, a value of 2^levels lists.
    pub(crate) fn memo_bomb(levels: u8) -> Vec<u8> {
        let mut p = vec![0x80, 2, b']', b'q', 0];
        for k in 0..levels {
            p.extend_from_slice(&[b'(', b'h', k, b'h', k, b'l', b'q', k + 1]);
        }
        p.push(b'.');
        p
    }

    #[test]
    fn memo_expansion_is_refused() {
        let bomb = memo_bomb(60);
        assert!(bomb.len() < 600);
        let e = check(&bomb, 1 << 30).unwrap_err();
        assert!(e.to_string().contains("more than 1073741824 bytes"), "{e}");
        // A shallow one passes.
        check(&memo_bomb(4), 1 << 30).unwrap();
    }

    #[test]
    fn ordinary_pickles_pass() {
        // {'a': [1.0, 2.0], 'b': 'x'} written by CPython 3.11 with protocol 2.
        let p = b"\x80\x02}q\x00(X\x01\x00\x00\x00aq\x01]q\x02(G?\xf0\x00\x00\x00\x00\x00\x00G@\x00\x00\x00\x00\x00\x00\x00eX\x01\x00\x00\x00bq\x03X\x01\x00\x00\x00xq\x04u.";
        check(p, 1 << 20).unwrap();
        assert!(serde_pickle::value_from_slice(p, Default::default()).is_ok());
        // Protocol 4 (FRAME, MEMOIZE) and 5 by CPython 3.11: `x = [1]; [[x, x], [x, x]]` and
        // `{'k': (1, 2.5, 's', b'b', None, True)}`.
        let p4 =
            b"\x80\x04\x95\x12\x00\x00\x00\x00\x00\x00\x00]\x94(]\x94(]\x94K\x01ah\x02eh\x01e.";
        let p5 = b"\x80\x05\x95 \x00\x00\x00\x00\x00\x00\x00}\x94\x8c\x01k\x94(K\x01G@\x04\x00\x00\x00\x00\x00\x00\x8c\x01s\x94C\x01b\x94N\x88t\x94s.";
        for p in [&p4[..], &p5[..]] {
            check(p, 4096).unwrap();
        }
        // The same shape nested 40 levels deep expands past any budget.
        assert!(check(&memo_bomb(40), 1 << 40).is_err());
    }
}
