//! Timing helpers for benchmarks: the median of repeated calls, and this
//! machine's GEMM rate, which a benchmark prints beside its own figures so
//! that runs on different machines (or on a busy one) can be compared.

use crate::error::Result;
use std::time::Instant;

/// Median wall time in ms of `f` after two warm-up calls; repeats until about
/// half a second is spent (at least 5, at most 50 repeats).
pub fn median_ms(mut f: impl FnMut() -> Result<()>) -> Result<(f64, usize)> {
    f()?;
    f()?;
    let mut times = Vec::new();
    let start = Instant::now();
    while times.len() < 5 || (times.len() < 50 && start.elapsed().as_secs_f64() < 0.5) {
        let t = Instant::now();
        f()?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    let k = times.len();
    let median = if k % 2 == 1 {
        times[k / 2]
    } else {
        0.5 * (times[k / 2 - 1] + times[k / 2])
    };
    Ok((median, k))
}

/// This machine's f32 GEMM rate in GFLOP/s: the median of a few `n x n` by
/// `n x n` products on `threads` threads (gemm, the library candle and the
/// fused layers call).
pub fn gemm_rate(n: usize, threads: usize) -> f64 {
    let a = vec![1.0f32; n * n];
    let b = vec![0.5f32; n * n];
    let mut c = vec![0.0f32; n * n];
    let par = if threads > 1 {
        gemm::Parallelism::Rayon(threads)
    } else {
        gemm::Parallelism::None
    };
    let mut once = || {
        // SAFETY: three n x n row-major buffers, c not aliasing a or b.
        unsafe {
            gemm::gemm(
                n,
                n,
                n,
                c.as_mut_ptr(),
                1,
                n as isize,
                false,
                a.as_ptr(),
                1,
                n as isize,
                b.as_ptr(),
                1,
                n as isize,
                1.0,
                1.0,
                false,
                false,
                false,
                par,
            )
        }
    };
    let mut secs = Vec::new();
    once();
    for _ in 0..15 {
        let t = Instant::now();
        once();
        secs.push(t.elapsed().as_secs_f64());
    }
    secs.sort_by(f64::total_cmp);
    2.0 * (n * n * n) as f64 / secs[secs.len() / 2] / 1e9
}
