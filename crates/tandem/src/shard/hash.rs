//! XXH64, the 64-bit xxHash of Yann Collet (a fast non-cryptographic hash; specification:
//! `github.com/Cyan4973/xxHash`, `doc/xxhash_spec.md`), and a streaming identity hasher built
//! on it. Used for the checksum of shard files (corruption, not attack) and the identity of a
//! render.

const P1: u64 = 0x9E37_79B1_85EB_CA87;
const P2: u64 = 0xC2B2_AE3D_27D4_EB4F;
const P3: u64 = 0x1656_67B1_9E37_79F9;
const P4: u64 = 0x85EB_CA77_C2B2_AE63;
const P5: u64 = 0x27D4_EB2F_1656_67C5;

#[inline(always)]
fn round(acc: u64, lane: u64) -> u64 {
    acc.wrapping_add(lane.wrapping_mul(P2))
        .rotate_left(31)
        .wrapping_mul(P1)
}

#[inline(always)]
fn merge_round(acc: u64, v: u64) -> u64 {
    (acc ^ round(0, v)).wrapping_mul(P1).wrapping_add(P4)
}

fn u64_at(b: &[u8], i: usize) -> u64 {
    let mut w = [0u8; 8];
    w.copy_from_slice(&b[i..i + 8]);
    u64::from_le_bytes(w)
}

fn u32_at(b: &[u8], i: usize) -> u32 {
    let mut w = [0u8; 4];
    w.copy_from_slice(&b[i..i + 4]);
    u32::from_le_bytes(w)
}

/// The XXH64 hash of `data` with `seed`.
pub fn xxh64(data: &[u8], seed: u64) -> u64 {
    let len = data.len();
    let mut i = 0;
    let mut h = if len >= 32 {
        let mut v = [
            seed.wrapping_add(P1).wrapping_add(P2),
            seed.wrapping_add(P2),
            seed,
            seed.wrapping_sub(P1),
        ];
        for stripe in data.chunks_exact(32) {
            for (k, v) in v.iter_mut().enumerate() {
                *v = round(*v, u64_at(stripe, 8 * k));
            }
        }
        i = len - len % 32;
        let mut h = v[0]
            .rotate_left(1)
            .wrapping_add(v[1].rotate_left(7))
            .wrapping_add(v[2].rotate_left(12))
            .wrapping_add(v[3].rotate_left(18));
        for v in v {
            h = merge_round(h, v);
        }
        h
    } else {
        seed.wrapping_add(P5)
    };
    h = h.wrapping_add(len as u64);
    while i + 8 <= len {
        h ^= round(0, u64_at(data, i));
        h = h.rotate_left(27).wrapping_mul(P1).wrapping_add(P4);
        i += 8;
    }
    if i + 4 <= len {
        h ^= (u32_at(data, i) as u64).wrapping_mul(P1);
        h = h.rotate_left(23).wrapping_mul(P2).wrapping_add(P3);
        i += 4;
    }
    for &b in &data[i..] {
        h ^= (b as u64).wrapping_mul(P5);
        h = h.rotate_left(11).wrapping_mul(P1);
    }
    h ^= h >> 33;
    h = h.wrapping_mul(P2);
    h ^= h >> 29;
    h = h.wrapping_mul(P3);
    h ^ (h >> 32)
}

/// A 128-bit hash of a sequence of byte strings, for identities: each string is hashed with
/// XXH64 (under two seeds) and folded in with its length, so `("ab", "c")` and `("a", "bc")`
/// differ. It also takes formatted text ([`std::fmt::Write`]), so a value's `Debug` form can
/// be hashed without building the string; the same value formats in the same pieces, so it
/// hashes the same.
#[derive(Clone, Debug)]
pub struct IdHasher {
    state: [u64; 2],
}

impl Default for IdHasher {
    fn default() -> Self {
        IdHasher {
            state: [0x7461_6e64_656d_0001, 0x7461_6e64_656d_0002],
        }
    }
}

impl IdHasher {
    /// Folds `bytes` in.
    pub fn bytes(&mut self, bytes: &[u8]) {
        for (k, s) in self.state.iter_mut().enumerate() {
            let h = xxh64(bytes, *s ^ bytes.len() as u64);
            *s = merge_round(s.wrapping_add(k as u64), h);
        }
    }

    /// Folds in a labelled field: the label, then the value's bytes.
    pub fn field(&mut self, label: &str, bytes: &[u8]) {
        self.bytes(label.as_bytes());
        self.bytes(bytes);
    }

    /// The 128-bit result.
    pub fn finish(&self) -> u128 {
        let a = xxh64(&self.state[0].to_le_bytes(), self.state[1]);
        let b = xxh64(&self.state[1].to_le_bytes(), self.state[0]);
        ((a as u128) << 64) | b as u128
    }
}

impl std::fmt::Write for IdHasher {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        self.bytes(s.as_bytes());
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xxh64_matches_the_reference_values() {
        assert_eq!(xxh64(b"", 0), 0xEF46_DB37_51D8_E999);
        assert_eq!(xxh64(b"a", 0), 0xD24E_C4F1_A98C_6E5B);
        assert_eq!(xxh64(b"abc", 0), 0x44BC_2CF5_AD77_0999);
        assert_eq!(
            xxh64(b"Nobody inspects the spammish repetition", 0),
            0xFBCE_A83C_8A37_8BF1
        );
    }

    #[test]
    fn identity_depends_on_every_piece_and_its_boundaries() {
        let id = |parts: &[&[u8]]| {
            let mut h = IdHasher::default();
            for p in parts {
                h.bytes(p);
            }
            h.finish()
        };
        assert_eq!(id(&[b"ab", b"c"]), id(&[b"ab", b"c"]));
        assert_ne!(id(&[b"ab", b"c"]), id(&[b"a", b"bc"]));
        assert_ne!(id(&[b"ab"]), id(&[b"ab", b""]));
        let x: &[u8] = b"x";
        assert_ne!(id(&[x; 40]), id(&[x; 41]));
        assert_ne!(id(&[&[7u8; 100]]), id(&[&[7u8; 101]]));
    }
}
