//! Hashes: FNV-1a to recognise files, SplitMix64's finaliser to derive seeds.

use super::wide::Wq;

/// FNV-1a, 64 bits: a fast, well-known hash to recognise files (not a defence against
/// deliberate collisions, which nothing here needs).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// SplitMix64's finaliser: a strong 64-bit mix.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(MIX64[0]);
    z = (z ^ (z >> 27)).wrapping_mul(MIX64[1]);
    z ^ (z >> 31)
}

/// [`mix64`] of each lane.
#[inline(always)]
pub fn mix64_lanes(mut z: Wq) -> Wq {
    z = (z ^ (z >> 30)) * Wq::splat(MIX64[0]);
    z = (z ^ (z >> 27)) * Wq::splat(MIX64[1]);
    z ^ (z >> 31)
}

/// The multipliers of [`mix64`]'s two steps.
const MIX64: [u64; 2] = [0xbf58_476d_1ce4_e5b9, 0x94d0_49bb_1331_11eb];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a_of_known_strings() {
        // The published test vectors of FNV-1a 64.
        assert_eq!(fnv1a(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a(b"foobar"), 0x8594_4171_f739_67e8);
    }
}
