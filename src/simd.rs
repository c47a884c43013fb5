//! Which SIMD build of the hot loops runs on this CPU.

/// The builds of the hot loops (the quadrature's node loops in `intensity`, the EM sums in
/// `model`): the same Rust code compiled for the baseline target (SSE2 on x86-64), for AVX2
/// and for AVX-512, chosen at run time. No fused multiply-adds are used (Rust does not
/// contract `a * b + c`) and the sums keep eight partial sums whatever the vector width, so
/// all builds give the same bits (tested).
/// `CF_SCAN_SIMD=baseline|avx2|avx512` picks a narrower build than the CPU allows (for
/// benchmarks); a wider one than the CPU has is never used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Simd {
    /// The target's baseline (SSE2 on x86-64: 4 nodes per instruction).
    Baseline,
    /// AVX2: 8 nodes per instruction.
    Avx2,
    /// AVX-512 (F, VL, DQ): 16 nodes per instruction.
    Avx512,
}

impl Simd {
    /// The widest build this CPU runs, capped by `CF_SCAN_SIMD`.
    pub fn detect() -> Simd {
        let cap = match std::env::var("CF_SCAN_SIMD").as_deref() {
            Ok("baseline") | Ok("sse2") => Simd::Baseline,
            Ok("avx2") => Simd::Avx2,
            _ => Simd::Avx512,
        };
        Simd::supported()
            .into_iter()
            .rfind(|s| *s as u8 <= cap as u8)
            .unwrap_or(Simd::Baseline)
    }

    /// The builds this CPU can run, narrowest first.
    pub fn supported() -> Vec<Simd> {
        let mut v = vec![Simd::Baseline];
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                v.push(Simd::Avx2);
                if std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512vl")
                    && std::arch::is_x86_feature_detected!("avx512dq")
                {
                    v.push(Simd::Avx512);
                }
            }
        }
        v
    }
}

/// `simd_builds! { vis fn name(args) -> T = body; }` defines `vis fn name(simd: Simd, args) -> T`,
/// which runs `body(args)` compiled for the build that `simd` names: the target's baseline,
/// AVX2 or AVX-512 (`body` is `#[inline(always)]`, so each build gets a copy of its own). It is
/// the one place where the builds are called, and where the safety argument is made.
macro_rules! simd_builds {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) -> $ret:ty = $body:path;) => {
        $(#[$m])*
        $vis fn $name(simd: $crate::simd::Simd, $($arg: $ty),*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2")]
                unsafe fn avx512($($arg: $ty),*) -> $ret {
                    $body($($arg),*)
                }
                #[target_feature(enable = "avx2")]
                unsafe fn avx2($($arg: $ty),*) -> $ret {
                    $body($($arg),*)
                }
                match simd {
                    // SAFETY: a build other than the baseline is only chosen where the CPU has
                    // its features (`Simd::detect`, `Simd::supported`).
                    $crate::simd::Simd::Avx512 => return unsafe { avx512($($arg),*) },
                    $crate::simd::Simd::Avx2 => return unsafe { avx2($($arg),*) },
                    $crate::simd::Simd::Baseline => {}
                }
            }
            let _ = simd;
            $body($($arg),*)
        }
    };
}
pub(crate) use simd_builds;
