//! The self form of a radial kernel, tile by tile over the upper triangle.
//!
//! The `n x n` pairs are cut into `TILE x TILE` tiles and only the tiles on and
//! above the diagonal are evaluated: the kernel is symmetric. For a tile `(I, J)`
//! of kernel values `G` the pass accumulates `out[I] += G V[J]` and, off the
//! diagonal, `out[J] += G^T V[I]`, so that `out = K V` for a matrix `V` of rows
//! per particle, while the tile is in cache (no `n x n` matrix is read back).
//! With `V = [X | 1]` that gives the repulsive term
//! `(2 / h) (x_i sum_j w_ij - sum_j w_ij x_j)`, and with `V = [S | X | 1]` SVGD's
//! driving term `K S` as well. A profile whose slope `w = -f'` is not its value
//! (IMQ) multiplies `[S | 1]` by the values and `[X | 1]` by the slopes.
//!
//! With the median heuristic a first sweep stores each tile's squared distances,
//! counts those below a band estimated from a sample of pairs and keeps those
//! inside it; the median's ranks are selected from the kept values (or, when
//! the band missed them, from all stored distances, so the median is exact
//! either way), and the second sweep goes on from the stored distances. With a
//! fixed bandwidth there is one sweep.
//!
//! The sweeps run over a fixed number of chunks of tile rows (the same for any
//! number of threads, so results do not depend on it), each with its own
//! accumulator, summed in order. The per-tile loops are compiled for AVX-512,
//! for AVX2 (both with FMA) and portably, and chosen at run time.

use super::RadialProfile;
use crate::bandwidth::select_ranks;
use crate::error::Result;
use crate::real::Real;
use rayon::prelude::*;

/// Tile edge: a tile of values is 16 KiB in f32, 32 KiB in f64 (L1-resident).
const TILE: usize = 64;
const TILE2: usize = TILE * TILE;

/// At most this many chunks of tile rows.
const CHUNKS: usize = 8;

/// Pairs times dimensions below which the sweeps stay on one thread.
const PARALLEL_WORK: usize = 1 << 16;

/// The instruction sets the per-tile loops are compiled for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Isa {
    Portable,
    #[cfg(target_arch = "x86_64")]
    Avx2,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

impl Isa {
    /// The widest one this CPU runs.
    pub(super) fn detect() -> Isa {
        #[cfg(target_arch = "x86_64")]
        {
            let fma = std::is_x86_feature_detected!("fma");
            let avx2 = std::is_x86_feature_detected!("avx2");
            if fma && avx2 && std::is_x86_feature_detected!("avx512f") {
                return Isa::Avx512;
            }
            if fma && avx2 {
                return Isa::Avx2;
            }
        }
        Isa::Portable
    }

    /// Its name, as [`crate::tiled_kernel_variant`] gives it.
    pub(super) fn name(self) -> &'static str {
        match self {
            Isa::Portable => "portable",
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => "avx2+fma",
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => "avx512f+avx2+fma",
        }
    }

    /// Every instruction set this CPU runs (for tests).
    #[cfg(test)]
    pub(super) fn available() -> Vec<Isa> {
        let mut all = vec![Isa::Portable];
        #[cfg(target_arch = "x86_64")]
        {
            let best = Isa::detect();
            if best != Isa::Portable {
                all.push(Isa::Avx2);
            }
            if best == Isa::Avx512 {
                all.push(Isa::Avx512);
            }
        }
        all
    }
}

/// The kernel sums of one particle set among itself.
pub(super) struct SelfSums<T> {
    /// `n x d`: `sum_j k(x_j, x_i) s_j` (empty without scores).
    pub ks: Vec<T>,
    /// `n x d`: `(2 / h) (x_i sum_j w_ij - sum_j w_ij x_j)`, the repulsive term.
    pub repulsion: Vec<T>,
    /// Mean off-diagonal kernel value.
    pub mean_value: f64,
    pub h: f64,
    /// `n x n` Gram matrix, when asked for.
    pub gram: Option<Vec<T>>,
}

/// Column layout of the padded right-hand side `V` (`np x cp`): scores in
/// `[0, d)` (when given), the particles from `x0`, and columns of ones multiplied by the
/// values (`k_one`) and by the slopes (`w_one`; the same column for RBF).
/// Columns `[0, split)` take the values, `[split, cp)` the slopes.
#[derive(Clone, Copy)]
struct Layout {
    k_one: usize,
    x0: usize,
    w_one: usize,
    split: usize,
    cp: usize,
}

impl Layout {
    /// The accumulator width (8 or 16 elements) for the widest part, and the
    /// layout padded to it.
    fn new(ds: usize, d: usize, slope_is_value: bool) -> (Layout, usize) {
        let round = |c: usize, w: usize| c.div_ceil(w) * w;
        let widest = if slope_is_value {
            ds + d + 1
        } else {
            (ds + 1).max(d + 1)
        };
        // (Wider accumulators spill: 4 x 32 f32 measured ten times slower.)
        let cw = if widest <= 8 { 8 } else { 16 };
        let lay = if slope_is_value {
            Layout {
                k_one: ds + d,
                x0: ds,
                w_one: ds + d,
                split: 0,
                cp: round(ds + d + 1, cw),
            }
        } else {
            let split = round(ds + 1, cw);
            Layout {
                k_one: ds,
                x0: split,
                w_one: split + d,
                split,
                cp: split + round(d + 1, cw),
            }
        };
        (lay, cw)
    }
}

/// Everything one evaluation's tiles share.
struct Ctx<'a, T, P> {
    p: &'a P,
    n: usize,
    d: usize,
    /// Tiles per side, and the padded particle count `nt * TILE`.
    nt: usize,
    np: usize,
    /// Padded particles `np x d` and their transpose `d x np` (zeros beyond `n`).
    xp: Vec<T>,
    xt: Vec<T>,
    /// Padded right-hand side `np x cp` (zero rows beyond `n`).
    v: Vec<T>,
    lay: Layout,
    /// Accumulator width in elements: 8 or 16.
    cw: usize,
    isa: Isa,
}

impl<T: Real, P: RadialProfile> Ctx<'_, T, P> {
    /// Index of the first upper tile of tile row `ti` (tiles in row order).
    fn row_start(&self, ti: usize) -> usize {
        ti * self.nt - ti * ti.saturating_sub(1) / 2
    }

    /// Contiguous ranges of tile rows with about equal numbers of tiles.
    fn chunks(&self) -> Vec<(usize, usize)> {
        let total = self.row_start(self.nt);
        let k = CHUNKS.min(self.nt);
        let mut bounds = vec![0];
        for c in 1..k {
            let want = c * total / k;
            let row = (0..self.nt)
                .find(|&t| self.row_start(t) >= want)
                .unwrap_or(self.nt);
            if row > *bounds.last().unwrap_or(&0) {
                bounds.push(row);
            }
        }
        bounds.push(self.nt);
        bounds.windows(2).map(|w| (w[0], w[1])).collect()
    }

    /// Runs `f` on each chunk with its slice of the packed tiles, in parallel when
    /// the work pays for it; results in chunk order.
    fn over_chunks<R: Send>(
        &self,
        tiles: &mut [T],
        f: impl Fn((usize, usize), &mut [T]) -> R + Sync,
    ) -> Vec<R> {
        let chunks = self.chunks();
        let mut parts = Vec::with_capacity(chunks.len());
        let mut rest = tiles;
        for &(a, b) in &chunks {
            let len = (self.row_start(b) - self.row_start(a)) * TILE2;
            let (head, tail) = rest.split_at_mut(len);
            parts.push(((a, b), head));
            rest = tail;
        }
        if self.n * self.n * self.d >= PARALLEL_WORK {
            parts.into_par_iter().map(|(c, t)| f(c, t)).collect()
        } else {
            parts.into_iter().map(|(c, t)| f(c, t)).collect()
        }
    }

    /// The tiles `(ti, tj)` of a chunk's rows, each with its packed block.
    fn chunk_tiles<'t>(
        &self,
        (a, b): (usize, usize),
        tiles: &'t mut [T],
    ) -> impl Iterator<Item = ((usize, usize), &'t mut [T])> {
        let nt = self.nt;
        (a..b)
            .flat_map(move |ti| (ti..nt).map(move |tj| (ti, tj)))
            .zip(tiles.chunks_exact_mut(TILE2))
    }
}

/// `a * b + c`, fused when the loop is compiled with FMA.
#[inline(always)]
fn madd<T: Real, const FMA: bool>(a: T, b: T, c: T) -> T {
    if FMA {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

/// The particles (not padding) among tile `t`'s `TILE`.
fn real_in_tile(n: usize, t: usize) -> usize {
    TILE.min(n.saturating_sub(t * TILE))
}

/// Squared distances of tile `(ti, tj)` into `block` (`TILE x TILE`), by direct
/// differences (exact symmetry, no cancellation). The rows of padding are
/// zeros: with few particles and many dimensions (SVPG's particles are whole
/// networks) they were most of the work.
#[inline(always)]
fn distance_tile<T: Real, const FMA: bool>(
    xp: &[T],
    xt: &[T],
    (np, d, n): (usize, usize, usize),
    (ti, tj): (usize, usize),
    block: &mut [T],
) {
    let rows = real_in_tile(n, ti);
    for (r, out) in block.chunks_exact_mut(TILE).enumerate() {
        if r >= rows {
            out.fill(T::zero());
            continue;
        }
        let xi = &xp[(ti * TILE + r) * d..][..d];
        let mut acc = [T::zero(); TILE];
        for (a, &xa) in xi.iter().enumerate() {
            let col: &[T; TILE] = xt[a * np + tj * TILE..][..TILE].try_into().unwrap();
            for l in 0..TILE {
                let t = xa - col[l];
                acc[l] = madd::<T, FMA>(t, t, acc[l]);
            }
        }
        out.copy_from_slice(&acc);
    }
}

/// `out (TILE x cp) += A v` over columns `[c0, c1)` of `v` (`TILE x cp`), with
/// `A = g` or (with `TRANS`) `g^T`, in accumulators of 4 rows by `CW` columns.
/// Only the first `rows` rows of `out` (rounded up to 4) are computed, and only
/// the first `ks` rows of `v` enter: the rest are padding, whose outputs are
/// dropped and whose rows of `v` are zero (so leaving them out changes no sum).
#[inline(always)]
fn accumulate<T: Real, const CW: usize, const TRANS: bool, const FMA: bool>(
    g: &[T],
    v: &[T],
    (cp, c0, c1): (usize, usize, usize),
    (rows, ks): (usize, usize),
    out: &mut [T],
) {
    let g: &[T; TILE2] = g.try_into().unwrap();
    for r0 in (0..rows.div_ceil(4) * 4).step_by(4) {
        let mut c = c0;
        while c < c1 {
            let mut acc = [[T::zero(); CW]; 4];
            for k in 0..ks {
                let b: &[T; CW] = v[k * cp + c..][..CW].try_into().unwrap();
                for (q, acc) in acc.iter_mut().enumerate() {
                    let gv = if TRANS {
                        g[k * TILE + r0 + q]
                    } else {
                        g[(r0 + q) * TILE + k]
                    };
                    for l in 0..CW {
                        acc[l] = madd::<T, FMA>(gv, b[l], acc[l]);
                    }
                }
            }
            for (q, acc) in acc.iter().enumerate() {
                let o: &mut [T; CW] = (&mut out[(r0 + q) * cp + c..][..CW]).try_into().unwrap();
                for l in 0..CW {
                    o[l] += acc[l];
                }
            }
            c += CW;
        }
    }
}

/// One tile of the second sweep.
struct ValueJob<'b, T> {
    tile: (usize, usize),
    /// The distances are already in `block` (first sweep).
    stored: bool,
    inv_h: T,
    /// `TILE x TILE`: distances in, kernel values out.
    block: &'b mut [T],
    /// `TILE x TILE` slopes (empty when the slope is the value).
    slope: &'b mut [T],
    /// The chunk's accumulator, rows from particle `row0` on.
    out: &'b mut [T],
    row0: usize,
}

/// Distances (unless stored), kernel values (and slopes) in place, and both
/// products into the chunk's accumulator.
#[inline(always)]
fn value_tile<T: Real, P: RadialProfile, const CW: usize, const FMA: bool>(
    cx: &Ctx<'_, T, P>,
    job: ValueJob<'_, T>,
) {
    let (ti, tj) = job.tile;
    if !job.stored {
        distance_tile::<T, FMA>(&cx.xp, &cx.xt, (cx.np, cx.d, cx.n), job.tile, job.block);
    }
    let inv_h = job.inv_h;
    job.block.iter_mut().for_each(|u| *u *= inv_h);
    cx.p.fill_row(job.block, job.slope);
    let cp = cx.lay.cp;
    let rows = |t: usize| t * TILE * cp..(t + 1) * TILE * cp;
    let (vi, vj) = (&cx.v[rows(ti)], &cx.v[rows(tj)]);
    let out_rows = |t: usize| (t * TILE - job.row0) * cp..((t + 1) * TILE - job.row0) * cp;
    let split = if P::SLOPE_IS_VALUE { cp } else { cx.lay.split };
    let parts: [(&[T], usize, usize); 2] = [(&*job.block, 0, split), (&*job.slope, split, cp)];
    let (real_i, real_j) = (real_in_tile(cx.n, ti), real_in_tile(cx.n, tj));
    for (g, c0, c1) in parts {
        if c0 < c1 {
            let out_i = &mut job.out[out_rows(ti)];
            accumulate::<T, CW, false, FMA>(g, vj, (cp, c0, c1), (real_i, real_j), out_i);
            if tj > ti {
                let out_j = &mut job.out[out_rows(tj)];
                accumulate::<T, CW, true, FMA>(g, vi, (cp, c0, c1), (real_j, real_i), out_j);
            }
        }
    }
}

/// [`value_tile`] for the context's instruction set and accumulator width.
fn value_tile_dispatch<T: Real, P: RadialProfile>(cx: &Ctx<'_, T, P>, job: ValueJob<'_, T>) {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx512f,avx2,fma")]
        fn avx512<T: Real, P: RadialProfile, const CW: usize>(
            cx: &Ctx<'_, T, P>,
            job: ValueJob<'_, T>,
        ) {
            value_tile::<T, P, CW, true>(cx, job)
        }
        #[target_feature(enable = "avx2,fma")]
        fn avx2<T: Real, P: RadialProfile, const CW: usize>(
            cx: &Ctx<'_, T, P>,
            job: ValueJob<'_, T>,
        ) {
            value_tile::<T, P, CW, true>(cx, job)
        }
        // SAFETY (every arm): `Isa::detect` found these features on this CPU.
        match (cx.isa, cx.cw) {
            (Isa::Avx512, 8) => return unsafe { avx512::<T, P, 8>(cx, job) },
            (Isa::Avx512, _) => return unsafe { avx512::<T, P, 16>(cx, job) },
            (Isa::Avx2, 8) => return unsafe { avx2::<T, P, 8>(cx, job) },
            (Isa::Avx2, _) => return unsafe { avx2::<T, P, 16>(cx, job) },
            (Isa::Portable, _) => {}
        }
    }
    match cx.cw {
        8 => value_tile::<T, P, 8, false>(cx, job),
        _ => value_tile::<T, P, 16, false>(cx, job),
    }
}

/// The real (not padding) part of tile `(ti, tj)` in the strict upper triangle:
/// rows `r < rows`, each from column `r + 1` (diagonal tiles) or 0 to `cols`.
fn upper_part(n: usize, (ti, tj): (usize, usize)) -> impl Iterator<Item = std::ops::Range<usize>> {
    let rows = TILE.min(n.saturating_sub(ti * TILE));
    let cols = TILE.min(n.saturating_sub(tj * TILE));
    (0..rows).map(move |r| {
        let first = if ti == tj { (r + 1).min(cols) } else { 0 };
        r * TILE + first..r * TILE + cols
    })
}

/// The particles and sizes the first sweep's tiles read: `(xp, xt, np, d, n)`.
type Shared<'a, T> = (&'a [T], &'a [T], usize, usize, usize);

/// One tile of the first sweep: squared distances into `block`; over the strict
/// upper triangle, counts those below `lo` into `below` and keeps those in
/// `[lo, hi)` in `band`.
#[inline(always)]
fn distance_band_tile<T: Real, const FMA: bool>(
    (xp, xt, np, d, n): Shared<'_, T>,
    tile: (usize, usize),
    block: &mut [T],
    (lo, hi): (T, T),
    (below, band): (&mut usize, &mut Vec<T>),
) {
    distance_tile::<T, FMA>(xp, xt, (np, d, n), tile, block);
    for range in upper_part(n, tile) {
        let row = &block[range];
        *below += row.iter().filter(|&&v| v < lo).count();
        // Branch-free compaction: every value is written, the length only moves
        // past those inside the band.
        let mut len = band.len();
        band.resize(len + row.len(), T::zero());
        for &v in row {
            band[len] = v;
            len += (v >= lo && v < hi) as usize;
        }
        band.truncate(len);
    }
}

/// [`distance_band_tile`] for the chosen instruction set.
fn distance_band_dispatch<T: Real>(
    isa: Isa,
    shared: Shared<'_, T>,
    tile: (usize, usize),
    block: &mut [T],
    band: (T, T),
    out: (&mut usize, &mut Vec<T>),
) {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx512f,avx2,fma")]
        fn avx512<T: Real>(
            shared: Shared<'_, T>,
            tile: (usize, usize),
            block: &mut [T],
            band: (T, T),
            out: (&mut usize, &mut Vec<T>),
        ) {
            distance_band_tile::<T, true>(shared, tile, block, band, out)
        }
        #[target_feature(enable = "avx2,fma")]
        fn avx2<T: Real>(
            shared: Shared<'_, T>,
            tile: (usize, usize),
            block: &mut [T],
            band: (T, T),
            out: (&mut usize, &mut Vec<T>),
        ) {
            distance_band_tile::<T, true>(shared, tile, block, band, out)
        }
        match isa {
            // SAFETY: `Isa::detect` found these features on this CPU.
            Isa::Avx512 => return unsafe { avx512(shared, tile, block, band, out) },
            // SAFETY: as above.
            Isa::Avx2 => return unsafe { avx2(shared, tile, block, band, out) },
            Isa::Portable => {}
        }
    }
    distance_band_tile::<T, false>(shared, tile, block, band, out)
}

/// A band `[lo, hi)` of squared distances that should hold the upper-triangle
/// ranks `ranks` (of `total`): quantiles of a sample of pairs, widened by four
/// standard errors of a sample quantile.
///
/// The pairs are drawn uniformly and independently from all `n (n - 1) / 2`
/// pairs (a fixed splitmix64 stream, so the same input takes the same path).
/// All pairs among a subset of points would not do: such a sample is a
/// U-statistic whose quantiles vary several times more than independent draws'
/// (each point enters `g - 1` pairs), so the band missed the median on most
/// inputs at `n = 1000` and the exact fallback ran every time.
fn sample_band<T: Real, P: RadialProfile>(
    cx: &Ctx<'_, T, P>,
    ranks: &[usize],
    total: usize,
) -> (T, T) {
    const PAIRS: usize = 8192;
    // With few pairs a sample costs about as much as keeping them all: the band
    // is then every distance and the ranks are selected among all of them.
    if total <= 8 * PAIRS {
        return (T::zero(), T::from_f64(f64::INFINITY));
    }
    let (n, d) = (cx.n, cx.d);
    let row = |a: usize| &cx.xp[a * d..(a + 1) * d];
    let mut state = 0x9E37_79B9_7F4A_7C15u64 ^ n as u64;
    let mut next = || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    };
    // Unbiased enough for n << 2^32: the high bits of a 64-bit draw times n.
    let mut index = || (((next() >> 32) * n as u64) >> 32) as usize;
    let mut sample = Vec::with_capacity(PAIRS);
    while sample.len() < PAIRS {
        let (a, b) = (index(), index());
        if a == b {
            continue;
        }
        let r2 = row(a)
            .iter()
            .zip(row(b))
            .fold(T::zero(), |acc, (&p, &q)| acc + (p - q) * (p - q));
        sample.push(r2);
    }
    let (m, kmin, kmax) = (sample.len(), ranks.iter().min(), ranks.iter().max());
    let (Some(&kmin), Some(&kmax)) = (kmin, kmax) else {
        return (T::zero(), T::zero());
    };
    let margin = 2 * (m as f64).sqrt() as usize + 2;
    let position = |k: usize| (k as f64 / total as f64 * m as f64) as usize;
    let (plo, phi) = (
        position(kmin).saturating_sub(margin),
        position(kmax) + margin,
    );
    let lo = match plo {
        0 => T::zero(),
        p => {
            *sample
                .select_nth_unstable_by(p, |a, b| {
                    a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal)
                })
                .1
        }
    };
    let hi = if phi >= m {
        T::from_f64(f64::INFINITY)
    } else {
        *sample
            .select_nth_unstable_by(phi, |a, b| {
                a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal)
            })
            .1
    };
    (lo, hi)
}

/// The values at `ranks` among the `n (n - 1) / 2` upper-triangle squared
/// distances, storing every tile's distances in `tiles` on the way. One sweep
/// counts the distances below a sampled band and keeps those inside it; when a
/// rank falls outside the band, the ranks are selected from the stored tiles
/// (`bandwidth::select_ranks`). Exact either way.
fn upper_ranks_stored<T: Real, P: RadialProfile>(
    cx: &Ctx<'_, T, P>,
    tiles: &mut [T],
    ranks: &[usize],
) -> Vec<f64> {
    let n = cx.n;
    let band = sample_band(cx, ranks, n * (n - 1) / 2);
    let parts = cx.over_chunks(tiles, |chunk, part| {
        let (mut below, mut vals) = (0usize, Vec::new());
        for (tile, block) in cx.chunk_tiles(chunk, part) {
            let shared = (&cx.xp[..], &cx.xt[..], cx.np, cx.d, n);
            distance_band_dispatch(cx.isa, shared, tile, block, band, (&mut below, &mut vals));
        }
        (below, vals)
    });
    let below: usize = parts.iter().map(|(b, _)| b).sum();
    let inside: usize = parts.iter().map(|(_, v)| v.len()).sum();
    if ranks.iter().all(|&k| k >= below && k < below + inside) {
        let mut vals: Vec<f64> = parts
            .iter()
            .flat_map(|(_, v)| v.iter().map(|x| x.to_f64()))
            .collect();
        return ranks
            .iter()
            .map(|&k| *vals.select_nth_unstable_by(k - below, f64::total_cmp).1)
            .collect();
    }
    let tiles = &*tiles;
    let upper = || {
        (0..cx.nt)
            .flat_map(move |ti| (ti..cx.nt).map(move |tj| (ti, tj)))
            .enumerate()
            .flat_map(move |(idx, tile)| {
                let block = &tiles[idx * TILE2..(idx + 1) * TILE2];
                upper_part(n, tile).flat_map(move |range| block[range].iter().copied())
            })
    };
    select_ranks(upper, ranks)
}

/// Kernel sums of particles `x` (`n x d`) among themselves: the repulsive term,
/// `K S` when `scores` (`n x d`) are given, the mean kernel value, the bandwidth
/// and (with `want_gram`) the Gram matrix.
pub(super) fn self_sums<T: Real, P: RadialProfile>(
    p: &P,
    x: &[T],
    d: usize,
    scores: Option<&[T]>,
    want_gram: bool,
) -> Result<SelfSums<T>> {
    self_sums_with(p, x, d, scores, want_gram, Isa::detect())
}

pub(super) fn self_sums_with<T: Real, P: RadialProfile>(
    p: &P,
    x: &[T],
    d: usize,
    scores: Option<&[T]>,
    want_gram: bool,
    isa: Isa,
) -> Result<SelfSums<T>> {
    if x.len() / d <= TILE {
        one_tile_sums(p, x, d, scores, want_gram, isa)
    } else {
        tiled_sums(p, x, d, scores, want_gram, isa)
    }
}

/// [`self_sums_with`] tile by tile (any `n`; used for `n > TILE`).
fn tiled_sums<T: Real, P: RadialProfile>(
    p: &P,
    x: &[T],
    d: usize,
    scores: Option<&[T]>,
    want_gram: bool,
    isa: Isa,
) -> Result<SelfSums<T>> {
    let n = x.len() / d;
    let nt = n.div_ceil(TILE).max(1);
    let np = nt * TILE;
    let ds = if scores.is_some() { d } else { 0 };
    let (lay, cw) = Layout::new(ds, d, P::SLOPE_IS_VALUE);
    let mut xp = x.to_vec();
    xp.resize(np * d, T::zero());
    let mut xt = vec![T::zero(); d * np];
    let mut v = vec![T::zero(); np * lay.cp];
    for (i, xi) in x.chunks_exact(d).enumerate() {
        let vi = &mut v[i * lay.cp..(i + 1) * lay.cp];
        for (a, &xa) in xi.iter().enumerate() {
            xt[a * np + i] = xa;
            vi[lay.x0 + a] = xa;
        }
        if let Some(s) = scores {
            vi[..ds].copy_from_slice(&s[i * d..(i + 1) * d]);
        }
        vi[lay.k_one] = T::one();
        vi[lay.w_one] = T::one();
    }
    let cx = Ctx {
        p,
        n,
        d,
        nt,
        np,
        xp,
        xt,
        v,
        lay,
        cw,
        isa,
    };
    // Every tile is written before it is read; the buffer is reused per thread.
    let mut tiles = T::take_scratch();
    tiles.resize(cx.row_start(nt) * TILE2, T::zero());
    let bw = p.bandwidth();
    // Whether the first sweep (the median's) stored the distances.
    let mut stored = false;
    let h = bw.with_upper_ranks(n, |ranks| {
        stored = true;
        upper_ranks_stored(&cx, &mut tiles, ranks)
    })?;
    let inv_h = T::from_f64(1.0 / h);
    let cp = lay.cp;
    let outs = cx.over_chunks(&mut tiles, |(a, b), part| {
        let row0 = a * TILE;
        let mut out = vec![T::zero(); (np - row0) * cp];
        let mut slope = if P::SLOPE_IS_VALUE {
            Vec::new()
        } else {
            vec![T::zero(); TILE2]
        };
        for (tile, block) in cx.chunk_tiles((a, b), part) {
            let job = ValueJob {
                tile,
                stored,
                inv_h,
                block,
                slope: &mut slope,
                out: &mut out,
                row0,
            };
            value_tile_dispatch(&cx, job);
        }
        (row0, out)
    });
    let mut out = vec![T::zero(); np * cp];
    for (row0, part) in &outs {
        out[row0 * cp..]
            .iter_mut()
            .zip(part)
            .for_each(|(a, &b)| *a += b);
    }
    let (ks, repulsion, mean_value) = read_off(p, x, d, ds, lay, &out, h);
    let gram = want_gram.then(|| {
        let mut gram = vec![T::zero(); n * n];
        let fill = |(i, row): (usize, &mut [T])| {
            let (ti, r) = (i / TILE, i % TILE);
            for tj in 0..nt {
                let (lo, hi) = (tj * TILE, ((tj + 1) * TILE).min(n));
                let dst = &mut row[lo..hi];
                if tj >= ti {
                    let blk = &tiles[(cx.row_start(ti) + tj - ti) * TILE2..][..TILE2];
                    dst.copy_from_slice(&blk[r * TILE..r * TILE + hi - lo]);
                } else {
                    let blk = &tiles[(cx.row_start(tj) + ti - tj) * TILE2..][..TILE2];
                    for (k, g) in dst.iter_mut().enumerate() {
                        *g = blk[k * TILE + r];
                    }
                }
            }
        };
        if n * n >= PARALLEL_WORK {
            gram.par_chunks_mut(n).enumerate().for_each(fill);
        } else {
            gram.chunks_mut(n).enumerate().for_each(fill);
        }
        gram
    });
    T::put_scratch(tiles);
    Ok(SelfSums {
        ks,
        repulsion,
        mean_value,
        h,
        gram,
    })
}

/// `K [S | 1 | X | 1]` (or `K [S | X | 1]`), rows of `cp` per particle in
/// `out`, read off into `(K S, the repulsive term, the mean off-diagonal
/// kernel value)`.
fn read_off<T: Real, P: RadialProfile>(
    p: &P,
    x: &[T],
    d: usize,
    ds: usize,
    lay: Layout,
    out: &[T],
    h: f64,
) -> (Vec<T>, Vec<T>, f64) {
    let n = x.len() / d;
    let cp = lay.cp;
    let two_over_h = T::from_f64(2.0 / h);
    let mut ks = Vec::with_capacity(n * ds);
    let mut repulsion = Vec::with_capacity(n * d);
    let mut total = 0.0f64;
    for (i, xi) in x.chunks_exact(d).enumerate() {
        let o = &out[i * cp..(i + 1) * cp];
        ks.extend_from_slice(&o[..ds]);
        let wsum = o[lay.w_one];
        for (a, &xa) in xi.iter().enumerate() {
            repulsion.push(two_over_h * (xa * wsum - o[lay.x0 + a]));
        }
        total += o[lay.k_one].to_f64();
    }
    let f0 = p.value_and_slope(T::zero()).0.to_f64();
    let mean_value = if n > 1 {
        (total - n as f64 * f0) / (n * (n - 1)) as f64
    } else {
        total / n as f64
    };
    (ks, repulsion, mean_value)
}

/// [`self_sums_with`] when every particle fits in one tile (`n <= TILE`):
/// the tiled pass's own arithmetic, each distance summed over the dimensions
/// in turn and each output over the particles in turn (fused when the
/// instruction set has FMA), so the results are the same to the bit, without
/// the tiled pass's copies of the particles padded to a whole tile and
/// transposed. With a few particles of many dimensions (SVPG's particles are
/// whole networks: 3 of 122,000 parameters in SVPG over DDPG) those copies
/// and the padding's arithmetic cost a hundred times the sums.
fn one_tile_sums<T: Real, P: RadialProfile>(
    p: &P,
    x: &[T],
    d: usize,
    scores: Option<&[T]>,
    want_gram: bool,
    isa: Isa,
) -> Result<SelfSums<T>> {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx512f,avx2,fma")]
        fn avx512<T: Real, P: RadialProfile>(
            p: &P,
            x: &[T],
            d: usize,
            scores: Option<&[T]>,
            want_gram: bool,
        ) -> Result<SelfSums<T>> {
            one_tile_body::<T, P, true>(p, x, d, scores, want_gram)
        }
        #[target_feature(enable = "avx2,fma")]
        fn avx2<T: Real, P: RadialProfile>(
            p: &P,
            x: &[T],
            d: usize,
            scores: Option<&[T]>,
            want_gram: bool,
        ) -> Result<SelfSums<T>> {
            one_tile_body::<T, P, true>(p, x, d, scores, want_gram)
        }
        match isa {
            // SAFETY: `Isa::detect` found these features on this CPU.
            Isa::Avx512 => return unsafe { avx512(p, x, d, scores, want_gram) },
            // SAFETY: as above.
            Isa::Avx2 => return unsafe { avx2(p, x, d, scores, want_gram) },
            Isa::Portable => {}
        }
    }
    one_tile_body::<T, P, false>(p, x, d, scores, want_gram)
}

#[inline(always)]
fn one_tile_body<T: Real, P: RadialProfile, const FMA: bool>(
    p: &P,
    x: &[T],
    d: usize,
    scores: Option<&[T]>,
    want_gram: bool,
) -> Result<SelfSums<T>> {
    let n = x.len() / d;
    let ds = if scores.is_some() { d } else { 0 };
    let (lay, _) = Layout::new(ds, d, P::SLOPE_IS_VALUE);
    let cp = lay.cp;
    let row = |i: usize| &x[i * d..(i + 1) * d];
    // The tile of squared distances, as `distance_tile` fills it (rows and
    // columns of padding are zeros here; nothing reads them).
    let mut block = vec![T::zero(); TILE2];
    for i in 0..n {
        for j in 0..n {
            let mut acc = T::zero();
            for (&xa, &xb) in row(i).iter().zip(row(j)) {
                let t = xa - xb;
                acc = madd::<T, FMA>(t, t, acc);
            }
            block[i * TILE + j] = acc;
        }
    }
    let h = p.bandwidth().with_upper_ranks(n, |ranks| {
        let mut upper: Vec<f64> = (0..n)
            .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
            .map(|(i, j)| block[i * TILE + j].to_f64())
            .collect();
        ranks
            .iter()
            .map(|&k| *upper.select_nth_unstable_by(k, f64::total_cmp).1)
            .collect()
    })?;
    let inv_h = T::from_f64(1.0 / h);
    block.iter_mut().for_each(|u| *u *= inv_h);
    let mut slope = if P::SLOPE_IS_VALUE {
        Vec::new()
    } else {
        vec![T::zero(); TILE2]
    };
    p.fill_row(&mut block, &mut slope);
    // Each particle's row of V = [S | X | 1] (or its split layout).
    let mut v = vec![T::zero(); n * cp];
    for (i, xi) in x.chunks_exact(d).enumerate() {
        let vi = &mut v[i * cp..(i + 1) * cp];
        vi[lay.x0..lay.x0 + d].copy_from_slice(xi);
        if let Some(s) = scores {
            vi[..ds].copy_from_slice(&s[i * d..(i + 1) * d]);
        }
        vi[lay.k_one] = T::one();
        vi[lay.w_one] = T::one();
    }
    // out = G V over columns [0, split) and W V over [split, cp), summed over
    // the particles in turn as `accumulate` does.
    let split = if P::SLOPE_IS_VALUE { cp } else { lay.split };
    let mut out = vec![T::zero(); n * cp];
    for i in 0..n {
        let oi = &mut out[i * cp..(i + 1) * cp];
        for k in 0..n {
            let vk = &v[k * cp..(k + 1) * cp];
            let g = block[i * TILE + k];
            for (o, &b) in oi[..split].iter_mut().zip(&vk[..split]) {
                *o = madd::<T, FMA>(g, b, *o);
            }
            if split < cp {
                let w = slope[i * TILE + k];
                for (o, &b) in oi[split..].iter_mut().zip(&vk[split..]) {
                    *o = madd::<T, FMA>(w, b, *o);
                }
            }
        }
        // The tiled pass adds each accumulator into a zeroed chunk row, and
        // that into the zeroed total.
        oi.iter_mut()
            .for_each(|o| *o = T::zero() + (T::zero() + *o));
    }
    let (ks, repulsion, mean_value) = read_off(p, x, d, ds, lay, &out, h);
    let gram = want_gram.then(|| {
        (0..n)
            .flat_map(|i| (0..n).map(move |j| (i, j)))
            .map(|(i, j)| block[i * TILE + j])
            .collect()
    });
    Ok(SelfSums {
        ks,
        repulsion,
        mean_value,
        h,
        gram,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::{Imq, Rbf};

    fn points(n: usize, d: usize, seed: u64) -> Vec<f64> {
        let mut s = seed;
        (0..n * d)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (s >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0
            })
            .collect()
    }

    /// Every instruction set's sums against the formulas evaluated pair by pair
    /// (the bandwidth from sorting all `n^2` distances), over sizes that leave
    /// partial tiles and layouts of every accumulator width.
    fn check<P: RadialProfile>(p: &P, n: usize, d: usize) {
        let x = points(n, d, (n * 31 + d) as u64);
        let s = points(n, d, (n * 17 + d + 5) as u64);
        let mut sq = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                let (xi, xj) = (&x[i * d..(i + 1) * d], &x[j * d..(j + 1) * d]);
                sq[i * n + j] = xi.iter().zip(xj).map(|(a, b)| (a - b) * (a - b)).sum();
            }
        }
        let h = match p.bandwidth() {
            crate::Bandwidth::Fixed(h) => *h,
            crate::Bandwidth::Median(m) => {
                let mut all = sq.clone();
                all.sort_by(f64::total_cmp);
                let med = 0.5 * (all[n * n / 2 - 1] + all[n * n / 2]);
                m.scale * med / ((n + 1) as f64).ln()
            }
        };
        for isa in Isa::available() {
            for scores in [None, Some(&s[..])] {
                let got = self_sums_with(p, &x, d, scores, true, isa).unwrap();
                assert!((got.h - h).abs() <= 1e-12 * h, "{isa:?} h {} vs {h}", got.h);
                let gram = got.gram.unwrap();
                let mut mean = 0.0;
                for i in 0..n {
                    let xi = &x[i * d..(i + 1) * d];
                    let (mut ks, mut rep) = (vec![0.0; d], vec![0.0; d]);
                    for j in 0..n {
                        let xj = &x[j * d..(j + 1) * d];
                        let (k, w) = p.value_and_slope(sq[i * n + j] / h);
                        let g = gram[i * n + j];
                        assert!((g - k).abs() <= 1e-14, "{isa:?} gram[{i}][{j}] {g} vs {k}");
                        if i != j {
                            mean += k / (n * (n - 1)) as f64;
                        }
                        for a in 0..d {
                            ks[a] += k * s[j * d + a];
                            rep[a] += 2.0 / h * w * (xi[a] - xj[a]);
                        }
                    }
                    for a in 0..d {
                        let r = got.repulsion[i * d + a];
                        assert!(
                            (r - rep[a]).abs() <= 1e-12 * (1.0 + rep[a].abs()),
                            "{isa:?}"
                        );
                        if scores.is_some() {
                            let v = got.ks[i * d + a];
                            assert!((v - ks[a]).abs() <= 1e-12 * (1.0 + ks[a].abs()), "{isa:?}");
                        }
                    }
                }
                if n > 1 {
                    assert!((got.mean_value - mean).abs() <= 1e-12, "{isa:?}");
                }
            }
        }
    }

    #[test]
    fn every_instruction_set_matches_the_pairwise_formulas() {
        use crate::Bandwidth;
        let imq = Imq::new(1.3, -0.6, Bandwidth::median()).unwrap();
        let fixed = Imq::new(0.8, -0.5, Bandwidth::Fixed(1.7)).unwrap();
        for (n, d) in [
            (1, 1),
            (2, 3),
            (3, 1000),
            (70, 1),
            (150, 3),
            (65, 12),
            (40, 40),
        ] {
            if n >= 2 {
                check(&Rbf::default(), n, d);
                check(&imq, n, d);
            }
            check(&Rbf::new(Bandwidth::Fixed(2.5)).unwrap(), n, d);
            check(&fixed, n, d);
        }
    }

    /// The one-tile path gives the tiled pass's results to the bit, so that
    /// runs stored before it existed reproduce.
    #[test]
    fn one_tile_path_equals_the_tiled_pass_bit_for_bit() {
        use crate::Bandwidth;
        let imq = Imq::new(1.3, -0.6, Bandwidth::median()).unwrap();
        for (n, d) in [(2, 3), (3, 1000), (16, 40), (64, 7), (33, 130)] {
            for f32_path in [false, true] {
                let x = points(n, d, (n * 7 + d) as u64);
                let s = points(n, d, (n * 3 + d + 1) as u64);
                for isa in Isa::available() {
                    for scores in [None, Some(&s[..])] {
                        let same = |a: &SelfSums<f64>, b: &SelfSums<f64>| {
                            let bits =
                                |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                            assert_eq!(a.h.to_bits(), b.h.to_bits(), "{n} {d} {isa:?}");
                            assert_eq!(bits(&a.repulsion), bits(&b.repulsion), "{n} {d} {isa:?}");
                            assert_eq!(bits(&a.ks), bits(&b.ks), "{n} {d} {isa:?}");
                            assert_eq!(a.mean_value.to_bits(), b.mean_value.to_bits());
                            assert_eq!(a.gram.as_deref().map(bits), b.gram.as_deref().map(bits));
                        };
                        if f32_path {
                            let (x32, s32): (Vec<f32>, Vec<f32>) = (
                                x.iter().map(|v| *v as f32).collect(),
                                s.iter().map(|v| *v as f32).collect(),
                            );
                            let sc = scores.map(|_| &s32[..]);
                            let a = one_tile_sums(&Rbf::default(), &x32, d, sc, true, isa).unwrap();
                            let b = tiled_sums(&Rbf::default(), &x32, d, sc, true, isa).unwrap();
                            let up = |v: &SelfSums<f32>| SelfSums {
                                ks: v.ks.iter().map(|x| *x as f64).collect(),
                                repulsion: v.repulsion.iter().map(|x| *x as f64).collect(),
                                mean_value: v.mean_value,
                                h: v.h,
                                gram: v
                                    .gram
                                    .as_ref()
                                    .map(|g| g.iter().map(|x| *x as f64).collect()),
                            };
                            same(&up(&a), &up(&b));
                        } else {
                            let a =
                                one_tile_sums(&Rbf::default(), &x, d, scores, true, isa).unwrap();
                            let b = tiled_sums(&Rbf::default(), &x, d, scores, true, isa).unwrap();
                            same(&a, &b);
                            let a = one_tile_sums(&imq, &x, d, scores, true, isa).unwrap();
                            let b = tiled_sums(&imq, &x, d, scores, true, isa).unwrap();
                            same(&a, &b);
                        }
                    }
                }
            }
        }
    }

    /// The median stays exact when the sampled band cannot hold it. Two
    /// clusters of 200 identical points each make 49.9% of the pairs 0 and the
    /// rest 2.25, so the band estimated from a sample is `[0, 2.25)`, which
    /// misses the median (2.25) and the ranks are selected from every stored
    /// distance instead; with distinct points the band is used. (With fewer
    /// than about 360 points there is no sample: every distance is kept, and
    /// `check` above covers that.)
    #[test]
    fn median_is_exact_with_and_without_the_sampled_band() {
        let (n, d) = (400, 2);
        let distinct = points(n, d, 11);
        let clusters: Vec<f64> = (0..n)
            .flat_map(|i| [if i < n / 2 { 0.5 } else { -1.0 }, 0.5])
            .collect();
        let kernel = Rbf::new(crate::Bandwidth::Median(crate::MedianHeuristic {
            pairs: crate::MedianPairs::OffDiagonal,
            ..Default::default()
        }))
        .unwrap();
        for x in [distinct, clusters] {
            let mut upper = Vec::new();
            for i in 0..n {
                for j in i + 1..n {
                    let r2: f64 = (0..d).map(|a| (x[i * d + a] - x[j * d + a]).powi(2)).sum();
                    upper.push(r2);
                }
            }
            upper.sort_by(f64::total_cmp);
            // The off-diagonal entries hold each pair twice, so their median is
            // the middle of the upper triangle's.
            let m = upper.len();
            let med = 0.5 * (upper[m / 2 - 1] + upper[m / 2]);
            let want = med / ((n + 1) as f64).ln();
            let got = self_sums(&kernel, &x, d, None, false).unwrap();
            assert!((got.h - want).abs() <= 1e-12 * want, "{} vs {want}", got.h);
        }
    }
}
