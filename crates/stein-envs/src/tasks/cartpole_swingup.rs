//! rllab's cartpole swing-up (the SVPG paper's hard task) and rllab's cartpole
//! balancing (its easy task), on one reduced-coordinate model.
//!
//! # Model
//!
//! rllab simulates a Box2D cart on a track with a pole pinned on top. With the
//! cart position `x`, the pole angle `th` (counter-clockwise positive, 0 upright,
//! not wrapped) and the horizontal force `F` on the cart, the Lagrangian of
//! cart (mass `M`) and pole (mass `m`, centre of mass `l` from the pivot,
//! inertia `I` about its centre) gives
//!
//! ```text
//! (M + m) xdd - m l cos th thdd = F - m l sin th thd^2
//! -m l cos th xdd + (m l^2 + I) thdd = m g l sin th
//! ```
//!
//! (pole centre at `(x - l sin th, l cos th)` above the pivot;
//! `T = 1/2 M xd^2 + 1/2 m [(xd - l cos th thd)^2 + (l sin th thd)^2] + 1/2 I thd^2`,
//! `V = m g l cos th`). The 2x2 system is solved in closed form
//! ([`accelerations`]) and integrated like Box2D: semi-implicit Euler, velocity
//! first, then position with the new velocity ([`integrate`]), one physics step
//! of 0.05 s per action. This reduced model stands in for rllab's Box2D world
//! (Duan et al. 2016, "Benchmarking Deep Reinforcement Learning for Continuous
//! Control", arXiv 1604.06778; rllab's `cartpole_swingup_env.py`); Box2D solves
//! the pin joint iteratively, so the two agree closely but not bit for bit.
//! Measured against rllab's world rebuilt in pybox2d 2.3.10
//! (`scripts/rllab_cartpole_box2d.py`, 1580 steps under random forces from
//! Box2D's own states): one step differs by 0.0004 m/s in `xd`, 0.002 rad in
//! `th` and 0.024 rad/s in `thd` on average (at most 0.007, 0.026 and 0.29).
//!
//! # Box2D's own step ([`CartpoleDynamics::Box2d`])
//!
//! Small as one step's difference is, it is systematic: Box2D's joint solver
//! works on velocities, with no centripetal term, and then moves bodies to
//! close the joints' gaps without changing their velocities, so the
//! pendulum loses energy (0.46 of 0.52 J above rest in 20 s with no force,
//! from `th = pi - 1`, `thd = 3`), where the equations above keep it.
//! [`Box2dCartpole`] steps rllab's world with a port of Box2D 2.3's solver
//! ([`super::box2d`]) and keeps rllab's reset; `tests/box2d_cartpole.rs`
//! replays pybox2d's trajectories with it within 2e-5. On the reduced model
//! this project's SVPG agents stall at a spinning policy; only on Box2D's
//! step have some of them balanced, at the SVPG authors' released REINFORCE
//! settings (docs/stein-svpg.md).
//!
//! # Constants and their sources (rllab's `cartpole.xml.mako` and Box2D)
//!
//! | constant | value | source |
//! |---|---|---|
//! | cart mass `M` | 1.0 | Box2D box 1.1547 x 0.8660 at density 1 |
//! | pole mass `m` | 0.1 | Box2D box 0.1 x 1.0 at density 1 |
//! | pivot to pole centre `l` | 0.5 | pole pinned at the cart's top, 1.0 long |
//! | pole inertia `I` | 0.1 (0.1^2 + 1^2) / 12 = 0.0084167 | Box2D's inertia of that box about its centre, `m (w^2 + h^2) / 12` |
//! | gravity `g` | 10 | rllab's Box2D world |
//! | `dt` | 0.05, one step per action | rllab's world timestep, frame_skip 1 |
//! | force bound | +-10 N | rllab's `ctrllimit` |
//! | swing-up done | `|x| > 3` | rllab `max_cart_pos = 3` |
//! | balancing done | `|x| > 2.4` or `|th| > 0.2` | rllab `CartpoleEnv.is_current_done` |
//! | horizon | 500 | rllab's `max_path_length` in the SVPG experiments |
//!
//! # Actions
//!
//! The action space is `[-1, 1]` (rllab's `normalize` wrapper, which the
//! papers use); the force is `F = 10 * clip(a, -1, 1)` N. Out-of-range actions
//! are clipped, non-finite ones are an error.
//!
//! # Tasks
//!
//! * [`CartpoleTask::Swingup`]: reset `x ~ U(-1, 1)`, `xd ~ U(-2, 2)`,
//!   `th ~ U(pi - 1, pi + 1)` (hanging), `thd ~ U(-3, 3)`; reward after the
//!   step `-100` if done, else `cos th`; done when `|x| > 3`.
//!   **Reset simplification:** rllab's reset moves the cart body but not the
//!   pole body (and leaves the pole's linear velocity at 0), and Box2D snaps the
//!   two together during the first step; here the reduced state is sampled
//!   directly from the distribution above. The snap is not small: in the
//!   pybox2d rebuild the pole is above horizontal after rllab's first step in
//!   31% of resets (never at the sampled state) and within 1 rad of upright in
//!   4%. `scripts/rllab_cartpole_box2d.py --table FILE` writes such post-snap
//!   states, and [`crate::wrappers::InitialStates`] starts episodes from them.
//! * [`CartpoleTask::Balance`]: reset `U(+-0.05 * (2.4, 4, 0.2, 4))` on
//!   `(x, xd, th, thd)`; reward `10 - (1 - cos th) - 1e-5 F^2` while alive and 0
//!   on the step that ends the episode (rllab multiplies every term by
//!   `notdone`); done when `|x| > 2.4` or `|th| > 0.2`.
//!
//! Observation (both): `[x, xd, th, thd]`; state: the same four numbers in f64.

use super::box2d::{Body, Joint, Vec2, World};
use crate::env::{Action, Env, StepInfo};
use crate::error::Result;
use crate::space::Space;
use crate::validate;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

/// Cart mass `M` (kg).
pub const CART_MASS: f64 = 1.0;
/// Pole mass `m` (kg).
pub const POLE_MASS: f64 = 0.1;
/// Distance from the pivot to the pole's centre of mass `l` (m).
pub const POLE_COM: f64 = 0.5;
/// Pole inertia about its centre: a 0.1 x 1.0 box of mass 0.1.
pub const POLE_INERTIA: f64 = POLE_MASS * (0.1 * 0.1 + 1.0 * 1.0) / 12.0;
/// Gravity (m/s^2).
pub const GRAVITY: f64 = 10.0;
/// Time per action (one semi-implicit Euler step).
pub const DT: f64 = 0.05;
/// Largest force magnitude (N); actions in `[-1, 1]` are scaled by it.
pub const FORCE_MAX: f64 = 10.0;
/// Swing-up: done when `|x|` exceeds this.
pub const SWINGUP_X_LIMIT: f64 = 3.0;
/// Balancing: done when `|x|` exceeds this.
pub const BALANCE_X_LIMIT: f64 = 2.4;
/// Balancing: done when `|th|` exceeds this (rad).
pub const BALANCE_THETA_LIMIT: f64 = 0.2;
/// Reward on the step the swing-up ends (cart off the track).
pub const SWINGUP_DONE_REWARD: f64 = -100.0;
/// Episode length used by rllab (max_path_length) for both tasks.
pub const CARTPOLE_HORIZON: usize = 500;

/// Which of rllab's two cartpole tasks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CartpoleTask {
    /// `CartpoleSwingupEnv`: from hanging, reward `cos th`, `-100` off the track.
    Swingup,
    /// `CartpoleEnv`: from near upright, reward `10 - (1 - cos th) - 1e-5 F^2`.
    Balance,
}

/// Which model of rllab's Box2D world steps the cart-pole.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CartpoleDynamics {
    /// The reduced-coordinate model ([`integrate`]): the continuous equations,
    /// semi-implicit Euler, conserves energy with no force; episodes start at
    /// the sampled state.
    #[default]
    Reduced,
    /// Box2D's own step ([`Box2dCartpole`]): the joint solver loses energy
    /// as Box2D's does, and rllab's reset (cart moved, pole body left at the
    /// origin, joined by the first step) is kept.
    Box2d,
}

/// Index of the cart in [`Box2dCartpole`]'s world.
const CART: usize = 0;
/// Index of the pole.
const POLE: usize = 1;
/// Index of the static track.
const TRACK: usize = 2;

/// rllab's cart-pole world as Box2D 2.3 steps it ([`super::box2d`]), built as
/// rllab's `cartpole.xml.mako` builds it: a 1.1547 x 0.8660 cart of density 1
/// centred at half its height, a 0.1 x 1.0 pole of density 1 from the cart's
/// top upward, a static track at `y = -0.1`; a revolute joint cart-pole at the
/// cart's top, a prismatic joint track-cart with no anchors or axis (Box2D's
/// defaults: the bodies' origins, the x axis, so the first step pulls the cart
/// down onto the track's line); gravity `(0, -10)`, time step 0.05 s, 8
/// velocity and 3 position iterations, warm starting on. The joints are
/// solved in the order Box2D's island visits them (revolute, then prismatic).
#[derive(Debug, Clone, PartialEq)]
pub struct Box2dCartpole {
    world: World,
}

impl Default for Box2dCartpole {
    fn default() -> Self {
        Self::new()
    }
}

impl Box2dCartpole {
    /// Numbers in [`Self::state`]: per body (cart, pole) `c.x, c.y, a, v.x,
    /// v.y, w`, per joint (revolute, prismatic) its two accumulated impulses,
    /// and the last step's `1 / dt` (warm starting's memory).
    pub const STATE_LEN: usize = 2 * 6 + 2 * 2 + 1;

    /// The cart's width and height. The XML's cart is 4/sqrt(12) x
    /// 3/sqrt(12) (area 1); pybox2d takes the extents in double precision and
    /// stores them as f32.
    fn cart_extent() -> (f32, f32) {
        ((4.0 / 12f64.sqrt()) as f32, (3.0 / 12f64.sqrt()) as f32)
    }

    /// Cart, pole and track as rllab's XML builds them (and its reset
    /// restores them), at rest.
    fn built_bodies() -> [Body; 3] {
        let (cart_w, cart_h) = Self::cart_extent();
        let cart_mass = cart_w * cart_h;
        let cart = Body::new(
            Vec2::new(0.0, (3.0 / 12f64.sqrt() / 2.0) as f32),
            0.0,
            Vec2::default(),
            cart_mass,
            cart_mass * (cart_w * cart_w + cart_h * cart_h) / 12.0,
        );
        let pole_mass = POLE_MASS as f32;
        let pole = Body::new(
            Vec2::new(0.0, cart_h),
            0.0,
            Vec2::new(0.0, 0.5),
            pole_mass,
            pole_mass * (0.1 * 0.1 + 1.0) / 12.0,
        );
        let track = Body::new(Vec2::new(0.0, -0.1), 0.0, Vec2::default(), 0.0, 0.0);
        [cart, pole, track]
    }

    /// A fresh world, as rllab's XML builds it.
    pub fn new() -> Self {
        let bodies = Self::built_bodies().to_vec();
        let (_, cart_h) = Self::cart_extent();
        // Fixed, valid indices: cart and pole dynamic, the track static.
        let joints = vec![
            Joint::revolute(&bodies, CART, POLE, Vec2::new(0.0, cart_h))
                .expect("cart and pole are distinct dynamic bodies"),
            Joint::prismatic(&bodies, TRACK, CART).expect("track and cart are distinct bodies"),
        ];
        Box2dCartpole {
            world: World::new(bodies, joints, Vec2::new(0.0, -GRAVITY as f32), 8, 3)
                .expect("the joints join this world's bodies"),
        }
    }

    /// rllab's reset to `[x, xd, th, thd]`: restores the bodies as built,
    /// moves the cart to `x` with velocity `xd` and turns the pole body about
    /// its frame origin (still at the built pivot, `x = 0`) to `th` with
    /// angular velocity `thd`. The joints keep their impulses.
    pub fn reset(&mut self, s: [f64; 4]) {
        self.world.bodies.copy_from_slice(&Self::built_bodies());
        let [x, xd, th, thd] = s.map(|v| v as f32);
        let cart = &mut self.world.bodies[CART];
        let cart_origin = cart.origin();
        cart.set_transform(Vec2::new(x, cart_origin.y), 0.0);
        cart.v = Vec2::new(xd, 0.0);
        let pole = &mut self.world.bodies[POLE];
        let pole_origin = pole.origin();
        pole.set_transform(pole_origin, th);
        pole.w = thd;
    }

    /// Becomes a copy of `other` without allocating.
    pub fn copy_from(&mut self, other: &Box2dCartpole) {
        self.world.copy_from(&other.world);
    }

    /// One step of 0.05 s with a horizontal force `force` (N, in the cart's
    /// frame, through its centre: rllab's `ApplyForce` at the cart's origin).
    pub fn step(&mut self, force: f64) {
        let cart = &mut self.world.bodies[CART];
        let f = cart.world_vector(Vec2::new(force as f32, 0.0));
        cart.apply_force_to_center(f);
        self.world.step(DT as f32);
    }

    /// rllab's observation `[x, xd, th, thd]`: the cart's x position and
    /// velocity, the pole body's angle and angular velocity.
    pub fn observe(&self) -> [f64; 4] {
        let (cart, pole) = (&self.world.bodies[CART], &self.world.bodies[POLE]);
        [cart.origin().x, cart.v.x, pole.a, pole.w].map(f64::from)
    }

    /// The whole world, [`Self::STATE_LEN`] numbers.
    pub fn state(&self) -> Vec<f64> {
        let mut out = Vec::with_capacity(Self::STATE_LEN);
        for b in &self.world.bodies[..TRACK] {
            out.extend([b.c.x, b.c.y, b.a, b.v.x, b.v.y, b.w].map(f64::from));
        }
        for j in &self.world.joints {
            let p = j.accumulated_impulse();
            out.extend([p.x, p.y].map(f64::from));
        }
        out.push(f64::from(self.world.inv_dt0));
        out
    }

    /// Restores a world from [`Self::state`]'s numbers (rounded to f32).
    /// The caller checks the length and finiteness.
    fn set_state(&mut self, state: &[f64]) {
        let v: Vec<f32> = state.iter().map(|&x| x as f32).collect();
        for (b, chunk) in self.world.bodies[..TRACK].iter_mut().zip(v.chunks(6)) {
            b.c = Vec2::new(chunk[0], chunk[1]);
            b.a = chunk[2];
            b.v = Vec2::new(chunk[3], chunk[4]);
            b.w = chunk[5];
        }
        for (j, chunk) in self.world.joints.iter_mut().zip(v[12..16].chunks(2)) {
            j.set_accumulated_impulse(Vec2::new(chunk[0], chunk[1]));
        }
        self.world.inv_dt0 = v[16];
    }
}

/// Accelerations `(xdd, thdd)` of the reduced cart-pole model at state
/// `[x, xd, th, thd]` under force `force` (the module's equations, solved by
/// Cramer's rule; the determinant is at least `M (m l^2 + I) > 0`).
pub fn accelerations(s: &[f64; 4], force: f64) -> (f64, f64) {
    let (_, _, th, thd) = (s[0], s[1], s[2], s[3]);
    let (sin, cos) = th.sin_cos();
    let ml = POLE_MASS * POLE_COM;
    let a11 = CART_MASS + POLE_MASS;
    let a12 = -ml * cos;
    let a22 = POLE_MASS * POLE_COM * POLE_COM + POLE_INERTIA;
    let b1 = force - ml * sin * thd * thd;
    let b2 = ml * GRAVITY * sin;
    let det = a11 * a22 - a12 * a12;
    let xdd = (b1 * a22 - a12 * b2) / det;
    let thdd = (a11 * b2 - a12 * b1) / det;
    (xdd, thdd)
}

/// One semi-implicit Euler step of length `dt` (velocities first, then
/// positions with the new velocities), as Box2D integrates.
pub fn integrate(s: &[f64; 4], force: f64, dt: f64) -> [f64; 4] {
    let (xdd, thdd) = accelerations(s, force);
    let xd = s[1] + dt * xdd;
    let thd = s[3] + dt * thdd;
    [s[0] + dt * xd, xd, s[2] + dt * thd, thd]
}

/// Total mechanical energy (kinetic + potential, zero potential at the pivot
/// height), conserved by the continuous dynamics with no force.
pub fn energy(s: &[f64; 4]) -> f64 {
    let (xd, th, thd) = (s[1], s[2], s[3]);
    let cos = th.cos();
    let kinetic = 0.5 * (CART_MASS + POLE_MASS) * xd * xd - POLE_MASS * POLE_COM * cos * xd * thd
        + 0.5 * (POLE_MASS * POLE_COM * POLE_COM + POLE_INERTIA) * thd * thd;
    kinetic + POLE_MASS * GRAVITY * POLE_COM * cos
}

/// Horizontal momentum `(M + m) xd - m l cos th thd`, conserved with no force.
pub fn momentum(s: &[f64; 4]) -> f64 {
    (CART_MASS + POLE_MASS) * s[1] - POLE_MASS * POLE_COM * s[2].cos() * s[3]
}

/// Whether `s` is terminal for `task`.
pub fn is_done(task: CartpoleTask, s: &[f64; 4]) -> bool {
    match task {
        CartpoleTask::Swingup => s[0].abs() > SWINGUP_X_LIMIT,
        CartpoleTask::Balance => s[0].abs() > BALANCE_X_LIMIT || s[2].abs() > BALANCE_THETA_LIMIT,
    }
}

/// The reward of a transition that arrived at `s` with force `force` (N).
pub fn reward(task: CartpoleTask, s: &[f64; 4], force: f64) -> f64 {
    let done = is_done(task, s);
    match task {
        CartpoleTask::Swingup => {
            if done {
                SWINGUP_DONE_REWARD
            } else {
                s[2].cos()
            }
        }
        CartpoleTask::Balance => {
            if done {
                0.0
            } else {
                10.0 - (1.0 - s[2].cos()) - 1e-5 * force * force
            }
        }
    }
}

/// rllab's cartpole, swing-up or balancing (see the module docs).
#[derive(Debug, Clone)]
pub struct Cartpole {
    task: CartpoleTask,
    dynamics: CartpoleDynamics,
    /// The observation `[x, xd, th, thd]` (with [`CartpoleDynamics::Box2d`],
    /// read from `world` after each step).
    state: [f64; 4],
    world: Box2dCartpole,
    /// Where a step computes the next world (its buffers reused), swapped
    /// in once the step succeeded.
    next_world: Box2dCartpole,
    rng: ChaCha8Rng,
    ready: bool,
    started: bool,
    obs_space: Space,
    act_space: Space,
}

impl Cartpole {
    /// A cartpole for `task`.
    pub fn new(task: CartpoleTask) -> Self {
        Cartpole {
            task,
            dynamics: CartpoleDynamics::Reduced,
            state: [0.0; 4],
            world: Box2dCartpole::new(),
            next_world: Box2dCartpole::new(),
            rng: validate::rng_from_seed(0),
            ready: false,
            started: false,
            obs_space: Space::uniform_box(4, f32::NEG_INFINITY, f32::INFINITY),
            act_space: Space::uniform_box(1, -1.0, 1.0),
        }
    }

    /// rllab's `CartpoleSwingupEnv`.
    pub fn swingup() -> Self {
        Self::new(CartpoleTask::Swingup)
    }

    /// rllab's `CartpoleSwingupEnv` stepped by Box2D's solver
    /// ([`CartpoleDynamics::Box2d`]), rllab's reset included.
    pub fn swingup_box2d() -> Self {
        Cartpole {
            dynamics: CartpoleDynamics::Box2d,
            ..Self::new(CartpoleTask::Swingup)
        }
    }

    /// Which model steps it.
    pub fn dynamics(&self) -> CartpoleDynamics {
        self.dynamics
    }

    /// rllab's `CartpoleEnv` (balancing).
    pub fn balance() -> Self {
        Self::new(CartpoleTask::Balance)
    }

    /// Which task this is.
    pub fn task(&self) -> CartpoleTask {
        self.task
    }

    fn write_obs(&self, obs: &mut [f32]) {
        for (o, s) in obs.iter_mut().zip(self.state) {
            *o = s as f32;
        }
    }
}

impl Env for Cartpole {
    fn name(&self) -> &'static str {
        match (self.task, self.dynamics) {
            (CartpoleTask::Swingup, CartpoleDynamics::Reduced) => "RllabCartpoleSwingup-v0",
            (CartpoleTask::Swingup, CartpoleDynamics::Box2d) => "RllabCartpoleSwingupBox2d-v0",
            (CartpoleTask::Balance, _) => "RllabCartpole-v0",
        }
    }

    fn observation_space(&self) -> &Space {
        &self.obs_space
    }

    fn action_space(&self) -> &Space {
        &self.act_space
    }

    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<()> {
        validate::begin_reset(self.name(), obs, 4, &mut self.rng, seed)?;
        let rng = &mut self.rng;
        self.state = match self.task {
            CartpoleTask::Swingup => [
                rng.random_range(-1.0..1.0),
                rng.random_range(-2.0..2.0),
                rng.random_range(PI - 1.0..PI + 1.0),
                rng.random_range(-3.0..3.0),
            ],
            CartpoleTask::Balance => {
                let bounds = [BALANCE_X_LIMIT, 4.0, BALANCE_THETA_LIMIT, 4.0];
                bounds.map(|b| rng.random_range(-0.05 * b..0.05 * b))
            }
        };
        if self.dynamics == CartpoleDynamics::Box2d {
            // A seeded reset starts a fresh world, so that a seed fixes the
            // trajectory; an unseeded one keeps the joints' warm-starting
            // impulses, as rllab's env does between episodes.
            if seed.is_some() {
                self.world = Box2dCartpole::new();
            }
            self.world.reset(self.state);
            // rllab observes the bodies as set, before any step: the sampled
            // state in Box2D's precision.
            self.state = self.world.observe();
        }
        self.ready = true;
        self.started = true;
        self.write_obs(obs);
        Ok(())
    }

    fn step_into(&mut self, action: Action<'_>, obs: &mut [f32]) -> Result<StepInfo> {
        let (name, task, dynamics) = (self.name(), self.task, self.dynamics);
        let flags = (&mut self.ready, self.started);
        // The stepped world replaces the env's only once the step succeeded.
        let (world, next_world) = (&self.world, &mut self.next_world);
        let info = super::step_force_task(
            name,
            &mut self.state,
            flags,
            action,
            obs,
            FORCE_MAX,
            |s, f| {
                let next = match dynamics {
                    CartpoleDynamics::Reduced => integrate(s, f, DT),
                    CartpoleDynamics::Box2d => {
                        next_world.copy_from(world);
                        next_world.step(f);
                        next_world.observe()
                    }
                };
                (next, reward(task, &next, f), is_done(task, &next))
            },
        )?;
        if dynamics == CartpoleDynamics::Box2d {
            std::mem::swap(&mut self.world, &mut self.next_world);
        }
        Ok(info)
    }

    /// `[x, xd, th, thd]`; with [`CartpoleDynamics::Box2d`] the whole world
    /// instead ([`Box2dCartpole::state`]).
    fn state(&self) -> Vec<f64> {
        match self.dynamics {
            CartpoleDynamics::Reduced => self.state.to_vec(),
            CartpoleDynamics::Box2d => self.world.state(),
        }
    }

    fn set_state(&mut self, state: &[f64]) -> Result<()> {
        match self.dynamics {
            CartpoleDynamics::Reduced => {
                validate::set_array_state(self.name(), &mut self.state, state)?
            }
            CartpoleDynamics::Box2d => {
                validate::check_state(self.name(), state, Box2dCartpole::STATE_LEN)?;
                if state.iter().any(|v| !(*v as f32).is_finite()) {
                    // Box2D's world is single precision.
                    return Err(crate::error::EnvError::NonFinite {
                        env: self.name(),
                        what: "state (beyond f32)",
                    });
                }
                self.world.set_state(state);
                self.state = self.world.observe();
            }
        }
        self.ready = true;
        self.started = true;
        Ok(())
    }

    fn observe_into(&self, obs: &mut [f32]) -> Result<()> {
        validate::check_buf(self.name(), obs, 4)?;
        self.write_obs(obs);
        Ok(())
    }
}
