//! Environments for steinrl with Gymnasium semantics.
//!
//! * [`Env`]: reset with an optional seed, step returning reward, terminated and
//!   truncated; exact state get/set for step-by-step tests.
//! * [`Space`]: `Box` and `Discrete`.

pub mod checker;
pub mod classic;
pub mod env;
pub mod error;
pub mod registry;
pub mod space;
pub mod tasks;
pub mod vec_env;
pub mod wrappers;

pub use classic::{Acrobot, CartPole, MountainCarContinuous, Pendulum};
pub use env::{Action, Env, StepInfo, Transition};
pub use error::{EnvError, Result};
pub use space::Space;
pub use tasks::{Cartpole, CartpoleTask, DoublePendulum, Hopper, MultiGoal, Route, Swimmer, TwoRouteMaze};
pub use vec_env::{VecActions, VecEnv, VecStep};
