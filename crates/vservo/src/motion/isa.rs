//! The instruction set the estimator's row kernels (the fused pass, the pyramids, the
//! interpolation-bias sums; the renderer's spans and noise too) run in, chosen once at run time.

/// The instruction set the fused pass and the pyramids are compiled for: the same Rust code,
/// built again with AVX2 and FMA enabled (8 lanes in one register, 16 registers, fused
/// multiply-adds) and with AVX-512 (16 lanes, 32 registers), the widest the processor has
/// chosen at run time; baseline x86-64 (SSE2) otherwise. Ordered from narrowest to widest.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum Isa {
    /// Whatever the compile target guarantees (SSE2 on x86-64).
    Baseline,
    /// AVX2 + FMA (x86-64 only, detected at run time).
    Avx2Fma,
    /// AVX-512 (F, VL, BW, DQ) with AVX2 and FMA (x86-64 only, detected at run time).
    Avx512,
}

impl Isa {
    /// The widest instruction set this processor has, capped by the environment variable
    /// `VSERVO_SIMD` (`baseline` or `avx2`) when it is set: for tools that cannot run every
    /// instruction (valgrind 3.19 stops at some AVX2 ones) and for comparisons. Read once.
    pub(crate) fn detect() -> Isa {
        static CHOSEN: std::sync::OnceLock<Isa> = std::sync::OnceLock::new();
        *CHOSEN.get_or_init(|| {
            let cap = match std::env::var("VSERVO_SIMD").as_deref() {
                Ok("baseline") => Isa::Baseline,
                Ok("avx2") => Isa::Avx2Fma,
                _ => Isa::Avx512,
            };
            Isa::processor().min(cap)
        })
    }

    /// The widest instruction set this processor has.
    fn processor() -> Isa {
        #[cfg(target_arch = "x86_64")]
        {
            let avx2 = std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma");
            let avx512 = std::is_x86_feature_detected!("avx512f")
                && std::is_x86_feature_detected!("avx512vl")
                && std::is_x86_feature_detected!("avx512bw")
                && std::is_x86_feature_detected!("avx512dq");
            if avx2 && avx512 {
                return Isa::Avx512;
            }
            if avx2 {
                return Isa::Avx2Fma;
            }
        }
        Isa::Baseline
    }
}
