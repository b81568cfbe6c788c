//! The vector instructions the traversal kernels run with, chosen at run time.
//!
//! The crate is built for the target's baseline (SSE2 on x86-64), so that one binary
//! runs on every machine of the architecture. The traversal kernels are compiled once
//! per [`Isa`] inside functions with `#[target_feature]`, whose bodies inline the node
//! and triangle tests; [`crate::geometry::Bvh`] calls the best available one. Every
//! variant does the same IEEE operations lane by lane, in the same order and without
//! fused multiply-adds, so all of them find the same hits, bit for bit.

use std::sync::OnceLock;

/// A set of vector instructions the kernels can be compiled for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Isa {
    /// The target's baseline: SSE2 on x86-64 (four lanes), NEON on AArch64, whatever
    /// the compiler makes of plain code elsewhere.
    Baseline,
    /// AVX2 with FMA, BMI1, BMI2, LZCNT and POPCNT (x86-64-v3): eight lanes.
    Avx2,
    /// AVX-512 F, VL, BW, DQ and CD on top of [`Isa::Avx2`] (x86-64-v4): eight lanes
    /// with mask registers.
    Avx512,
}

impl Isa {
    /// Every variant, narrowest first.
    pub const ALL: [Isa; 3] = [Isa::Baseline, Isa::Avx2, Isa::Avx512];

    /// The name [`Isa::from_name`] reads: `baseline`, `avx2` or `avx512`.
    pub fn name(self) -> &'static str {
        match self {
            Isa::Baseline => "baseline",
            Isa::Avx2 => "avx2",
            Isa::Avx512 => "avx512",
        }
    }

    /// The variant of a name (as [`Isa::name`] gives it).
    pub fn from_name(name: &str) -> Option<Isa> {
        Isa::ALL.into_iter().find(|i| i.name() == name)
    }

    /// Whether this machine runs the variant.
    pub fn is_available(self) -> bool {
        match self {
            Isa::Baseline => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => {
                is_x86_feature_detected!("avx2")
                    && is_x86_feature_detected!("fma")
                    && is_x86_feature_detected!("bmi1")
                    && is_x86_feature_detected!("bmi2")
                    && is_x86_feature_detected!("lzcnt")
                    && is_x86_feature_detected!("popcnt")
            }
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => {
                Isa::Avx2.is_available()
                    && is_x86_feature_detected!("avx512f")
                    && is_x86_feature_detected!("avx512vl")
                    && is_x86_feature_detected!("avx512bw")
                    && is_x86_feature_detected!("avx512dq")
                    && is_x86_feature_detected!("avx512cd")
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// The variants this machine runs, narrowest first.
    pub fn available() -> Vec<Isa> {
        Isa::ALL.into_iter().filter(|i| i.is_available()).collect()
    }

    /// The variant the kernels use: the widest available, or the one the environment
    /// variable `RAYFILE_ISA` names (`baseline`, `avx2`, `avx512`) when this machine
    /// runs it, for comparisons. Decided once per process.
    pub fn selected() -> Isa {
        static CHOICE: OnceLock<Isa> = OnceLock::new();
        *CHOICE.get_or_init(|| {
            let widest = Isa::available().pop().unwrap_or(Isa::Baseline);
            match std::env::var("RAYFILE_ISA") {
                Ok(name) => match Isa::from_name(&name) {
                    Some(isa) if isa.is_available() => isa,
                    _ => {
                        eprintln!(
                            "RAYFILE_ISA={name}: not a kernel variant this machine runs; using {}",
                            widest.name()
                        );
                        widest
                    }
                },
                Err(_) => widest,
            }
        })
    }
}
