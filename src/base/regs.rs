//! Sixteen lanes held in one instruction set's registers, written in its instructions:
//! [`Vf`] (`f32`), [`Vu`] (`u32`) and [`Vm`] (a mask) over an [`Isa`], one of
//! [`Avx512`] (one `zmm` register, a `k` mask), [`Avx2`] (two `ymm` registers) and
//! [`Portable`] (the arrays of [`super::wide`], for any processor).
//!
//! Where [`super::wide`]'s types leave each operation to the compiler's vectorizer,
//! these say which instructions run, for the loops the vectorizer turns into lane-by-lane
//! code (a loop over a node's children around the lanes' work is vectorized across the
//! children, in four-lane registers, with the lanes taken one by one). Code is written
//! once, generic over the [`Isa`], and compiled into a function of each instruction
//! set's target features by inlining.
//!
//! Every operation means what the scalar code it mirrors computes, lane by lane and down
//! to NaN: `max(a, b)` is `if a > b { a } else { b }` (glam's `Vec4::max`, `maxps`),
//! comparisons are false where a lane is NaN, nothing is fused.
//!
//! A vector of an instruction set beyond the baseline is made only from its token,
//! which only code that has checked the processor can create: holding one is proof
//! that its operations run.

use super::wide::{W, Wf, Wm, Wu};
use std::marker::PhantomData;
use std::ops::{Add, BitAnd, BitOr, Div, Mul, Not, Sub};

/// An instruction set's sixteen-lane registers and operations. Its functions are
/// `unsafe` with one contract, said here once: they may be called only where the
/// processor runs the instruction set, which a value of the implementing type proves
/// (and [`Isa::gather_u`] and [`Isa::rows4`] only with indices in bounds).
#[allow(clippy::missing_safety_doc)]
pub trait Isa: Copy {
    /// Sixteen `f32`.
    type F: Copy;
    /// Sixteen `u32`.
    type U: Copy;
    /// Sixteen booleans.
    type M: Copy;

    /// # Safety
    /// For this and every function of the trait: the processor runs the instruction set.
    unsafe fn splat(x: f32) -> Self::F;
    unsafe fn load(x: &Wf) -> Self::F;
    unsafe fn store(x: Self::F) -> Wf;
    unsafe fn add(a: Self::F, b: Self::F) -> Self::F;
    unsafe fn sub(a: Self::F, b: Self::F) -> Self::F;
    unsafe fn mul(a: Self::F, b: Self::F) -> Self::F;
    unsafe fn div(a: Self::F, b: Self::F) -> Self::F;
    unsafe fn sqrt(a: Self::F) -> Self::F;
    /// `if a > b { a } else { b }`.
    unsafe fn max(a: Self::F, b: Self::F) -> Self::F;
    unsafe fn abs(a: Self::F) -> Self::F;
    unsafe fn lt(a: Self::F, b: Self::F) -> Self::M;
    unsafe fn le(a: Self::F, b: Self::F) -> Self::M;
    unsafe fn gt(a: Self::F, b: Self::F) -> Self::M;
    unsafe fn eq(a: Self::F, b: Self::F) -> Self::M;
    /// `a` where `m` is set, else `b`.
    unsafe fn select(m: Self::M, a: Self::F, b: Self::F) -> Self::F;

    /// The four floats from `base[start[i]]` on of each lane `i`: the first of each
    /// lane's four, the second, the third and the fourth.
    ///
    /// # Safety
    /// Also: each lane's four are in bounds of `base`'s allocation.
    unsafe fn rows4(base: *const f32, start: &Wu) -> [Self::F; 4];
    /// `table[index % 32]` at each lane.
    unsafe fn lookup32(table: &[f32; 32], index: Self::U) -> Self::F;

    unsafe fn splat_u(x: u32) -> Self::U;
    unsafe fn load_u(x: &Wu) -> Self::U;
    unsafe fn store_u(x: Self::U) -> Wu;
    unsafe fn add_u(a: Self::U, b: Self::U) -> Self::U;
    unsafe fn mul_u(a: Self::U, b: Self::U) -> Self::U;
    unsafe fn and_u(a: Self::U, b: Self::U) -> Self::U;
    unsafe fn eq_u(a: Self::U, b: Self::U) -> Self::M;
    unsafe fn select_u(m: Self::M, a: Self::U, b: Self::U) -> Self::U;
    /// `base[index]` at the lanes of `m`, zero elsewhere.
    ///
    /// # Safety
    /// Also: every index of a lane of `m` is in bounds of `base`'s allocation.
    unsafe fn gather_u(base: *const u32, index: Self::U, m: Self::M) -> Self::U;

    unsafe fn load_m(x: &Wm) -> Self::M;
    unsafe fn store_m(x: Self::M) -> Wm;
    unsafe fn and_m(a: Self::M, b: Self::M) -> Self::M;
    unsafe fn or_m(a: Self::M, b: Self::M) -> Self::M;
    /// `!a & b`.
    unsafe fn andnot_m(a: Self::M, b: Self::M) -> Self::M;
    unsafe fn not_m(a: Self::M) -> Self::M;
    unsafe fn any(a: Self::M) -> bool;
}

/// Sixteen `f32` lanes of instruction set `I`.
#[derive(Clone, Copy)]
pub struct Vf<I: Isa>(I::F);
/// Sixteen `u32` lanes of instruction set `I`, whose arithmetic wraps.
#[derive(Clone, Copy)]
pub struct Vu<I: Isa>(I::U);
/// A mask of sixteen lanes of instruction set `I`.
#[derive(Clone, Copy)]
pub struct Vm<I: Isa>(I::M);

/// Operations on a token's vectors. Each runs because a vector, or the token that made
/// it, exists only where the processor runs `I`.
macro_rules! binary {
    ($t:ident, $tr:ident, $f:ident, $op:ident) => {
        impl<I: Isa> $tr for $t<I> {
            type Output = $t<I>;
            #[inline(always)]
            fn $f(self, o: $t<I>) -> $t<I> {
                // SAFETY: see the macro.
                $t(unsafe { I::$op(self.0, o.0) })
            }
        }
    };
}

binary!(Vf, Add, add, add);
binary!(Vf, Sub, sub, sub);
binary!(Vf, Mul, mul, mul);
binary!(Vf, Div, div, div);
binary!(Vu, Add, add, add_u);
binary!(Vu, Mul, mul, mul_u);
binary!(Vu, BitAnd, bitand, and_u);
binary!(Vm, BitAnd, bitand, and_m);
binary!(Vm, BitOr, bitor, or_m);

impl<I: Isa> Not for Vm<I> {
    type Output = Vm<I>;
    #[inline(always)]
    fn not(self) -> Vm<I> {
        // SAFETY: as the operations of `binary!`.
        Vm(unsafe { I::not_m(self.0) })
    }
}

// SAFETY (every `unsafe` block of these impls): as the operations of `binary!`.
impl<I: Isa> Vf<I> {
    #[inline(always)]
    pub fn sqrt(self) -> Vf<I> {
        Vf(unsafe { I::sqrt(self.0) })
    }
    /// `if self > o { self } else { o }` at each lane.
    #[inline(always)]
    pub fn max(self, o: Vf<I>) -> Vf<I> {
        Vf(unsafe { I::max(self.0, o.0) })
    }
    #[inline(always)]
    pub fn abs(self) -> Vf<I> {
        Vf(unsafe { I::abs(self.0) })
    }
    #[inline(always)]
    pub fn lt(self, o: Vf<I>) -> Vm<I> {
        Vm(unsafe { I::lt(self.0, o.0) })
    }
    #[inline(always)]
    pub fn le(self, o: Vf<I>) -> Vm<I> {
        Vm(unsafe { I::le(self.0, o.0) })
    }
    #[inline(always)]
    pub fn gt(self, o: Vf<I>) -> Vm<I> {
        Vm(unsafe { I::gt(self.0, o.0) })
    }
    #[inline(always)]
    pub fn eq(self, o: Vf<I>) -> Vm<I> {
        Vm(unsafe { I::eq(self.0, o.0) })
    }
    /// The lanes, as [`super::wide`]'s type.
    #[inline(always)]
    pub fn wide(self) -> Wf {
        unsafe { I::store(self.0) }
    }
}

impl<I: Isa> Vu<I> {
    #[inline(always)]
    pub fn eq(self, o: Vu<I>) -> Vm<I> {
        Vm(unsafe { I::eq_u(self.0, o.0) })
    }
    /// The lanes, as [`super::wide`]'s type.
    #[inline(always)]
    pub fn wide(self) -> Wu {
        unsafe { I::store_u(self.0) }
    }
}

impl<I: Isa> Vm<I> {
    /// `!self & o`.
    #[inline(always)]
    pub fn andnot(self, o: Vm<I>) -> Vm<I> {
        Vm(unsafe { I::andnot_m(self.0, o.0) })
    }
    #[inline(always)]
    pub fn any(self) -> bool {
        unsafe { I::any(self.0) }
    }
    /// `a` at the lanes that are set, else `b`.
    #[inline(always)]
    pub fn select(self, a: Vf<I>, b: Vf<I>) -> Vf<I> {
        Vf(unsafe { I::select(self.0, a.0, b.0) })
    }
    /// `a` at the lanes that are set, else `b`.
    #[inline(always)]
    pub fn select_u(self, a: Vu<I>, b: Vu<I>) -> Vu<I> {
        Vu(unsafe { I::select_u(self.0, a.0, b.0) })
    }
    /// The lanes, as [`super::wide`]'s type.
    #[inline(always)]
    pub fn wide(self) -> Wm {
        unsafe { I::store_m(self.0) }
    }
}

/// What an instruction set's token makes: its vectors from values and arrays.
pub trait Token: Isa {
    #[inline(always)]
    fn splat(self, x: f32) -> Vf<Self> {
        // SAFETY: the token exists only where the processor runs its instruction set.
        Vf(unsafe { <Self as Isa>::splat(x) })
    }
    #[inline(always)]
    fn load(self, x: &Wf) -> Vf<Self> {
        // SAFETY: as above.
        Vf(unsafe { <Self as Isa>::load(x) })
    }
    #[inline(always)]
    fn splat_u(self, x: u32) -> Vu<Self> {
        // SAFETY: as above.
        Vu(unsafe { <Self as Isa>::splat_u(x) })
    }
    #[inline(always)]
    fn load_u(self, x: &Wu) -> Vu<Self> {
        // SAFETY: as above.
        Vu(unsafe { <Self as Isa>::load_u(x) })
    }
    #[inline(always)]
    fn load_m(self, x: &Wm) -> Vm<Self> {
        // SAFETY: as above.
        Vm(unsafe { <Self as Isa>::load_m(x) })
    }
    /// Each lane's run of `width` entries of `table` from `start` on, an index that
    /// would run past the end moved back to the last run; None when the table is
    /// shorter than a run.
    #[inline(always)]
    fn runs(self, table: &[f32], start: Vu<Self>, width: usize) -> Option<Runs<'_, Self>> {
        let last = last_index((table.len() + 1).checked_sub(width)?)?;
        // SAFETY: as above.
        let start = unsafe { <Self as Isa>::store_u(Self::min_u(start.0, last)) };
        Some(Runs { table, start, width, isa: PhantomData })
    }
    /// `table[index % 32]` at each lane, from registers.
    #[inline(always)]
    fn lookup32(self, table: &[f32; 32], index: Vu<Self>) -> Vf<Self> {
        // SAFETY: as above.
        Vf(unsafe { <Self as Isa>::lookup32(table, index.0) })
    }
    /// `table[index]` at the lanes of `m` (zero elsewhere), an index past the end read
    /// as the last entry; zero everywhere from an empty table.
    #[inline(always)]
    fn gather_u(self, table: &[u32], index: Vu<Self>, m: Vm<Self>) -> Vu<Self> {
        let Some(last) = last_index(table.len()) else { return self.splat_u(0) };
        // SAFETY: as above.
        Vu(unsafe { <Self as Isa>::gather_u(table.as_ptr(), Self::min_u(index.0, last), m.0) })
    }
    /// Each lane the smaller of `a` and `b` (for the gathers' bounds).
    ///
    /// # Safety
    /// As [`Isa`]'s functions.
    unsafe fn min_u(a: Self::U, b: u32) -> Self::U;
}

/// The last index of a table of `len` entries that 32-bit signed gather indices reach.
#[inline(always)]
fn last_index(len: usize) -> Option<u32> {
    u32::try_from(len.checked_sub(1)?).ok().map(|l| l.min(i32::MAX as u32))
}

/// Each lane's run of a table's entries ([`Token::runs`]), read four at a time: four
/// loads of a lane's neighbouring entries, where a gather would take four apart.
#[derive(Clone, Copy)]
pub struct Runs<'a, I: Isa> {
    table: &'a [f32],
    /// Where each lane's run starts; every run lies in the table.
    start: Wu,
    width: usize,
    /// Made only by [`Token::runs`], from a token: proof that `I`'s instructions run.
    isa: PhantomData<I>,
}

impl<I: Isa> Runs<'_, I> {
    /// Entries `offset..offset + 4` of each lane's run, as four vectors: each lane's
    /// first, second, third and fourth.
    #[inline(always)]
    pub fn four(&self, offset: usize) -> [Vf<I>; 4] {
        assert!(offset + 4 <= self.width, "four entries past a run's end");
        // SAFETY: `Runs` is made from a token of `I` (`Token::runs`); each run lies in the table
        // (`Token::runs`), and the four entries in the run.
        let [a, b, c, d] = unsafe { I::rows4(self.table.as_ptr().add(offset), &self.start) };
        [Vf(a), Vf(b), Vf(c), Vf(d)]
    }
}

/// Sixteen lanes as [`super::wide`]'s arrays: any processor.
#[derive(Clone, Copy, Debug, Default)]
pub struct Portable;

// SAFETY (of every function here): none is needed; the trait's contract is for the
// instruction sets that need one.
impl Isa for Portable {
    type F = Wf;
    type U = Wu;
    type M = Wm;
    #[inline(always)]
    unsafe fn splat(x: f32) -> Wf {
        Wf::splat(x)
    }
    #[inline(always)]
    unsafe fn load(x: &Wf) -> Wf {
        *x
    }
    #[inline(always)]
    unsafe fn store(x: Wf) -> Wf {
        x
    }
    #[inline(always)]
    unsafe fn add(a: Wf, b: Wf) -> Wf {
        a + b
    }
    #[inline(always)]
    unsafe fn sub(a: Wf, b: Wf) -> Wf {
        a - b
    }
    #[inline(always)]
    unsafe fn mul(a: Wf, b: Wf) -> Wf {
        a * b
    }
    #[inline(always)]
    unsafe fn div(a: Wf, b: Wf) -> Wf {
        a / b
    }
    #[inline(always)]
    unsafe fn sqrt(a: Wf) -> Wf {
        a.sqrt()
    }
    #[inline(always)]
    unsafe fn max(a: Wf, b: Wf) -> Wf {
        a.gt_max(b)
    }
    #[inline(always)]
    unsafe fn abs(a: Wf) -> Wf {
        a.abs()
    }
    #[inline(always)]
    unsafe fn lt(a: Wf, b: Wf) -> Wm {
        a.lt(b)
    }
    #[inline(always)]
    unsafe fn le(a: Wf, b: Wf) -> Wm {
        a.le(b)
    }
    #[inline(always)]
    unsafe fn gt(a: Wf, b: Wf) -> Wm {
        a.gt(b)
    }
    #[inline(always)]
    unsafe fn eq(a: Wf, b: Wf) -> Wm {
        a.eq(b)
    }
    #[inline(always)]
    unsafe fn select(m: Wm, a: Wf, b: Wf) -> Wf {
        m.select(a, b)
    }
    #[inline(always)]
    unsafe fn rows4(base: *const f32, start: &Wu) -> [Wf; 4] {
        let mut out = [Wf::splat(0.0); 4];
        for i in 0..W {
            for (j, o) in out.iter_mut().enumerate() {
                // SAFETY: the caller's: the four are in bounds.
                o.0[i] = unsafe { *base.add(start.0[i] as usize + j) };
            }
        }
        out
    }
    #[inline(always)]
    unsafe fn lookup32(table: &[f32; 32], index: Wu) -> Wf {
        let mut out = Wf::splat(0.0);
        for i in 0..W {
            out.0[i] = table[index.0[i] as usize % 32];
        }
        out
    }
    #[inline(always)]
    unsafe fn splat_u(x: u32) -> Wu {
        Wu::splat(x)
    }
    #[inline(always)]
    unsafe fn load_u(x: &Wu) -> Wu {
        *x
    }
    #[inline(always)]
    unsafe fn store_u(x: Wu) -> Wu {
        x
    }
    #[inline(always)]
    unsafe fn add_u(a: Wu, b: Wu) -> Wu {
        a + b
    }
    #[inline(always)]
    unsafe fn mul_u(a: Wu, b: Wu) -> Wu {
        a * b
    }
    #[inline(always)]
    unsafe fn and_u(a: Wu, b: Wu) -> Wu {
        a & b
    }
    #[inline(always)]
    unsafe fn eq_u(a: Wu, b: Wu) -> Wm {
        a.eq(b)
    }
    #[inline(always)]
    unsafe fn select_u(m: Wm, a: Wu, b: Wu) -> Wu {
        m.select_u(a, b)
    }
    #[inline(always)]
    unsafe fn gather_u(base: *const u32, index: Wu, m: Wm) -> Wu {
        let mut out = Wu::splat(0);
        for i in 0..W {
            if m.get(i) {
                // SAFETY: the caller's: the index is in bounds.
                out.0[i] = unsafe { *base.add(index.0[i] as usize) };
            }
        }
        out
    }
    #[inline(always)]
    unsafe fn load_m(x: &Wm) -> Wm {
        *x
    }
    #[inline(always)]
    unsafe fn store_m(x: Wm) -> Wm {
        x
    }
    #[inline(always)]
    unsafe fn and_m(a: Wm, b: Wm) -> Wm {
        a & b
    }
    #[inline(always)]
    unsafe fn or_m(a: Wm, b: Wm) -> Wm {
        a | b
    }
    #[inline(always)]
    unsafe fn andnot_m(a: Wm, b: Wm) -> Wm {
        a.andnot(b)
    }
    #[inline(always)]
    unsafe fn not_m(a: Wm) -> Wm {
        !a
    }
    #[inline(always)]
    unsafe fn any(a: Wm) -> bool {
        a.any()
    }
}

impl Token for Portable {
    #[inline(always)]
    unsafe fn min_u(a: Wu, b: u32) -> Wu {
        a.min(Wu::splat(b))
    }
}

#[cfg(target_arch = "x86_64")]
pub use x86::{Avx2, Avx512};

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{Isa, Token, W, Wf, Wm, Wu};
    use std::arch::x86_64::*;

    /// Sixteen lanes in one AVX-512 register, masks in a `k` register.
    #[derive(Clone, Copy, Debug)]
    pub struct Avx512(());

    impl Avx512 {
        /// The token, where the processor has AVX-512 F.
        pub fn new() -> Option<Avx512> {
            is_x86_feature_detected!("avx512f").then_some(Avx512(()))
        }
        /// The token without a check.
        ///
        /// # Safety
        /// The processor has AVX-512 F.
        pub unsafe fn new_unchecked() -> Avx512 {
            Avx512(())
        }
    }

    // SAFETY (every `unsafe` block here): the trait's contract, that the processor has
    // AVX-512 F; `Wf`, `Wu` and `Wm` are 64-byte aligned arrays of 16 four-byte lanes.
    impl Isa for Avx512 {
        type F = __m512;
        type U = __m512i;
        type M = __mmask16;
        #[inline(always)]
        unsafe fn splat(x: f32) -> __m512 {
            unsafe { _mm512_set1_ps(x) }
        }
        #[inline(always)]
        unsafe fn load(x: &Wf) -> __m512 {
            unsafe { _mm512_load_ps(x.0.as_ptr()) }
        }
        #[inline(always)]
        unsafe fn store(x: __m512) -> Wf {
            let mut out = Wf([0.0; W]);
            unsafe { _mm512_store_ps(out.0.as_mut_ptr(), x) };
            out
        }
        #[inline(always)]
        unsafe fn add(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_add_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn sub(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_sub_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn mul(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_mul_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn div(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_div_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn sqrt(a: __m512) -> __m512 {
            unsafe { _mm512_sqrt_ps(a) }
        }
        #[inline(always)]
        unsafe fn max(a: __m512, b: __m512) -> __m512 {
            // `vmaxps` gives the second operand unless the first is greater.
            unsafe { _mm512_max_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn abs(a: __m512) -> __m512 {
            unsafe {
                _mm512_castsi512_ps(_mm512_and_si512(_mm512_castps_si512(a), _mm512_set1_epi32(i32::MAX)))
            }
        }
        #[inline(always)]
        unsafe fn lt(a: __m512, b: __m512) -> __mmask16 {
            unsafe { _mm512_cmp_ps_mask::<_CMP_LT_OQ>(a, b) }
        }
        #[inline(always)]
        unsafe fn le(a: __m512, b: __m512) -> __mmask16 {
            unsafe { _mm512_cmp_ps_mask::<_CMP_LE_OQ>(a, b) }
        }
        #[inline(always)]
        unsafe fn gt(a: __m512, b: __m512) -> __mmask16 {
            unsafe { _mm512_cmp_ps_mask::<_CMP_GT_OQ>(a, b) }
        }
        #[inline(always)]
        unsafe fn eq(a: __m512, b: __m512) -> __mmask16 {
            unsafe { _mm512_cmp_ps_mask::<_CMP_EQ_OQ>(a, b) }
        }
        #[inline(always)]
        unsafe fn select(m: __mmask16, a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_mask_blend_ps(m, b, a) }
        }
        #[inline(always)]
        unsafe fn rows4(base: *const f32, start: &Wu) -> [__m512; 4] {
            unsafe {
                let at = |i: usize| base.add(start.0[i] as usize);
                // Register g holds lanes g, 4 + g, 8 + g and 12 + g, a lane's four in
                // each quarter; a transpose within the quarters then gives each vector
                // its lanes in order. (A macro: see `lookup32` of `Avx2`.)
                macro_rules! row {
                    ($g:expr) => {{
                        let r = _mm512_castps128_ps512(_mm_loadu_ps(at($g)));
                        let r = _mm512_insertf32x4::<1>(r, _mm_loadu_ps(at(4 + $g)));
                        let r = _mm512_insertf32x4::<2>(r, _mm_loadu_ps(at(8 + $g)));
                        _mm512_insertf32x4::<3>(r, _mm_loadu_ps(at(12 + $g)))
                    }};
                }
                let (r0, r1, r2, r3) = (row!(0), row!(1), row!(2), row!(3));
                let (t0, t1) = (_mm512_unpacklo_ps(r0, r1), _mm512_unpackhi_ps(r0, r1));
                let (t2, t3) = (_mm512_unpacklo_ps(r2, r3), _mm512_unpackhi_ps(r2, r3));
                let (t0, t1, t2, t3) =
                    (_mm512_castps_pd(t0), _mm512_castps_pd(t1), _mm512_castps_pd(t2), _mm512_castps_pd(t3));
                [
                    _mm512_castpd_ps(_mm512_unpacklo_pd(t0, t2)),
                    _mm512_castpd_ps(_mm512_unpackhi_pd(t0, t2)),
                    _mm512_castpd_ps(_mm512_unpacklo_pd(t1, t3)),
                    _mm512_castpd_ps(_mm512_unpackhi_pd(t1, t3)),
                ]
            }
        }
        #[inline(always)]
        unsafe fn lookup32(table: &[f32; 32], index: __m512i) -> __m512 {
            unsafe {
                let (lo, hi) = (_mm512_loadu_ps(table.as_ptr()), _mm512_loadu_ps(table.as_ptr().add(16)));
                // The low five bits of each index choose among the two registers' lanes.
                _mm512_permutex2var_ps(lo, index, hi)
            }
        }
        #[inline(always)]
        unsafe fn splat_u(x: u32) -> __m512i {
            unsafe { _mm512_set1_epi32(x as i32) }
        }
        #[inline(always)]
        unsafe fn load_u(x: &Wu) -> __m512i {
            unsafe { _mm512_load_si512(x.0.as_ptr().cast()) }
        }
        #[inline(always)]
        unsafe fn store_u(x: __m512i) -> Wu {
            let mut out = Wu([0; W]);
            unsafe { _mm512_store_si512(out.0.as_mut_ptr().cast(), x) };
            out
        }
        #[inline(always)]
        unsafe fn add_u(a: __m512i, b: __m512i) -> __m512i {
            unsafe { _mm512_add_epi32(a, b) }
        }
        #[inline(always)]
        unsafe fn mul_u(a: __m512i, b: __m512i) -> __m512i {
            unsafe { _mm512_mullo_epi32(a, b) }
        }
        #[inline(always)]
        unsafe fn and_u(a: __m512i, b: __m512i) -> __m512i {
            unsafe { _mm512_and_si512(a, b) }
        }
        #[inline(always)]
        unsafe fn eq_u(a: __m512i, b: __m512i) -> __mmask16 {
            unsafe { _mm512_cmpeq_epi32_mask(a, b) }
        }
        #[inline(always)]
        unsafe fn select_u(m: __mmask16, a: __m512i, b: __m512i) -> __m512i {
            unsafe { _mm512_mask_blend_epi32(m, b, a) }
        }
        #[inline(always)]
        unsafe fn gather_u(base: *const u32, index: __m512i, m: __mmask16) -> __m512i {
            unsafe { _mm512_mask_i32gather_epi32::<4>(_mm512_setzero_si512(), m, index, base.cast()) }
        }
        #[inline(always)]
        unsafe fn load_m(x: &Wm) -> __mmask16 {
            unsafe { _mm512_test_epi32_mask(_mm512_load_si512(x.0.as_ptr().cast()), _mm512_set1_epi32(-1)) }
        }
        #[inline(always)]
        unsafe fn store_m(x: __mmask16) -> Wm {
            let mut out = Wm([0; W]);
            unsafe { _mm512_store_si512(out.0.as_mut_ptr().cast(), _mm512_maskz_set1_epi32(x, -1)) };
            out
        }
        #[inline(always)]
        unsafe fn and_m(a: __mmask16, b: __mmask16) -> __mmask16 {
            a & b
        }
        #[inline(always)]
        unsafe fn or_m(a: __mmask16, b: __mmask16) -> __mmask16 {
            a | b
        }
        #[inline(always)]
        unsafe fn andnot_m(a: __mmask16, b: __mmask16) -> __mmask16 {
            !a & b
        }
        #[inline(always)]
        unsafe fn not_m(a: __mmask16) -> __mmask16 {
            !a
        }
        #[inline(always)]
        unsafe fn any(a: __mmask16) -> bool {
            a != 0
        }
    }

    impl Token for Avx512 {
        #[inline(always)]
        unsafe fn min_u(a: __m512i, b: u32) -> __m512i {
            unsafe { _mm512_min_epu32(a, _mm512_set1_epi32(b as i32)) }
        }
    }

    /// Sixteen lanes in two AVX2 registers, masks as lanes of all bits set or none.
    #[derive(Clone, Copy, Debug)]
    pub struct Avx2(());

    impl Avx2 {
        /// The token, where the processor has AVX2.
        pub fn new() -> Option<Avx2> {
            is_x86_feature_detected!("avx2").then_some(Avx2(()))
        }
        /// The token without a check.
        ///
        /// # Safety
        /// The processor has AVX2.
        pub unsafe fn new_unchecked() -> Avx2 {
            Avx2(())
        }
    }

    /// Both halves of a pair of registers through `f`.
    macro_rules! halves {
        (|$h:ident| $e:expr) => {{
            let $h = 0;
            let lo = $e;
            let $h = 1;
            let hi = $e;
            [lo, hi]
        }};
    }

    // SAFETY (every `unsafe` block here): the trait's contract, that the processor has
    // AVX2; each half of `Wf`, `Wu` and `Wm` is 32-byte aligned.
    impl Isa for Avx2 {
        type F = [__m256; 2];
        type U = [__m256i; 2];
        type M = [__m256; 2];
        #[inline(always)]
        unsafe fn splat(x: f32) -> [__m256; 2] {
            unsafe { [_mm256_set1_ps(x); 2] }
        }
        #[inline(always)]
        unsafe fn load(x: &Wf) -> [__m256; 2] {
            unsafe { halves!(|h| _mm256_load_ps(x.0.as_ptr().add(8 * h))) }
        }
        #[inline(always)]
        unsafe fn store(x: [__m256; 2]) -> Wf {
            let mut out = Wf([0.0; W]);
            for (h, x) in x.into_iter().enumerate() {
                unsafe { _mm256_store_ps(out.0.as_mut_ptr().add(8 * h), x) };
            }
            out
        }
        #[inline(always)]
        unsafe fn add(a: [__m256; 2], b: [__m256; 2]) -> [__m256; 2] {
            unsafe { halves!(|h| _mm256_add_ps(a[h], b[h])) }
        }
        #[inline(always)]
        unsafe fn sub(a: [__m256; 2], b: [__m256; 2]) -> [__m256; 2] {
            unsafe { halves!(|h| _mm256_sub_ps(a[h], b[h])) }
        }
        #[inline(always)]
        unsafe fn mul(a: [__m256; 2], b: [__m256; 2]) -> [__m256; 2] {
            unsafe { halves!(|h| _mm256_mul_ps(a[h], b[h])) }
        }
        #[inline(always)]
        unsafe fn div(a: [__m256; 2], b: [__m256; 2]) -> [__m256; 2] {
            unsafe { halves!(|h| _mm256_div_ps(a[h], b[h])) }
        }
        #[inline(always)]
        unsafe fn sqrt(a: [__m256; 2]) -> [__m256; 2] {
            unsafe { halves!(|h| _mm256_sqrt_ps(a[h])) }
        }
        #[inline(always)]
        unsafe fn max(a: [__m256; 2], b: [__m256; 2]) -> [__m256; 2] {
            // `vmaxps` gives the second operand unless the first is greater.
            unsafe { halves!(|h| _mm256_max_ps(a[h], b[h])) }
        }
        #[inline(always)]
        unsafe fn abs(a: [__m256; 2]) -> [__m256; 2] {
            unsafe {
                let magnitude = _mm256_castsi256_ps(_mm256_set1_epi32(i32::MAX));
                halves!(|h| _mm256_and_ps(a[h], magnitude))
            }
        }
        #[inline(always)]
        unsafe fn lt(a: [__m256; 2], b: [__m256; 2]) -> [__m256; 2] {
            unsafe { halves!(|h| _mm256_cmp_ps::<_CMP_LT_OQ>(a[h], b[h])) }
        }
        #[inline(always)]
        unsafe fn le(a: [__m256; 2], b: [__m256; 2]) -> [__m256; 2] {
            unsafe { halves!(|h| _mm256_cmp_ps::<_CMP_LE_OQ>(a[h], b[h])) }
        }
        #[inline(always)]
        unsafe fn gt(a: [__m256; 2], b: [__m256; 2]) -> [__m256; 2] {
            unsafe { halves!(|h| _mm256_cmp_ps::<_CMP_GT_OQ>(a[h], b[h])) }
        }
        #[inline(always)]
        unsafe fn eq(a: [__m256; 2], b: [__m256; 2]) -> [__m256; 2] {
            unsafe { halves!(|h| _mm256_cmp_ps::<_CMP_EQ_OQ>(a[h], b[h])) }
        }
        #[inline(always)]
        unsafe fn select(m: [__m256; 2], a: [__m256; 2], b: [__m256; 2]) -> [__m256; 2] {
            unsafe { halves!(|h| _mm256_blendv_ps(b[h], a[h], m[h])) }
        }
        #[inline(always)]
        unsafe fn rows4(base: *const f32, start: &Wu) -> [[__m256; 2]; 4] {
            unsafe {
                // Register j of half h holds lanes 8h + j and 8h + 4 + j, a lane's four
                // in each half register; a transpose within the halves puts the lanes in
                // order. (Macros: see `lookup32`.)
                macro_rules! row {
                    ($lane:expr) => {{
                        let at = |i: usize| base.add(start.0[i] as usize);
                        _mm256_insertf128_ps::<1>(
                            _mm256_castps128_ps256(_mm_loadu_ps(at($lane))),
                            _mm_loadu_ps(at($lane + 4)),
                        )
                    }};
                }
                macro_rules! half {
                    ($h:expr) => {{
                        let (r0, r1, r2, r3) =
                            (row!(8 * $h), row!(8 * $h + 1), row!(8 * $h + 2), row!(8 * $h + 3));
                        let (t0, t1) = (_mm256_unpacklo_ps(r0, r1), _mm256_unpackhi_ps(r0, r1));
                        let (t2, t3) = (_mm256_unpacklo_ps(r2, r3), _mm256_unpackhi_ps(r2, r3));
                        let (t0, t1, t2, t3) = (
                            _mm256_castps_pd(t0),
                            _mm256_castps_pd(t1),
                            _mm256_castps_pd(t2),
                            _mm256_castps_pd(t3),
                        );
                        [
                            _mm256_castpd_ps(_mm256_unpacklo_pd(t0, t2)),
                            _mm256_castpd_ps(_mm256_unpackhi_pd(t0, t2)),
                            _mm256_castpd_ps(_mm256_unpacklo_pd(t1, t3)),
                            _mm256_castpd_ps(_mm256_unpackhi_pd(t1, t3)),
                        ]
                    }};
                }
                let (lo, hi) = (half!(0), half!(1));
                [[lo[0], hi[0]], [lo[1], hi[1]], [lo[2], hi[2]], [lo[3], hi[3]]]
            }
        }
        #[inline(always)]
        unsafe fn lookup32(table: &[f32; 32], index: [__m256i; 2]) -> [__m256; 2] {
            // (No closures here: one is compiled without AVX2, its intrinsics calls.)
            unsafe {
                let t = table.as_ptr();
                let q = [
                    _mm256_loadu_ps(t),
                    _mm256_loadu_ps(t.add(8)),
                    _mm256_loadu_ps(t.add(16)),
                    _mm256_loadu_ps(t.add(24)),
                ];
                halves!(|h| {
                    // Each index's low three bits choose within an eighth, bits 3 and 4
                    // (moved to the sign, which `blendv` reads) among the four.
                    let i = index[h];
                    let bit3 = _mm256_castsi256_ps(_mm256_slli_epi32::<28>(i));
                    let bit4 = _mm256_castsi256_ps(_mm256_slli_epi32::<27>(i));
                    let low = _mm256_blendv_ps(
                        _mm256_permutevar8x32_ps(q[0], i),
                        _mm256_permutevar8x32_ps(q[1], i),
                        bit3,
                    );
                    let high = _mm256_blendv_ps(
                        _mm256_permutevar8x32_ps(q[2], i),
                        _mm256_permutevar8x32_ps(q[3], i),
                        bit3,
                    );
                    _mm256_blendv_ps(low, high, bit4)
                })
            }
        }
        #[inline(always)]
        unsafe fn splat_u(x: u32) -> [__m256i; 2] {
            unsafe { [_mm256_set1_epi32(x as i32); 2] }
        }
        #[inline(always)]
        unsafe fn load_u(x: &Wu) -> [__m256i; 2] {
            unsafe { halves!(|h| _mm256_load_si256(x.0.as_ptr().add(8 * h).cast())) }
        }
        #[inline(always)]
        unsafe fn store_u(x: [__m256i; 2]) -> Wu {
            let mut out = Wu([0; W]);
            for (h, x) in x.into_iter().enumerate() {
                unsafe { _mm256_store_si256(out.0.as_mut_ptr().add(8 * h).cast(), x) };
            }
            out
        }
        #[inline(always)]
        unsafe fn add_u(a: [__m256i; 2], b: [__m256i; 2]) -> [__m256i; 2] {
            unsafe { halves!(|h| _mm256_add_epi32(a[h], b[h])) }
        }
        #[inline(always)]
        unsafe fn mul_u(a: [__m256i; 2], b: [__m256i; 2]) -> [__m256i; 2] {
            unsafe { halves!(|h| _mm256_mullo_epi32(a[h], b[h])) }
        }
        #[inline(always)]
        unsafe fn and_u(a: [__m256i; 2], b: [__m256i; 2]) -> [__m256i; 2] {
            unsafe { halves!(|h| _mm256_and_si256(a[h], b[h])) }
        }
        #[inline(always)]
        unsafe fn eq_u(a: [__m256i; 2], b: [__m256i; 2]) -> [__m256; 2] {
            unsafe { halves!(|h| _mm256_castsi256_ps(_mm256_cmpeq_epi32(a[h], b[h]))) }
        }
        #[inline(always)]
        unsafe fn select_u(m: [__m256; 2], a: [__m256i; 2], b: [__m256i; 2]) -> [__m256i; 2] {
            unsafe {
                halves!(|h| _mm256_castps_si256(_mm256_blendv_ps(
                    _mm256_castsi256_ps(b[h]),
                    _mm256_castsi256_ps(a[h]),
                    m[h]
                )))
            }
        }
        #[inline(always)]
        unsafe fn gather_u(base: *const u32, index: [__m256i; 2], m: [__m256; 2]) -> [__m256i; 2] {
            unsafe {
                halves!(|h| _mm256_mask_i32gather_epi32::<4>(
                    _mm256_setzero_si256(),
                    base.cast(),
                    index[h],
                    _mm256_castps_si256(m[h])
                ))
            }
        }
        #[inline(always)]
        unsafe fn load_m(x: &Wm) -> [__m256; 2] {
            unsafe { halves!(|h| _mm256_load_ps(x.0.as_ptr().add(8 * h).cast())) }
        }
        #[inline(always)]
        unsafe fn store_m(x: [__m256; 2]) -> Wm {
            let mut out = Wm([0; W]);
            for (h, x) in x.into_iter().enumerate() {
                unsafe { _mm256_store_ps(out.0.as_mut_ptr().add(8 * h).cast(), x) };
            }
            out
        }
        #[inline(always)]
        unsafe fn and_m(a: [__m256; 2], b: [__m256; 2]) -> [__m256; 2] {
            unsafe { halves!(|h| _mm256_and_ps(a[h], b[h])) }
        }
        #[inline(always)]
        unsafe fn or_m(a: [__m256; 2], b: [__m256; 2]) -> [__m256; 2] {
            unsafe { halves!(|h| _mm256_or_ps(a[h], b[h])) }
        }
        #[inline(always)]
        unsafe fn andnot_m(a: [__m256; 2], b: [__m256; 2]) -> [__m256; 2] {
            unsafe { halves!(|h| _mm256_andnot_ps(a[h], b[h])) }
        }
        #[inline(always)]
        unsafe fn not_m(a: [__m256; 2]) -> [__m256; 2] {
            unsafe {
                let all = _mm256_castsi256_ps(_mm256_set1_epi32(-1));
                halves!(|h| _mm256_xor_ps(a[h], all))
            }
        }
        #[inline(always)]
        unsafe fn any(a: [__m256; 2]) -> bool {
            unsafe { _mm256_movemask_ps(_mm256_or_ps(a[0], a[1])) != 0 }
        }
    }

    impl Token for Avx2 {
        #[inline(always)]
        unsafe fn min_u(a: [__m256i; 2], b: u32) -> [__m256i; 2] {
            unsafe {
                let b = _mm256_set1_epi32(b as i32);
                halves!(|h| _mm256_min_epu32(a[h], b))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sixteen lanes of awkward numbers: signed zeros, NaN, infinities, tiny and large.
    fn awkward(seed: u32) -> Wf {
        let special = [0.0, -0.0, f32::NAN, f32::INFINITY, -f32::INFINITY, 1e-40, -3.5, 1.0];
        let mut x = seed.wrapping_mul(2654435761) | 1;
        Wf(std::array::from_fn(|i| {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            if i % 3 == 0 { special[(x % 8) as usize] } else { (x as f32 / u32::MAX as f32 - 0.5) * 8.0 }
        }))
    }

    /// Every operation of an instruction set, on awkward numbers, as bits.
    fn run<I: Token>(t: I, seed: u32) -> Vec<u32> {
        let (a, b) = (awkward(seed), awkward(seed + 7));
        let (va, vb) = (t.load(&a), t.load(&b));
        let index = t.load_u(&Wu(std::array::from_fn(|i| (seed as usize * 5 + i * 7) as u32 % 40)));
        let table: Vec<f32> = (0..40).map(|i| i as f32 * 0.5 - 3.0).collect();
        let top: [f32; 32] = std::array::from_fn(|i| i as f32 + 0.25);
        let m = va.lt(vb);
        let mut out = Vec::new();
        for v in [
            va + vb,
            va - vb,
            va * vb,
            va / vb,
            va.sqrt(),
            va.max(vb),
            va.abs(),
            m.select(va, vb),
            va.le(vb).select(va, vb),
            va.gt(vb).select(va, vb),
            va.eq(vb).select(va, vb),
            t.lookup32(&top, index),
        ] {
            out.extend(v.wide().0.map(f32::to_bits));
        }
        // Runs of six from each index (those past the end moved back), four at a time.
        let runs = t.runs(&table, index, 6).expect("a table longer than a run");
        for v in runs.four(0).into_iter().chain(runs.four(2)) {
            out.extend(v.wide().0.map(f32::to_bits));
        }
        assert!(t.runs(&table[..5], index, 6).is_none());
        let u = index * t.splat_u(3) + t.splat_u(1);
        for v in [u, u & t.splat_u(6), m.select_u(u, index), t.gather_u(&[5, 6, 7], index, !m)] {
            out.extend(v.wide().0);
        }
        for v in [m & va.gt(vb), m | va.eq(vb), m.andnot(va.le(vb)), !m, u.eq(index)] {
            out.extend(v.wide().0);
            out.push(v.any() as u32);
        }
        out
    }

    /// The instruction sets' vectors give the portable arrays' bits, operation by
    /// operation.
    #[test]
    fn every_instruction_set_computes_the_same_bits() {
        for seed in 0..50 {
            let want = run(Portable, seed);
            #[cfg(target_arch = "x86_64")]
            {
                if let Some(t) = Avx2::new() {
                    assert_eq!(run(t, seed), want, "AVX2, seed {seed}");
                }
                if let Some(t) = Avx512::new() {
                    assert_eq!(run(t, seed), want, "AVX-512, seed {seed}");
                }
            }
        }
    }
}
