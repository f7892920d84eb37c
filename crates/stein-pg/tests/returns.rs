//! Returns and GAE against a direct evaluation on hand-made episodes.
use stein_pg::{discounted_returns, gae};

type R = std::result::Result<(), Box<dyn std::error::Error>>;

#[allow(clippy::too_many_arguments)]
/// Direct: for each step, walk forward through its episode summing discounted
/// rewards (and TD residuals for GAE) until the episode ends or the rollout does.
fn direct(
    r: &[f32],
    v: &[f32],
    nv: &[f32],
    term: &[bool],
    trunc: &[bool],
    n: usize,
    gamma: f64,
    lambda: f64,
) -> (Vec<f64>, Vec<f64>) {
    let t_max = r.len() / n;
    let (mut g, mut a) = (vec![0.0; r.len()], vec![0.0; r.len()]);
    for c in 0..n {
        for t in 0..t_max {
            let (mut ret, mut adv, mut disc, mut dl) = (0.0, 0.0, 1.0, 1.0);
            for k in t..t_max {
                let i = k * n + c;
                ret += disc * r[i] as f64;
                let boot = if term[i] { 0.0 } else { nv[i] as f64 };
                let delta = r[i] as f64 + gamma * boot - v[i] as f64;
                adv += dl * delta;
                if term[i] {
                    break;
                }
                if trunc[i] || k + 1 == t_max {
                    ret += disc * gamma * nv[i] as f64;
                    break;
                }
                disc *= gamma;
                dl *= gamma * lambda;
            }
            g[t * n + c] = ret;
            a[t * n + c] = adv;
        }
    }
    (g, a)
}

#[test]
fn returns_and_gae_equal_direct_evaluation() -> R {
    // Two copies, 7 steps. Copy 0: terminates at t=2, truncated at t=5, then runs
    // on past the rollout's end. Copy 1: truncated at t=1, terminates at t=6.
    let n = 2;
    let r = [
        1.0, 0.5, 2.0, -1.0, 3.0, 0.0, 0.2, 1.0, 1.5, 2.5, 0.7, 0.1, 1.0, 4.0f32,
    ];
    let term = [
        false, false, false, false, true, false, false, false, false, false, false, false, false,
        true,
    ];
    let trunc = [
        false, false, false, true, false, false, false, false, false, false, true, false, false,
        false,
    ];
    let v = [
        0.3, 0.1, 0.7, 0.2, 0.9, 0.4, 0.5, 0.8, 0.6, 0.3, 0.2, 0.9, 1.1, 0.4f32,
    ];
    // next_values: v[t+1] inside an episode; V(final_obs) at truncations (here 5.0
    // and 7.0, values no next-episode state has); anything at terminations; the
    // bootstrap 0.35 after the last step of copy 0.
    let mut nv = [0.0f32; 14];
    for t in 0..7 {
        for c in 0..n {
            let i = t * n + c;
            nv[i] = if t + 1 < 7 { v[i + n] } else { 0.35 };
        }
    }
    nv[3] = 7.0; // copy 1 truncated at t=1
    nv[10] = 5.0; // copy 0 truncated at t=5
    nv[4] = 99.0; // copy 0 terminated at t=2: must be ignored
    nv[13] = -99.0; // copy 1 terminated at t=6: must be ignored
    for (gamma, lambda) in [(0.99, 0.95), (0.9, 1.0), (0.5, 0.0)] {
        let (g_want, a_want) = direct(&r, &v, &nv, &term, &trunc, n, gamma, lambda);
        let g = discounted_returns(&r, &nv, &term, &trunc, n, gamma)?;
        let (a, ret) = gae(&r, &v, &nv, &term, &trunc, n, gamma, lambda)?;
        for i in 0..r.len() {
            assert!(
                (g[i] as f64 - g_want[i]).abs() < 1e-5,
                "return {i}: {} vs {}",
                g[i],
                g_want[i]
            );
            assert!(
                (a[i] as f64 - a_want[i]).abs() < 1e-5,
                "gae {i}: {} vs {}",
                a[i],
                a_want[i]
            );
            assert!((ret[i] - (a[i] + v[i])).abs() < 1e-6);
            if lambda == 1.0 {
                // lambda = 1: value targets are the bootstrapped discounted returns.
                assert!((ret[i] - g[i]).abs() < 1e-4);
            }
        }
    }
    // A few values by hand (gamma 0.5): copy 0 at t=2 terminates: G = r = 3.0.
    let g = discounted_returns(&r, &nv, &term, &trunc, n, 0.5)?;
    assert_eq!(g[4], 3.0);
    // Copy 1 at t=1 truncates: G = -1.0 + 0.5 * 7.0.
    assert_eq!(g[3], 2.5);
    // Copy 1 at t=0: G = 0.5 + 0.5 * 2.5.
    assert_eq!(g[1], 1.75);
    // Copy 0 at t=6 (rollout end): G = 1.0 + 0.5 * 0.35.
    assert!((g[12] - 1.175).abs() < 1e-6);
    assert!(discounted_returns(&r, &nv[..4], &term, &trunc, n, 0.5).is_err());
    Ok(())
}
