//! Vectors of [`W`] lanes for the work the batch of paths does side by side: [`Wf`]
//! (`f32`), [`Wu`] (`u32`), [`Wq`] (`u64`), [`Wm`] (a mask) and [`W3`] (three `Wf`, a
//! point or direction per lane).
//!
//! Each operation is one fixed-width, branch-free operation over every lane, written as
//! a loop over a 64-byte aligned array that the compiler turns into whole-register
//! instructions: one `zmm` instruction in the batch's AVX-512 build, two `ymm` ones in
//! its AVX2 build (16 lanes, as Embree's 16-wide types run on AVX2), four `xmm` ones in
//! the baseline build. The batch picks its build when the program runs; these types
//! are compiled into each build by inlining, so they need no dispatch of their own.
//!
//! Every lane computes exactly what the scalar operation of the same name computes
//! (`max` is `f32::max`, `normalize` is glam's, nothing is fused), so a sample traced
//! on the lanes is the same bits as the sample traced alone. Branches of scalar code
//! become masks and [`Wm::select`]s: both sides are computed for every lane, and each
//! lane keeps its side.

// Lane loops index several arrays by the lane: the form the vectorizer turns into
// whole-register instructions.
#![allow(clippy::needless_range_loop)]

use glam::Vec3;
use std::ops::{Add, BitAnd, BitOr, BitXor, Div, Mul, Neg, Not, Shl, Shr, Sub};

/// Lanes of every vector type.
pub const W: usize = 16;

/// [`W`] lanes of `f32`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(64))]
pub struct Wf(pub [f32; W]);

/// [`W`] lanes of `u32`, whose arithmetic wraps.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(C, align(64))]
pub struct Wu(pub [u32; W]);

/// [`W`] lanes of `u64`, whose arithmetic wraps.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(C, align(64))]
pub struct Wq(pub [u64; W]);

/// [`W`] lanes of `f64`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(64))]
pub struct Wd(pub [f64; W]);

/// A mask of [`W`] lanes: each lane all bits set (true) or none (false), as vector
/// comparisons give them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(C, align(64))]
pub struct Wm(pub [u32; W]);

/// The instruction set a build of the batch runs, for the code it calls that is written
/// in explicit vector instructions ([`super::regs`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Gather {
    /// Portable arrays, lane by lane ([`super::regs::Portable`]), in any build.
    Lanes,
    /// AVX2's registers and gathers ([`super::regs::Avx2`]).
    Avx2,
    /// AVX-512's ([`super::regs::Avx512`]).
    Avx512,
}

impl Gather {
    /// AVX2's gathers.
    ///
    /// # Safety
    /// Only where the processor has AVX2.
    pub unsafe fn avx2() -> Gather {
        Gather::Avx2
    }

    /// AVX-512's gathers.
    ///
    /// # Safety
    /// Only where the processor has AVX-512 F.
    pub unsafe fn avx512() -> Gather {
        Gather::Avx512
    }

    /// Every way this processor has: lane by lane, and the gather instructions it runs.
    pub fn available() -> Vec<Gather> {
        let mut ways = vec![Gather::Lanes];
        #[cfg(target_arch = "x86_64")]
        {
            if is_x86_feature_detected!("avx2") {
                ways.push(Gather::Avx2);
            }
            if is_x86_feature_detected!("avx512f") {
                ways.push(Gather::Avx512);
            }
        }
        ways
    }
}

/// Applies `f` to each lane, into a new array.
macro_rules! lanes {
    (|$i:ident| $e:expr) => {{
        let mut out = [Default::default(); W];
        for $i in 0..W {
            out[$i] = $e;
        }
        out
    }};
}

/// The mask whose lane `i` is the condition `c`. A macro, as [`lanes!`] is: a closure
/// that the compiler leaves out of line is compiled without the target features of
/// the build it serves (AVX-512, AVX2), and runs at the baseline's width.
macro_rules! mask {
    (|$i:ident| $c:expr) => {
        Wm(lanes!(|$i| if $c { u32::MAX } else { 0 }))
    };
}

macro_rules! binary {
    ($t:ident, $tr:ident, $f:ident, |$a:ident, $b:ident| $e:expr) => {
        impl $tr for $t {
            type Output = $t;
            #[inline(always)]
            fn $f(self, o: $t) -> $t {
                $t(lanes!(|i| {
                    let ($a, $b) = (self.0[i], o.0[i]);
                    $e
                }))
            }
        }
    };
}

binary!(Wf, Add, add, |a, b| a + b);
binary!(Wf, Sub, sub, |a, b| a - b);
binary!(Wf, Mul, mul, |a, b| a * b);
binary!(Wf, Div, div, |a, b| a / b);
binary!(Wu, Add, add, |a, b| a.wrapping_add(b));
binary!(Wu, Mul, mul, |a, b| a.wrapping_mul(b));
binary!(Wu, BitXor, bitxor, |a, b| a ^ b);
binary!(Wu, BitAnd, bitand, |a, b| a & b);
binary!(Wu, BitOr, bitor, |a, b| a | b);
binary!(Wd, Mul, mul, |a, b| a * b);
binary!(Wq, Add, add, |a, b| a.wrapping_add(b));
binary!(Wq, Mul, mul, |a, b| a.wrapping_mul(b));
binary!(Wq, BitXor, bitxor, |a, b| a ^ b);
binary!(Wm, BitAnd, bitand, |a, b| a & b);
binary!(Wm, BitOr, bitor, |a, b| a | b);

impl Mul<f32> for Wf {
    type Output = Wf;
    #[inline(always)]
    fn mul(self, s: f32) -> Wf {
        self * Wf::splat(s)
    }
}

impl Neg for Wf {
    type Output = Wf;
    #[inline(always)]
    fn neg(self) -> Wf {
        Wf(lanes!(|i| -self.0[i]))
    }
}

impl Not for Wm {
    type Output = Wm;
    #[inline(always)]
    fn not(self) -> Wm {
        Wm(lanes!(|i| !self.0[i]))
    }
}

impl Shr<u32> for Wu {
    type Output = Wu;
    #[inline(always)]
    fn shr(self, s: u32) -> Wu {
        Wu(lanes!(|i| self.0[i] >> s))
    }
}

impl Shl<u32> for Wu {
    type Output = Wu;
    #[inline(always)]
    fn shl(self, s: u32) -> Wu {
        Wu(lanes!(|i| self.0[i] << s))
    }
}

impl Shr<u32> for Wq {
    type Output = Wq;
    #[inline(always)]
    fn shr(self, s: u32) -> Wq {
        Wq(lanes!(|i| self.0[i] >> s))
    }
}

impl Wf {
    /// Every lane `x`.
    #[inline(always)]
    pub fn splat(x: f32) -> Wf {
        Wf([x; W])
    }

    /// `f32::sqrt` of each lane (IEEE, exact: the same bits as the scalar root).
    #[inline(always)]
    pub fn sqrt(self) -> Wf {
        Wf(lanes!(|i| self.0[i].sqrt()))
    }

    #[inline(always)]
    pub fn abs(self) -> Wf {
        Wf(lanes!(|i| self.0[i].abs()))
    }

    /// `f32::max` of each lane (a NaN lane gives the other number).
    #[inline(always)]
    pub fn max(self, o: Wf) -> Wf {
        Wf(lanes!(|i| self.0[i].max(o.0[i])))
    }

    /// `f32::min` of each lane (a NaN lane gives the other number).
    #[inline(always)]
    pub fn min(self, o: Wf) -> Wf {
        Wf(lanes!(|i| self.0[i].min(o.0[i])))
    }

    /// `if a > b { a } else { b }` of each lane: glam's `max_element` step.
    #[inline(always)]
    pub fn gt_max(self, o: Wf) -> Wf {
        Wf(lanes!(|i| if self.0[i] > o.0[i] { self.0[i] } else { o.0[i] }))
    }

    #[inline(always)]
    pub fn lt(self, o: Wf) -> Wm {
        mask!(|i| self.0[i] < o.0[i])
    }

    #[inline(always)]
    pub fn le(self, o: Wf) -> Wm {
        mask!(|i| self.0[i] <= o.0[i])
    }

    #[inline(always)]
    pub fn gt(self, o: Wf) -> Wm {
        mask!(|i| self.0[i] > o.0[i])
    }

    #[inline(always)]
    pub fn ge(self, o: Wf) -> Wm {
        mask!(|i| self.0[i] >= o.0[i])
    }

    #[inline(always)]
    pub fn eq(self, o: Wf) -> Wm {
        mask!(|i| self.0[i] == o.0[i])
    }

    #[inline(always)]
    pub fn ne(self, o: Wf) -> Wm {
        mask!(|i| self.0[i] != o.0[i])
    }

    /// Lanes that are neither infinite nor NaN.
    #[inline(always)]
    pub fn is_finite(self) -> Wm {
        mask!(|i| self.0[i].is_finite())
    }

    /// Lanes that are infinite.
    #[inline(always)]
    pub fn is_infinite(self) -> Wm {
        mask!(|i| self.0[i].is_infinite())
    }

    /// Each lane as an `f64` (exactly).
    #[inline(always)]
    pub fn to_f64(self) -> Wd {
        Wd(lanes!(|i| self.0[i] as f64))
    }

    /// `f32::copysign` of each lane: its magnitude with the sign of `sign`'s lane.
    #[inline(always)]
    pub fn copysign(self, sign: Wf) -> Wf {
        Wf(lanes!(|i| self.0[i].copysign(sign.0[i])))
    }

    /// `f32::floor` of each lane.
    #[inline(always)]
    pub fn floor(self) -> Wf {
        Wf(lanes!(|i| self.0[i].floor()))
    }

    /// Each lane converted to `i32` as `as` does (toward zero, saturating), as bits.
    #[inline(always)]
    pub fn to_i32_bits(self) -> Wu {
        Wu(lanes!(|i| self.0[i] as i32 as u32))
    }

    /// `1.0f32.copysign(x)` of each lane.
    #[inline(always)]
    pub fn sign(self) -> Wf {
        Wf(lanes!(|i| 1.0f32.copysign(self.0[i])))
    }
}

impl Wu {
    /// Every lane `x`.
    #[inline(always)]
    pub fn splat(x: u32) -> Wu {
        Wu([x; W])
    }

    /// Each lane `table[self]`, an index past the end read as the last entry (so that
    /// the reads need no bounds checks and become one gather); all zero for an empty
    /// table.
    #[inline(always)]
    pub fn gather(self, table: &[u32]) -> Wu {
        let Some(last) = table.len().checked_sub(1) else { return Wu::splat(0) };
        Wu(lanes!(|i| table[(self.0[i] as usize).min(last)]))
    }

    #[inline(always)]
    pub fn reverse_bits(self) -> Wu {
        Wu(lanes!(|i| self.0[i].reverse_bits()))
    }

    /// Each lane as a `u64`.
    #[inline(always)]
    pub fn widen(self) -> Wq {
        Wq(lanes!(|i| self.0[i] as u64))
    }

    /// Each lane rotated right by its own count (modulo 32).
    #[inline(always)]
    pub fn rotate_right(self, by: Wu) -> Wu {
        Wu(lanes!(|i| self.0[i].rotate_right(by.0[i])))
    }

    #[inline(always)]
    pub fn lt(self, o: Wu) -> Wm {
        mask!(|i| self.0[i] < o.0[i])
    }

    #[inline(always)]
    pub fn eq(self, o: Wu) -> Wm {
        mask!(|i| self.0[i] == o.0[i])
    }

    #[inline(always)]
    pub fn min(self, o: Wu) -> Wu {
        Wu(lanes!(|i| self.0[i].min(o.0[i])))
    }

    /// The top 24 bits as a uniform number in [0, 1) (what `Rng::uniform` makes of 32).
    #[inline(always)]
    pub fn unit(self) -> Wf {
        // Below 2^24 the signed conversion is the unsigned one, and it has a vector form.
        Wf(lanes!(|i| (self.0[i] >> 8) as i32 as f32 * (1.0 / (1u32 << 24) as f32)))
    }
}

impl Wd {
    /// Every lane `x`.
    #[inline(always)]
    pub fn splat(x: f64) -> Wd {
        Wd([x; W])
    }

    #[inline(always)]
    pub fn le(self, o: Wd) -> Wm {
        mask!(|i| self.0[i] <= o.0[i])
    }
}

impl Wq {
    /// Every lane `x`.
    #[inline(always)]
    pub fn splat(x: u64) -> Wq {
        Wq([x; W])
    }

    /// The low 32 bits of each lane.
    #[inline(always)]
    pub fn low(self) -> Wu {
        Wu(lanes!(|i| self.0[i] as u32))
    }
}

impl Wm {
    pub const FALSE: Wm = Wm([0; W]);
    pub const TRUE: Wm = Wm([u32::MAX; W]);

    /// The mask of an array of booleans.
    #[inline(always)]
    pub fn from_bools(b: &[bool; W]) -> Wm {
        mask!(|i| b[i])
    }

    /// Lane `i` as a boolean.
    #[inline(always)]
    pub fn get(self, i: usize) -> bool {
        self.0[i] != 0
    }

    /// Sets lane `i`.
    #[inline(always)]
    pub fn set(&mut self, i: usize, b: bool) {
        self.0[i] = if b { u32::MAX } else { 0 };
    }

    /// The lanes as booleans.
    #[inline(always)]
    pub fn bools(self) -> [bool; W] {
        lanes!(|i| self.0[i] != 0)
    }

    /// `!self & o`.
    #[inline(always)]
    pub fn andnot(self, o: Wm) -> Wm {
        Wm(lanes!(|i| !self.0[i] & o.0[i]))
    }

    /// Whether any lane is set.
    #[inline(always)]
    pub fn any(self) -> bool {
        self.bits() != 0
    }

    /// The lanes as bits, lane 0 the lowest.
    #[inline(always)]
    pub fn bits(self) -> u32 {
        let mut b = 0;
        for i in 0..W {
            b |= (self.0[i] >> 31) << i;
        }
        b
    }

    /// The set lanes' numbers, lowest first.
    #[inline(always)]
    pub fn lanes(self) -> SetLanes {
        SetLanes(self.bits())
    }

    /// How many lanes are set.
    #[inline(always)]
    pub fn count(self) -> u32 {
        self.bits().count_ones()
    }

    /// Per lane, `a` where the mask is set, else `b`. As bits (a lane of a mask is all
    /// ones or none): the compiler keeps a lane loop of bitwise operations in whole
    /// registers more reliably than one of choices.
    #[inline(always)]
    pub fn select(self, a: Wf, b: Wf) -> Wf {
        Wf(lanes!(|i| f32::from_bits((a.0[i].to_bits() & self.0[i]) | (b.0[i].to_bits() & !self.0[i]))))
    }

    /// [`Wm::select`] of `u32` lanes.
    #[inline(always)]
    pub fn select_u(self, a: Wu, b: Wu) -> Wu {
        Wu(lanes!(|i| (a.0[i] & self.0[i]) | (b.0[i] & !self.0[i])))
    }

    /// [`Wm::select`] of `u64` lanes.
    #[inline(always)]
    pub fn select_q(self, a: Wq, b: Wq) -> Wq {
        Wq(lanes!(|i| if self.0[i] != 0 { a.0[i] } else { b.0[i] }))
    }

    /// [`Wm::select`] of points.
    #[inline(always)]
    pub fn select3(self, a: W3, b: W3) -> W3 {
        W3 { x: self.select(a.x, b.x), y: self.select(a.y, b.y), z: self.select(a.z, b.z) }
    }

    /// [`Wm::select`] of masks.
    #[inline(always)]
    pub fn select_m(self, a: Wm, b: Wm) -> Wm {
        Wm(lanes!(|i| if self.0[i] != 0 { a.0[i] } else { b.0[i] }))
    }
}

/// The numbers of a mask's set lanes, lowest first ([`Wm::lanes`]).
#[derive(Clone, Copy, Debug)]
pub struct SetLanes(u32);

impl Iterator for SetLanes {
    type Item = usize;

    #[inline(always)]
    fn next(&mut self) -> Option<usize> {
        if self.0 == 0 {
            return None;
        }
        let i = self.0.trailing_zeros() as usize;
        self.0 &= self.0 - 1;
        Some(i)
    }
}

/// A point or direction per lane: three [`Wf`], one per coordinate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct W3 {
    pub x: Wf,
    pub y: Wf,
    pub z: Wf,
}

impl Add for W3 {
    type Output = W3;
    #[inline(always)]
    fn add(self, o: W3) -> W3 {
        W3 { x: self.x + o.x, y: self.y + o.y, z: self.z + o.z }
    }
}

impl Sub for W3 {
    type Output = W3;
    #[inline(always)]
    fn sub(self, o: W3) -> W3 {
        W3 { x: self.x - o.x, y: self.y - o.y, z: self.z - o.z }
    }
}

/// Coordinate by coordinate, as glam's `Vec3 * Vec3`.
impl Mul for W3 {
    type Output = W3;
    #[inline(always)]
    fn mul(self, o: W3) -> W3 {
        W3 { x: self.x * o.x, y: self.y * o.y, z: self.z * o.z }
    }
}

/// Each lane's vector times the lane's number, as glam's `Vec3 * f32`.
impl Mul<Wf> for W3 {
    type Output = W3;
    #[inline(always)]
    fn mul(self, s: Wf) -> W3 {
        W3 { x: self.x * s, y: self.y * s, z: self.z * s }
    }
}

/// Each lane's vector divided by the lane's number, as glam's `Vec3 / f32`.
impl Div<Wf> for W3 {
    type Output = W3;
    #[inline(always)]
    fn div(self, s: Wf) -> W3 {
        W3 { x: self.x / s, y: self.y / s, z: self.z / s }
    }
}

impl Neg for W3 {
    type Output = W3;
    #[inline(always)]
    fn neg(self) -> W3 {
        W3 { x: -self.x, y: -self.y, z: -self.z }
    }
}

impl W3 {
    pub const ZERO: W3 = W3 { x: Wf([0.0; W]), y: Wf([0.0; W]), z: Wf([0.0; W]) };

    /// Every lane `v`.
    #[inline(always)]
    pub fn splat(v: Vec3) -> W3 {
        W3 { x: Wf::splat(v.x), y: Wf::splat(v.y), z: Wf::splat(v.z) }
    }

    /// Lane `i`.
    #[inline(always)]
    pub fn get(&self, i: usize) -> Vec3 {
        Vec3::new(self.x.0[i], self.y.0[i], self.z.0[i])
    }

    /// Sets lane `i`.
    #[inline(always)]
    pub fn set(&mut self, i: usize, v: Vec3) {
        self.x.0[i] = v.x;
        self.y.0[i] = v.y;
        self.z.0[i] = v.z;
    }

    /// `a.dot(b)` of glam: `x * x' + y * y' + z * z'`, in that order.
    #[inline(always)]
    pub fn dot(self, o: W3) -> Wf {
        self.x * o.x + self.y * o.y + self.z * o.z
    }

    #[inline(always)]
    pub fn length_squared(self) -> Wf {
        self.dot(self)
    }

    #[inline(always)]
    pub fn length(self) -> Wf {
        self.dot(self).sqrt()
    }

    /// glam's `normalize`: the vector times one over its length.
    #[inline(always)]
    pub fn normalize(self) -> W3 {
        self * (Wf::splat(1.0) / self.length())
    }

    /// glam's `abs`.
    #[inline(always)]
    pub fn abs(self) -> W3 {
        W3 { x: self.x.abs(), y: self.y.abs(), z: self.z.abs() }
    }

    /// glam's `max_element`.
    #[inline(always)]
    pub fn max_element(self) -> Wf {
        self.x.gt_max(self.y).gt_max(self.z)
    }

    /// Lanes whose three coordinates are finite (glam's `is_finite`).
    #[inline(always)]
    pub fn is_finite(self) -> Wm {
        self.x.is_finite() & self.y.is_finite() & self.z.is_finite()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn numbers(seed: u32) -> Wf {
        // Signs, zeros, NaN, infinities and ordinary numbers.
        let special = [0.0, -0.0, f32::NAN, f32::INFINITY, -f32::INFINITY, 1.0, -1.5, 3e-39];
        Wf(lanes!(|i| {
            let k = (i as u32).wrapping_mul(2_654_435_761).wrapping_add(seed);
            if k.is_multiple_of(3) {
                special[(k >> 3) as usize % 8]
            } else {
                (k % 1000) as f32 * 0.37 - 170.0
            }
        }))
    }

    #[test]
    fn gathers_read_each_lanes_entry() {
        let table: Vec<u32> = (0..40).map(|k| k * 3 + 1).collect();
        let index = Wu(lanes!(|i| (i as u32 * 7) % 45));
        let u = index.gather(&table);
        for i in 0..W {
            assert_eq!(u.0[i], table[(index.0[i] as usize).min(39)]);
        }
        assert_eq!(index.gather(&[]), Wu::splat(0));
    }

    /// Each lane of each operation is the scalar operation's bits.
    #[test]
    fn lanes_are_the_scalar_operations() {
        for s in 0..20 {
            let (a, b) = (numbers(s), numbers(s * 7 + 3));
            let check = |name: &str, got: Wf, f: &dyn Fn(f32, f32) -> f32| {
                for i in 0..W {
                    let want = f(a.0[i], b.0[i]);
                    assert_eq!(got.0[i].to_bits(), want.to_bits(), "{name}({}, {})", a.0[i], b.0[i]);
                }
            };
            check("add", a + b, &|x, y| x + y);
            check("sub", a - b, &|x, y| x - y);
            check("mul", a * b, &|x, y| x * y);
            check("div", a / b, &|x, y| x / y);
            check("max", a.max(b), &|x, y| x.max(y));
            check("min", a.min(b), &|x, y| x.min(y));
            check("sqrt", a.sqrt(), &|x, _| x.sqrt());
            check("copysign", a.copysign(b), &|x, y| x.copysign(y));
            check("floor", a.floor(), &|x, _| x.floor());
            check("to_i32_bits", Wf(a.to_i32_bits().0.map(f32::from_bits)), &|x, _| {
                f32::from_bits(x as i32 as u32)
            });
            check("sign", a.sign(), &|x, _| 1.0f32.copysign(x));
            check("select", a.lt(b).select(a, b), &|x, y| if x < y { x } else { y });
            let v = W3 { x: a, y: b, z: numbers(s + 11) };
            for i in 0..W {
                let g = v.get(i);
                assert_eq!(
                    v.normalize().get(i).to_array().map(f32::to_bits),
                    g.normalize().to_array().map(f32::to_bits)
                );
                assert_eq!(v.dot(v).0[i].to_bits(), g.dot(g).to_bits());
                assert_eq!(v.max_element().0[i].to_bits(), g.max_element().to_bits());
                assert_eq!(v.is_finite().get(i), g.is_finite());
            }
        }
        let u = Wu(lanes!(|i| (i as u32).wrapping_mul(0x9e37_79b9)));
        for i in 0..W {
            assert_eq!(u.reverse_bits().0[i], u.0[i].reverse_bits());
            assert_eq!(u.rotate_right(u).0[i], u.0[i].rotate_right(u.0[i]));
            assert_eq!(u.unit().0[i], (u.0[i] >> 8) as f32 / (1u32 << 24) as f32);
        }
        let m = Wm::from_bools(&std::array::from_fn(|i| i.is_multiple_of(3)));
        assert_eq!(m.bits(), 0b1001_0010_0100_1001);
        assert_eq!(m.count(), 6);
        assert_eq!(m.lanes().collect::<Vec<_>>(), vec![0, 3, 6, 9, 12, 15]);
        assert!(!Wm::FALSE.any() && Wm::TRUE.any());
    }
}
