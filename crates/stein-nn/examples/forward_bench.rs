//! Times small-MLP forward (and forward + backward) passes; run it with
//! `RAYON_NUM_THREADS=1` and without to see candle's per-op thread hand-off.
//!
//! `cargo run --release -p stein-nn --example forward_bench`

use std::time::Instant;

use candle_core::{DType, Device, Tensor};
use rand::SeedableRng;
use stein_nn::{Ensemble, MlpSpec};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dev = Device::Cpu;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let threads = std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "default".into());
    for (n, b) in [(1usize, 1usize), (1, 8), (16, 8), (1, 512), (16, 128)] {
        let ens = Ensemble::new(MlpSpec::new(4, &[64, 64], 2), n, &mut rng, &dev)?;
        let x = Tensor::ones((n, b, 4), DType::F32, &dev)?;
        let reps = (20_000 / (n * b)).clamp(50, 5000);
        for _ in 0..10 {
            ens.forward(&x)?;
        }
        let t0 = Instant::now();
        for _ in 0..reps {
            ens.forward(&x)?;
        }
        let fwd = t0.elapsed().as_secs_f64() / reps as f64 * 1e6;
        let t0 = Instant::now();
        for _ in 0..reps {
            let g = ens.forward(&x)?.sum_all()?.backward()?;
            std::hint::black_box(g);
        }
        let fb = t0.elapsed().as_secs_f64() / reps as f64 * 1e6;
        println!(
            "{{\"threads\":\"{threads}\",\"n\":{n},\"batch\":{b},\"forward_us\":{fwd:.1},\"forward_backward_us\":{fb:.1}}}"
        );
    }
    Ok(())
}
