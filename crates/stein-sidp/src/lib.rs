//! Self-imitating diverse policies (Gangwani, Liu & Peng, ICLR 2019, arXiv
//! 1805.10309).
//!
//! * [`algorithm`]: self-imitation by divergence minimisation over PPO
//!   ([`SelfImitation`]): a priority buffer of the best whole trajectories, a
//!   discriminator between the buffer's and the policy's state-action pairs,
//!   the reward `-log(1 - D)`, two critics and `g = nu g_SI + (1 - nu) g_ENV`.
//! * [`sil`]: Self-Imitation Learning (Oh et al. 2018) over A2C ([`Sil`]).
//! * [`js`]: the Jensen-Shannon kernel between policies, estimated with
//!   density-ratio networks, and its repulsion through auxiliary rewards with
//!   their own critics and the explore/exploit weight `omega`
//!   ([`JsRepulsion`]), a [`stein_svpg::Repulsion`]: SVPG-RBF and SVPG-JS are
//!   one [`stein_svpg::Svpg`] with two kernels.
//! * [`discriminator`], [`critic`], [`episodes`]: the pieces they share.
//! * [`params`]: the papers' settings and their sources.
//!
//! The closed-form parts of the JS kernel (`exp(-JS / T)`, the variational
//! estimate from a discriminator) live in [`stein_kernels::js`].
//!
//! ```no_run
//! use stein_sidp::{SelfImitation, SelfImitationParams};
//!
//! let params = SelfImitationParams::default().check()?;
//! let mut agent = SelfImitation::new("Hopper2dEpisodic-v0", &params, 0)?;
//! for s in agent.run(100_000)? {
//!     println!("{} {} {}", s.global_step, s.mean_return, s.buffer_return);
//! }
//! # Ok::<(), stein_sidp::SidpError>(())
//! ```

pub mod algorithm;
pub mod critic;
pub mod discriminator;
pub mod episodes;
pub mod error;
#[cfg(feature = "experiments")]
pub mod experiments;
pub mod js;
pub mod params;
pub mod presets;
pub mod sil;

pub use algorithm::{mix_advantages, standardize_per_particle, Mixed, SelfImitation, SiStats};
pub use critic::ValueHead;
pub use discriminator::{si_reward, softplus, Discriminator, ExpertPairs};
pub use episodes::EpisodeAssembler;
pub use error::{Result, SidpError};
pub use js::{DensityRatio, JsEstimate, JsRepulsion};
pub use params::{
    CriticParams, DiscriminatorParams, JsParams, OmegaSchedule, SelfImitationParams, SilParams,
    ValidJsParams, ValidSelfImitationParams, ValidSilParams,
};
pub use sil::{Sil, SilBuffer, SilStats};

/// The README's example, compiled as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
