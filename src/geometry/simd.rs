//! Vectors of four and eight `f32` lanes for the traversal kernels, one implementation
//! per instruction set: SSE2 (the x86-64 baseline), AVX (within the AVX2 and AVX-512
//! kernels) and plain arrays (other targets, whose compilers vectorize them as they can).
//!
//! Every operation means the same lane by lane in every implementation, down to NaN:
//! `max(a, b)` is `if a > b { a } else { b }` and `min(a, b)` is `if a < b { a } else
//! { b }` (what `maxps` and `minps` do), masks are all-ones or zero lanes, and nothing
//! is fused. So the kernels give the same bits whatever the implementation.
//!
//! A vector that needs instructions beyond the target's baseline is made only from a
//! [`Lanes::Token`], which only code that has checked the machine can create: holding
//! a vector is proof that its operations run.

/// Lanes of `f32` with the operations the kernels use.
pub(super) trait Lanes: Copy {
    /// What creating a vector of this type takes.
    type Token: Copy;
    /// Number of lanes.
    const N: usize;
    /// Every lane `x`.
    fn splat(t: Self::Token, x: f32) -> Self;
    /// The first `N` values of `p`.
    fn load(t: Self::Token, p: &[f32]) -> Self;
    /// The lanes, in the first `N` entries (vectors of at most eight lanes).
    fn to_array(self) -> [f32; 8];
    /// Writes the lanes into the first `N` entries of `out`.
    fn store(self, out: &mut [f32]);
    fn add(self, o: Self) -> Self;
    fn sub(self, o: Self) -> Self;
    fn mul(self, o: Self) -> Self;
    fn div(self, o: Self) -> Self;
    /// `if self > o { self } else { o }`.
    fn max(self, o: Self) -> Self;
    /// `if self < o { self } else { o }`.
    fn min(self, o: Self) -> Self;
    fn lt(self, o: Self) -> Self;
    fn le(self, o: Self) -> Self;
    fn gt(self, o: Self) -> Self;
    fn eq(self, o: Self) -> Self;
    fn and(self, o: Self) -> Self;
    fn or(self, o: Self) -> Self;
    /// `!self & o`.
    fn andnot(self, o: Self) -> Self;
    /// Per lane, `a` where the mask `self` is set, else `b`.
    fn select(self, a: Self, b: Self) -> Self;
    /// The mask's lanes as bits, lane 0 the lowest.
    fn bits(self) -> u32;
    /// The smallest lane (of lanes that are not NaN; the kernels have none).
    fn hmin(self) -> f32;
    /// The largest lane (the same).
    fn hmax(self) -> f32;
}

/// One lane, a plain number: what a test written for lanes is for a single ray, and
/// for one ray at a time in a loop that the compiler vectorizes across rays. A mask
/// lane is all bits set or none.
impl Lanes for f32 {
    type Token = Plain;
    const N: usize = 1;
    #[inline(always)]
    fn splat(_: Plain, x: f32) -> Self {
        x
    }
    #[inline(always)]
    fn load(_: Plain, p: &[f32]) -> Self {
        p[0]
    }
    #[inline(always)]
    fn to_array(self) -> [f32; 8] {
        [self, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    }
    #[inline(always)]
    fn store(self, out: &mut [f32]) {
        out[0] = self;
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        self + o
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        self - o
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        self * o
    }
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        self / o
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        if self > o { self } else { o }
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        if self < o { self } else { o }
    }
    #[inline(always)]
    fn lt(self, o: Self) -> Self {
        mask(self < o)
    }
    #[inline(always)]
    fn le(self, o: Self) -> Self {
        mask(self <= o)
    }
    #[inline(always)]
    fn gt(self, o: Self) -> Self {
        mask(self > o)
    }
    #[inline(always)]
    fn eq(self, o: Self) -> Self {
        mask(self == o)
    }
    #[inline(always)]
    fn and(self, o: Self) -> Self {
        f32::from_bits(self.to_bits() & o.to_bits())
    }
    #[inline(always)]
    fn or(self, o: Self) -> Self {
        f32::from_bits(self.to_bits() | o.to_bits())
    }
    #[inline(always)]
    fn andnot(self, o: Self) -> Self {
        f32::from_bits(!self.to_bits() & o.to_bits())
    }
    #[inline(always)]
    fn select(self, a: Self, b: Self) -> Self {
        if self.to_bits() >> 31 != 0 { a } else { b }
    }
    #[inline(always)]
    fn bits(self) -> u32 {
        self.to_bits() >> 31
    }
    #[inline(always)]
    fn hmin(self) -> f32 {
        self
    }
    #[inline(always)]
    fn hmax(self) -> f32 {
        self
    }
}

/// A mask lane: all bits set where `c` holds.
#[inline(always)]
fn mask(c: bool) -> f32 {
    f32::from_bits(if c { u32::MAX } else { 0 })
}

/// Plain arrays: the lanes one by one.
#[cfg_attr(all(target_arch = "x86_64", not(test)), allow(dead_code))]
#[derive(Clone, Copy, Debug)]
pub(super) struct Arr<const N: usize>(pub(super) [f32; N]);

/// Arrays need nothing of the machine.
#[cfg_attr(all(target_arch = "x86_64", not(test)), allow(dead_code))]
#[derive(Clone, Copy, Debug)]
pub(super) struct Plain;

#[cfg_attr(all(target_arch = "x86_64", not(test)), allow(dead_code))]
impl<const N: usize> Arr<N> {
    #[inline(always)]
    fn map2(self, o: Self, f: impl Fn(f32, f32) -> f32) -> Self {
        Arr(std::array::from_fn(|i| f(self.0[i], o.0[i])))
    }

    #[inline(always)]
    fn test(self, o: Self, f: impl Fn(f32, f32) -> bool) -> Self {
        Arr(std::array::from_fn(|i| mask(f(self.0[i], o.0[i]))))
    }

    #[inline(always)]
    fn bitwise(self, o: Self, f: impl Fn(u32, u32) -> u32) -> Self {
        Arr(std::array::from_fn(|i| f32::from_bits(f(self.0[i].to_bits(), o.0[i].to_bits()))))
    }
}

impl<const N: usize> Lanes for Arr<N> {
    type Token = Plain;
    const N: usize = N;
    #[inline(always)]
    fn splat(_: Plain, x: f32) -> Self {
        Arr([x; N])
    }
    #[inline(always)]
    fn load(_: Plain, p: &[f32]) -> Self {
        Arr(std::array::from_fn(|i| p[i]))
    }
    #[inline(always)]
    fn to_array(self) -> [f32; 8] {
        std::array::from_fn(|i| if i < N { self.0[i] } else { 0.0 })
    }
    #[inline(always)]
    fn store(self, out: &mut [f32]) {
        out[..N].copy_from_slice(&self.0);
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        self.map2(o, |a, b| a + b)
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        self.map2(o, |a, b| a - b)
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        self.map2(o, |a, b| a * b)
    }
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        self.map2(o, |a, b| a / b)
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        self.map2(o, |a, b| if a > b { a } else { b })
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        self.map2(o, |a, b| if a < b { a } else { b })
    }
    #[inline(always)]
    fn lt(self, o: Self) -> Self {
        self.test(o, |a, b| a < b)
    }
    #[inline(always)]
    fn le(self, o: Self) -> Self {
        self.test(o, |a, b| a <= b)
    }
    #[inline(always)]
    fn gt(self, o: Self) -> Self {
        self.test(o, |a, b| a > b)
    }
    #[inline(always)]
    fn eq(self, o: Self) -> Self {
        self.test(o, |a, b| a == b)
    }
    #[inline(always)]
    fn and(self, o: Self) -> Self {
        self.bitwise(o, |a, b| a & b)
    }
    #[inline(always)]
    fn or(self, o: Self) -> Self {
        self.bitwise(o, |a, b| a | b)
    }
    #[inline(always)]
    fn andnot(self, o: Self) -> Self {
        self.bitwise(o, |a, b| !a & b)
    }
    #[inline(always)]
    fn select(self, a: Self, b: Self) -> Self {
        Arr(std::array::from_fn(|i| if self.0[i].to_bits() >> 31 != 0 { a.0[i] } else { b.0[i] }))
    }
    #[inline(always)]
    fn bits(self) -> u32 {
        (0..N).fold(0, |m, i| m | (self.0[i].to_bits() >> 31) << i)
    }
    #[inline(always)]
    fn hmin(self) -> f32 {
        self.0.iter().fold(f32::INFINITY, |a, &b| if b < a { b } else { a })
    }
    #[inline(always)]
    fn hmax(self) -> f32 {
        self.0.iter().fold(f32::NEG_INFINITY, |a, &b| if b > a { b } else { a })
    }
}

/// The vector types of a build of the kernels: four lanes for one-packet leaves, eight
/// for nodes and two-packet leaves, sixteen for packets of rays (`hybrid.rs`), with the
/// tokens that make them.
pub(super) trait Kernel: Copy {
    type Q: Lanes;
    type W: Lanes;
    type X: Lanes;
    fn q(self) -> <Self::Q as Lanes>::Token;
    fn w(self) -> <Self::W as Lanes>::Token;
    fn x(self) -> <Self::X as Lanes>::Token;
}

/// Twice the lanes of `W`, as two vectors: the first holds the low lanes.
#[derive(Clone, Copy, Debug)]
pub(super) struct Pair<W>(W, W);

impl<W: Lanes> Pair<W> {
    #[inline(always)]
    fn both(self, o: Self, f: impl Fn(W, W) -> W) -> Self {
        Pair(f(self.0, o.0), f(self.1, o.1))
    }
}

impl<W: Lanes> Lanes for Pair<W> {
    type Token = W::Token;
    const N: usize = 2 * W::N;
    #[inline(always)]
    fn splat(t: W::Token, x: f32) -> Self {
        Pair(W::splat(t, x), W::splat(t, x))
    }
    #[inline(always)]
    fn load(t: W::Token, p: &[f32]) -> Self {
        Pair(W::load(t, p), W::load(t, &p[W::N..]))
    }
    #[inline(always)]
    fn to_array(self) -> [f32; 8] {
        let (a, b) = (self.0.to_array(), self.1.to_array());
        std::array::from_fn(|i| if i < W::N { a[i] } else { b[(i - W::N) % 8] })
    }
    #[inline(always)]
    fn store(self, out: &mut [f32]) {
        self.0.store(out);
        self.1.store(&mut out[W::N..]);
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        self.both(o, W::add)
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        self.both(o, W::sub)
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        self.both(o, W::mul)
    }
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        self.both(o, W::div)
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        self.both(o, W::max)
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        self.both(o, W::min)
    }
    #[inline(always)]
    fn lt(self, o: Self) -> Self {
        self.both(o, W::lt)
    }
    #[inline(always)]
    fn le(self, o: Self) -> Self {
        self.both(o, W::le)
    }
    #[inline(always)]
    fn gt(self, o: Self) -> Self {
        self.both(o, W::gt)
    }
    #[inline(always)]
    fn eq(self, o: Self) -> Self {
        self.both(o, W::eq)
    }
    #[inline(always)]
    fn and(self, o: Self) -> Self {
        self.both(o, W::and)
    }
    #[inline(always)]
    fn or(self, o: Self) -> Self {
        self.both(o, W::or)
    }
    #[inline(always)]
    fn andnot(self, o: Self) -> Self {
        self.both(o, W::andnot)
    }
    #[inline(always)]
    fn select(self, a: Self, b: Self) -> Self {
        Pair(self.0.select(a.0, b.0), self.1.select(a.1, b.1))
    }
    #[inline(always)]
    fn bits(self) -> u32 {
        self.0.bits() | self.1.bits() << W::N
    }
    #[inline(always)]
    fn hmin(self) -> f32 {
        self.0.min(self.1).hmin()
    }
    #[inline(always)]
    fn hmax(self) -> f32 {
        self.0.max(self.1).hmax()
    }
}

/// Plain arrays (targets other than x86-64).
#[cfg_attr(all(target_arch = "x86_64", not(test)), allow(dead_code))]
#[derive(Clone, Copy, Debug)]
pub(super) struct PlainKernel;

impl Kernel for PlainKernel {
    type Q = Arr<4>;
    type W = Arr<8>;
    type X = Arr<16>;
    #[inline(always)]
    fn q(self) -> Plain {
        Plain
    }
    #[inline(always)]
    fn w(self) -> Plain {
        Plain
    }
    #[inline(always)]
    fn x(self) -> Plain {
        Plain
    }
}

#[cfg(target_arch = "x86_64")]
pub(super) use x86::*;

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::Lanes;
    use std::arch::x86_64::*;

    /// Four lanes in an SSE register (SSE2 is part of every x86-64).
    #[derive(Clone, Copy, Debug)]
    pub(in crate::geometry) struct Sse4(__m128);

    /// SSE needs nothing beyond the x86-64 baseline.
    #[derive(Clone, Copy, Debug)]
    pub(in crate::geometry) struct Sse;

    // SAFETY (every `unsafe` block of this impl but `load` and `to_array`, which say
    // theirs): SSE and SSE2 are part of every x86-64.
    impl Lanes for Sse4 {
        type Token = Sse;
        const N: usize = 4;
        #[inline(always)]
        fn splat(_: Sse, x: f32) -> Self {
            Sse4(unsafe { _mm_set1_ps(x) })
        }
        #[inline(always)]
        fn load(_: Sse, p: &[f32]) -> Self {
            assert!(p.len() >= 4);
            // SAFETY: `p` holds at least four values.
            Sse4(unsafe { _mm_loadu_ps(p.as_ptr()) })
        }
        #[inline(always)]
        fn to_array(self) -> [f32; 8] {
            let mut a = [0.0f32; 8];
            // SAFETY: `a` has room for four values.
            unsafe { _mm_storeu_ps(a.as_mut_ptr(), self.0) };
            a
        }
        #[inline(always)]
        fn store(self, out: &mut [f32]) {
            assert!(out.len() >= 4);
            // SAFETY: `out` has room for four values.
            unsafe { _mm_storeu_ps(out.as_mut_ptr(), self.0) };
        }
        #[inline(always)]
        fn add(self, o: Self) -> Self {
            Sse4(unsafe { _mm_add_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn sub(self, o: Self) -> Self {
            Sse4(unsafe { _mm_sub_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn mul(self, o: Self) -> Self {
            Sse4(unsafe { _mm_mul_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn div(self, o: Self) -> Self {
            Sse4(unsafe { _mm_div_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn max(self, o: Self) -> Self {
            Sse4(unsafe { _mm_max_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn min(self, o: Self) -> Self {
            Sse4(unsafe { _mm_min_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn lt(self, o: Self) -> Self {
            Sse4(unsafe { _mm_cmplt_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn le(self, o: Self) -> Self {
            Sse4(unsafe { _mm_cmple_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn gt(self, o: Self) -> Self {
            Sse4(unsafe { _mm_cmpgt_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn eq(self, o: Self) -> Self {
            Sse4(unsafe { _mm_cmpeq_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn and(self, o: Self) -> Self {
            Sse4(unsafe { _mm_and_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn or(self, o: Self) -> Self {
            Sse4(unsafe { _mm_or_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn andnot(self, o: Self) -> Self {
            Sse4(unsafe { _mm_andnot_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn select(self, a: Self, b: Self) -> Self {
            Sse4(unsafe { _mm_or_ps(_mm_and_ps(self.0, a.0), _mm_andnot_ps(self.0, b.0)) })
        }
        #[inline(always)]
        fn bits(self) -> u32 {
            (unsafe { _mm_movemask_ps(self.0) }) as u32
        }
        #[inline(always)]
        fn hmin(self) -> f32 {
            unsafe {
                let a = _mm_min_ps(self.0, _mm_movehl_ps(self.0, self.0));
                let b = _mm_min_ps(a, _mm_shuffle_ps::<0b01>(a, a));
                _mm_cvtss_f32(b)
            }
        }
        #[inline(always)]
        fn hmax(self) -> f32 {
            unsafe {
                let a = _mm_max_ps(self.0, _mm_movehl_ps(self.0, self.0));
                let b = _mm_max_ps(a, _mm_shuffle_ps::<0b01>(a, a));
                _mm_cvtss_f32(b)
            }
        }
    }

    /// Eight lanes in two SSE registers.
    #[derive(Clone, Copy, Debug)]
    pub(in crate::geometry) struct Sse8(Sse4, Sse4);

    impl Sse8 {
        #[inline(always)]
        fn both(self, o: Self, f: impl Fn(Sse4, Sse4) -> Sse4) -> Self {
            Sse8(f(self.0, o.0), f(self.1, o.1))
        }
    }

    impl Lanes for Sse8 {
        type Token = Sse;
        const N: usize = 8;
        #[inline(always)]
        fn splat(t: Sse, x: f32) -> Self {
            Sse8(Sse4::splat(t, x), Sse4::splat(t, x))
        }
        #[inline(always)]
        fn load(t: Sse, p: &[f32]) -> Self {
            let p = &p[..8];
            Sse8(Sse4::load(t, &p[..4]), Sse4::load(t, &p[4..]))
        }
        #[inline(always)]
        fn to_array(self) -> [f32; 8] {
            let (a, b) = (self.0.to_array(), self.1.to_array());
            std::array::from_fn(|i| if i < 4 { a[i] } else { b[i - 4] })
        }
        #[inline(always)]
        fn store(self, out: &mut [f32]) {
            self.0.store(out);
            self.1.store(&mut out[4..]);
        }
        #[inline(always)]
        fn add(self, o: Self) -> Self {
            self.both(o, Sse4::add)
        }
        #[inline(always)]
        fn sub(self, o: Self) -> Self {
            self.both(o, Sse4::sub)
        }
        #[inline(always)]
        fn mul(self, o: Self) -> Self {
            self.both(o, Sse4::mul)
        }
        #[inline(always)]
        fn div(self, o: Self) -> Self {
            self.both(o, Sse4::div)
        }
        #[inline(always)]
        fn max(self, o: Self) -> Self {
            self.both(o, Sse4::max)
        }
        #[inline(always)]
        fn min(self, o: Self) -> Self {
            self.both(o, Sse4::min)
        }
        #[inline(always)]
        fn lt(self, o: Self) -> Self {
            self.both(o, Sse4::lt)
        }
        #[inline(always)]
        fn le(self, o: Self) -> Self {
            self.both(o, Sse4::le)
        }
        #[inline(always)]
        fn gt(self, o: Self) -> Self {
            self.both(o, Sse4::gt)
        }
        #[inline(always)]
        fn eq(self, o: Self) -> Self {
            self.both(o, Sse4::eq)
        }
        #[inline(always)]
        fn and(self, o: Self) -> Self {
            self.both(o, Sse4::and)
        }
        #[inline(always)]
        fn or(self, o: Self) -> Self {
            self.both(o, Sse4::or)
        }
        #[inline(always)]
        fn andnot(self, o: Self) -> Self {
            self.both(o, Sse4::andnot)
        }
        #[inline(always)]
        fn select(self, a: Self, b: Self) -> Self {
            Sse8(self.0.select(a.0, b.0), self.1.select(a.1, b.1))
        }
        #[inline(always)]
        fn bits(self) -> u32 {
            self.0.bits() | self.1.bits() << 4
        }
        #[inline(always)]
        fn hmin(self) -> f32 {
            self.0.min(self.1).hmin()
        }
        #[inline(always)]
        fn hmax(self) -> f32 {
            self.0.max(self.1).hmax()
        }
    }

    /// Eight lanes in an AVX register.
    #[derive(Clone, Copy, Debug)]
    pub(in crate::geometry) struct Avx8(__m256);

    /// Proof that the machine runs AVX2 (and so AVX).
    #[derive(Clone, Copy, Debug)]
    pub(in crate::geometry) struct Avx(());

    impl Avx {
        /// # Safety
        /// The machine must run AVX2.
        #[inline(always)]
        pub(in crate::geometry) unsafe fn new() -> Avx {
            Avx(())
        }
    }

    /// SSE2 for both widths: the x86-64 baseline.
    #[derive(Clone, Copy, Debug)]
    pub(in crate::geometry) struct SseKernel;

    impl super::Kernel for SseKernel {
        type Q = Sse4;
        type W = Sse8;
        type X = super::Pair<Sse8>;
        #[inline(always)]
        fn q(self) -> Sse {
            Sse
        }
        #[inline(always)]
        fn w(self) -> Sse {
            Sse
        }
        #[inline(always)]
        fn x(self) -> Sse {
            Sse
        }
    }

    /// SSE for four lanes, AVX for eight.
    #[derive(Clone, Copy, Debug)]
    pub(in crate::geometry) struct AvxKernel(pub(in crate::geometry) Avx);

    impl super::Kernel for AvxKernel {
        type Q = Sse4;
        type W = Avx8;
        type X = super::Pair<Avx8>;
        #[inline(always)]
        fn q(self) -> Sse {
            Sse
        }
        #[inline(always)]
        fn w(self) -> Avx {
            self.0
        }
        #[inline(always)]
        fn x(self) -> Avx {
            self.0
        }
    }

    /// Proof that the machine runs AVX-512 F and DQ (and AVX2).
    #[derive(Clone, Copy, Debug)]
    pub(in crate::geometry) struct Avx512(());

    impl Avx512 {
        /// # Safety
        /// The machine must run AVX-512 F and DQ, and AVX2.
        #[inline(always)]
        pub(in crate::geometry) unsafe fn new() -> Avx512 {
            Avx512(())
        }
    }

    /// SSE for four lanes, AVX for eight, AVX-512 for sixteen.
    #[derive(Clone, Copy, Debug)]
    pub(in crate::geometry) struct Avx512Kernel(pub(in crate::geometry) Avx, pub(in crate::geometry) Avx512);

    impl super::Kernel for Avx512Kernel {
        type Q = Sse4;
        type W = Avx8;
        type X = Zmm16;
        #[inline(always)]
        fn q(self) -> Sse {
            Sse
        }
        #[inline(always)]
        fn w(self) -> Avx {
            self.0
        }
        #[inline(always)]
        fn x(self) -> Avx512 {
            self.1
        }
    }

    /// Sixteen lanes in an AVX-512 register. Comparisons give vector masks (all-ones
    /// lanes), as every other vector type's do, rather than mask registers.
    #[derive(Clone, Copy, Debug)]
    pub(in crate::geometry) struct Zmm16(__m512);

    impl Zmm16 {
        /// The mask register of a vector mask.
        #[inline(always)]
        fn mask(self) -> __mmask16 {
            unsafe { _mm512_movepi32_mask(_mm512_castps_si512(self.0)) }
        }

        /// The vector mask of a mask register.
        #[inline(always)]
        fn of_mask(m: __mmask16) -> Zmm16 {
            Zmm16(unsafe { _mm512_castsi512_ps(_mm512_movm_epi32(m)) })
        }
    }

    // SAFETY (every `unsafe` block below): a `Zmm16` exists only where an `Avx512`
    // token does, so the machine runs AVX-512 F and DQ.
    impl Lanes for Zmm16 {
        type Token = Avx512;
        const N: usize = 16;
        #[inline(always)]
        fn splat(_: Avx512, x: f32) -> Self {
            Zmm16(unsafe { _mm512_set1_ps(x) })
        }
        #[inline(always)]
        fn load(_: Avx512, p: &[f32]) -> Self {
            assert!(p.len() >= 16);
            Zmm16(unsafe { _mm512_loadu_ps(p.as_ptr()) })
        }
        #[inline(always)]
        fn to_array(self) -> [f32; 8] {
            let mut a = [0.0f32; 16];
            self.store(&mut a);
            std::array::from_fn(|i| a[i])
        }
        #[inline(always)]
        fn store(self, out: &mut [f32]) {
            assert!(out.len() >= 16);
            unsafe { _mm512_storeu_ps(out.as_mut_ptr(), self.0) };
        }
        #[inline(always)]
        fn add(self, o: Self) -> Self {
            Zmm16(unsafe { _mm512_add_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn sub(self, o: Self) -> Self {
            Zmm16(unsafe { _mm512_sub_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn mul(self, o: Self) -> Self {
            Zmm16(unsafe { _mm512_mul_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn div(self, o: Self) -> Self {
            Zmm16(unsafe { _mm512_div_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn max(self, o: Self) -> Self {
            Zmm16(unsafe { _mm512_max_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn min(self, o: Self) -> Self {
            Zmm16(unsafe { _mm512_min_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn lt(self, o: Self) -> Self {
            Zmm16::of_mask(unsafe { _mm512_cmp_ps_mask::<_CMP_LT_OQ>(self.0, o.0) })
        }
        #[inline(always)]
        fn le(self, o: Self) -> Self {
            Zmm16::of_mask(unsafe { _mm512_cmp_ps_mask::<_CMP_LE_OQ>(self.0, o.0) })
        }
        #[inline(always)]
        fn gt(self, o: Self) -> Self {
            Zmm16::of_mask(unsafe { _mm512_cmp_ps_mask::<_CMP_GT_OQ>(self.0, o.0) })
        }
        #[inline(always)]
        fn eq(self, o: Self) -> Self {
            Zmm16::of_mask(unsafe { _mm512_cmp_ps_mask::<_CMP_EQ_OQ>(self.0, o.0) })
        }
        #[inline(always)]
        fn and(self, o: Self) -> Self {
            Zmm16(unsafe { _mm512_and_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn or(self, o: Self) -> Self {
            Zmm16(unsafe { _mm512_or_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn andnot(self, o: Self) -> Self {
            Zmm16(unsafe { _mm512_andnot_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn select(self, a: Self, b: Self) -> Self {
            Zmm16(unsafe { _mm512_mask_blend_ps(self.mask(), b.0, a.0) })
        }
        #[inline(always)]
        fn bits(self) -> u32 {
            self.mask() as u32
        }
        #[inline(always)]
        fn hmin(self) -> f32 {
            let (lo, hi) = unsafe { (_mm512_castps512_ps256(self.0), _mm512_extractf32x8_ps::<1>(self.0)) };
            Avx8(lo).min(Avx8(hi)).hmin()
        }
        #[inline(always)]
        fn hmax(self) -> f32 {
            let (lo, hi) = unsafe { (_mm512_castps512_ps256(self.0), _mm512_extractf32x8_ps::<1>(self.0)) };
            Avx8(lo).max(Avx8(hi)).hmax()
        }
    }

    // SAFETY (every `unsafe` block below): an `Avx8` exists only where an `Avx` token
    // does, so the machine runs AVX.
    impl Lanes for Avx8 {
        type Token = Avx;
        const N: usize = 8;
        #[inline(always)]
        fn splat(_: Avx, x: f32) -> Self {
            Avx8(unsafe { _mm256_set1_ps(x) })
        }
        #[inline(always)]
        fn load(_: Avx, p: &[f32]) -> Self {
            assert!(p.len() >= 8);
            Avx8(unsafe { _mm256_loadu_ps(p.as_ptr()) })
        }
        #[inline(always)]
        fn to_array(self) -> [f32; 8] {
            let mut a = [0.0f32; 8];
            unsafe { _mm256_storeu_ps(a.as_mut_ptr(), self.0) };
            a
        }
        #[inline(always)]
        fn store(self, out: &mut [f32]) {
            assert!(out.len() >= 8);
            unsafe { _mm256_storeu_ps(out.as_mut_ptr(), self.0) };
        }
        #[inline(always)]
        fn add(self, o: Self) -> Self {
            Avx8(unsafe { _mm256_add_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn sub(self, o: Self) -> Self {
            Avx8(unsafe { _mm256_sub_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn mul(self, o: Self) -> Self {
            Avx8(unsafe { _mm256_mul_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn div(self, o: Self) -> Self {
            Avx8(unsafe { _mm256_div_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn max(self, o: Self) -> Self {
            Avx8(unsafe { _mm256_max_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn min(self, o: Self) -> Self {
            Avx8(unsafe { _mm256_min_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn lt(self, o: Self) -> Self {
            Avx8(unsafe { _mm256_cmp_ps::<_CMP_LT_OQ>(self.0, o.0) })
        }
        #[inline(always)]
        fn le(self, o: Self) -> Self {
            Avx8(unsafe { _mm256_cmp_ps::<_CMP_LE_OQ>(self.0, o.0) })
        }
        #[inline(always)]
        fn gt(self, o: Self) -> Self {
            Avx8(unsafe { _mm256_cmp_ps::<_CMP_GT_OQ>(self.0, o.0) })
        }
        #[inline(always)]
        fn eq(self, o: Self) -> Self {
            Avx8(unsafe { _mm256_cmp_ps::<_CMP_EQ_OQ>(self.0, o.0) })
        }
        #[inline(always)]
        fn and(self, o: Self) -> Self {
            Avx8(unsafe { _mm256_and_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn or(self, o: Self) -> Self {
            Avx8(unsafe { _mm256_or_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn andnot(self, o: Self) -> Self {
            Avx8(unsafe { _mm256_andnot_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn select(self, a: Self, b: Self) -> Self {
            Avx8(unsafe { _mm256_blendv_ps(b.0, a.0, self.0) })
        }
        #[inline(always)]
        fn bits(self) -> u32 {
            (unsafe { _mm256_movemask_ps(self.0) }) as u32
        }
        #[inline(always)]
        fn hmin(self) -> f32 {
            let (lo, hi) = unsafe { (_mm256_castps256_ps128(self.0), _mm256_extractf128_ps::<1>(self.0)) };
            Sse4(lo).min(Sse4(hi)).hmin()
        }
        #[inline(always)]
        fn hmax(self) -> f32 {
            let (lo, hi) = unsafe { (_mm256_castps256_ps128(self.0), _mm256_extractf128_ps::<1>(self.0)) };
            Sse4(lo).max(Sse4(hi)).hmax()
        }
    }
}
