//! The part of Box2D 2.3's rigid-body step that rllab's cart-pole uses, in
//! single precision and in Box2D's order of operations: bodies joined by
//! revolute and prismatic joints (no limits, motors or contacts), solved by
//! sequential impulses with warm starting and then by nonlinear Gauss-Seidel
//! position correction.
//!
//! Written from Box2D 2.3.2's `b2Island::Solve`, `b2RevoluteJoint` and
//! `b2PrismaticJoint` (Catto, Box2D, the version pybox2d 2.3 wraps and rllab
//! steps). One [`World::step`] of length `h`:
//!
//! 1. every dynamic body's velocity gets `h (g + F / m)` (forces act through
//!    the centres of mass here, so no torque);
//! 2. each joint computes its effective mass at the current positions and
//!    applies the impulse it accumulated in the previous step (warm starting,
//!    scaled by the ratio of the step lengths: 0 on a world's first step);
//! 3. `velocity_iterations` sweeps over the joints, each removing its own
//!    velocity error (`Cdot`) with an impulse `-K^-1 Cdot`, one joint after the
//!    other (Gauss-Seidel);
//! 4. positions move by `h v` (a step moves a body at most 2 m and turns it at
//!    most pi/2, Box2D's `b2_maxTranslation` and `b2_maxRotation`);
//! 5. up to `position_iterations` sweeps move the bodies (not their
//!    velocities) to cancel each joint's position error `C` with `-K^-1 C`,
//!    stopping once every joint is within 0.005 m and 2 degrees.
//!
//! A velocity-level joint solver has no centripetal term, and step 5 moves
//! bodies without changing velocities, so a Box2D pendulum loses energy
//! where the continuous equations conserve it: this is the difference that
//! [`super::cartpole_swingup`]'s two dynamics models measure.

use crate::error::{EnvError, Result};

/// Box2D's `b2_linearSlop`: position error a joint may keep (m).
const LINEAR_SLOP: f32 = 0.005;
/// Box2D's `b2_angularSlop`: 2 degrees (rad).
const ANGULAR_SLOP: f32 = 2.0 / 180.0 * std::f32::consts::PI;
/// Box2D's `b2_maxTranslation` per step (m).
const MAX_TRANSLATION: f32 = 2.0;
/// Box2D's `b2_maxRotation` per step (rad).
const MAX_ROTATION: f32 = 0.5 * std::f32::consts::PI;

/// A 2-vector in Box2D's single precision.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Vec2 {
    /// First coordinate.
    pub x: f32,
    /// Second coordinate.
    pub y: f32,
}

impl Vec2 {
    /// `(x, y)`.
    pub const fn new(x: f32, y: f32) -> Self {
        Vec2 { x, y }
    }
    fn add(self, o: Vec2) -> Vec2 {
        Vec2::new(self.x + o.x, self.y + o.y)
    }
    fn sub(self, o: Vec2) -> Vec2 {
        Vec2::new(self.x - o.x, self.y - o.y)
    }
    fn scale(self, s: f32) -> Vec2 {
        Vec2::new(s * self.x, s * self.y)
    }
    fn dot(self, o: Vec2) -> f32 {
        self.x * o.x + self.y * o.y
    }
    /// `b2Cross(a, b)`: the z of the 3-d cross product.
    fn cross(self, o: Vec2) -> f32 {
        self.x * o.y - self.y * o.x
    }
    /// `b2Cross(w, r)`: the velocity `w x r` of a point at `r`.
    fn spin(w: f32, r: Vec2) -> Vec2 {
        Vec2::new(-w * r.y, w * r.x)
    }
    /// `b2Mul(b2Rot(angle), self)`.
    fn rotate(self, angle: f32) -> Vec2 {
        Rot::new(angle).apply(self)
    }
}

/// Box2D's `b2Rot`: an angle's sine and cosine, computed once per use as
/// Box2D does (`sinf`, `cosf`).
#[derive(Debug, Clone, Copy)]
struct Rot {
    s: f32,
    c: f32,
}

impl Rot {
    fn new(angle: f32) -> Self {
        Rot {
            s: angle.sin(),
            c: angle.cos(),
        }
    }
    /// `b2Mul(q, v)`.
    fn apply(self, v: Vec2) -> Vec2 {
        Vec2::new(self.c * v.x - self.s * v.y, self.s * v.x + self.c * v.y)
    }
}

/// `b2Mat22::Solve` on the symmetric 2x2 matrix `[[k11, k12], [k12, k22]]`
/// (0 where it is singular, as Box2D returns).
fn solve22(k11: f32, k12: f32, k22: f32, b: Vec2) -> Vec2 {
    let mut det = k11 * k22 - k12 * k12;
    if det != 0.0 {
        det = 1.0 / det;
    }
    Vec2::new(det * (k22 * b.x - k12 * b.y), det * (k11 * b.y - k12 * b.x))
}

/// A rigid body: its centre of mass `c` and angle `a` (Box2D's sweep), its
/// velocities, and the mass data Box2D derives from its fixtures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// World position of the centre of mass.
    pub c: Vec2,
    /// Angle (rad, counter-clockwise).
    pub a: f32,
    /// Linear velocity of the centre of mass.
    pub v: Vec2,
    /// Angular velocity.
    pub w: f32,
    /// Centre of mass in the body's frame.
    pub local_center: Vec2,
    /// `1 / mass` (0: static).
    pub inv_mass: f32,
    /// `1 / inertia about the centre of mass` (0: static).
    pub inv_inertia: f32,
    force: Vec2,
}

impl Body {
    /// A body at rest whose frame origin is at `origin`, turned by `angle`.
    /// `mass` 0 makes it static.
    pub fn new(
        origin: Vec2,
        angle: f32,
        local_center: Vec2,
        mass: f32,
        inertia_about_center: f32,
    ) -> Self {
        let inv = |m: f32| if m > 0.0 { 1.0 / m } else { 0.0 };
        let mut body = Body {
            c: Vec2::default(),
            a: 0.0,
            v: Vec2::default(),
            w: 0.0,
            local_center,
            inv_mass: inv(mass),
            inv_inertia: if mass > 0.0 {
                inv(inertia_about_center)
            } else {
                0.0
            },
            force: Vec2::default(),
        };
        body.set_transform(origin, angle);
        body
    }

    /// The body's frame origin (Box2D's `GetPosition`).
    pub fn origin(&self) -> Vec2 {
        self.c.sub(self.local_center.rotate(self.a))
    }

    /// Box2D's `SetTransform`: moves the frame origin, keeps the velocities.
    pub fn set_transform(&mut self, origin: Vec2, angle: f32) {
        self.a = angle;
        self.c = origin.add(self.local_center.rotate(angle));
    }

    /// A force through the centre of mass for the next step (Box2D clears
    /// forces after each step).
    pub fn apply_force_to_center(&mut self, force: Vec2) {
        self.force = self.force.add(force);
    }

    /// The body's frame axes turned to the world: `b2Body::GetWorldVector`.
    pub fn world_vector(&self, local: Vec2) -> Vec2 {
        local.rotate(self.a)
    }
}

/// A pin between two bodies at one point (no limit, no motor).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RevoluteJoint {
    body_a: usize,
    body_b: usize,
    local_anchor_a: Vec2,
    local_anchor_b: Vec2,
    impulse: Vec2,
    // Per-step solver data (InitVelocityConstraints).
    r_a: Vec2,
    r_b: Vec2,
    k: [f32; 3],
}

/// A slider: body B moves along an axis fixed in body A and keeps A's angle
/// (no limit, no motor).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PrismaticJoint {
    body_a: usize,
    body_b: usize,
    local_anchor_a: Vec2,
    local_anchor_b: Vec2,
    local_x_axis_a: Vec2,
    reference_angle: f32,
    impulse: Vec2,
    perp: Vec2,
    s1: f32,
    s2: f32,
    k: [f32; 3],
}

/// One joint of a [`World`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Joint {
    /// [`RevoluteJoint`].
    Revolute(RevoluteJoint),
    /// [`PrismaticJoint`].
    Prismatic(PrismaticJoint),
}

impl Joint {
    /// A pin between bodies `a` and `b` of `bodies` at the world point
    /// `anchor` (pybox2d's `b2RevoluteJointDef(anchor=...)`).
    pub fn revolute(bodies: &[Body], a: usize, b: usize, anchor: Vec2) -> Result<Self> {
        check_pair(bodies, a, b)?;
        Ok(Joint::Revolute(RevoluteJoint {
            body_a: a,
            body_b: b,
            local_anchor_a: local_point(&bodies[a], anchor),
            local_anchor_b: local_point(&bodies[b], anchor),
            impulse: Vec2::default(),
            r_a: Vec2::default(),
            r_b: Vec2::default(),
            k: [0.0; 3],
        }))
    }

    /// A slider of `b` along `a`'s x axis through both bodies' frame origins
    /// (`b2PrismaticJointDef`'s defaults: no anchor or axis given).
    pub fn prismatic(bodies: &[Body], a: usize, b: usize) -> Result<Self> {
        check_pair(bodies, a, b)?;
        Ok(Joint::Prismatic(PrismaticJoint {
            body_a: a,
            body_b: b,
            local_anchor_a: Vec2::default(),
            local_anchor_b: Vec2::default(),
            local_x_axis_a: Vec2::new(1.0, 0.0),
            reference_angle: bodies[b].a - bodies[a].a,
            impulse: Vec2::default(),
            perp: Vec2::default(),
            s1: 0.0,
            s2: 0.0,
            k: [0.0; 3],
        }))
    }

    /// The impulse accumulated in the last step (what warm starting reuses).
    pub fn accumulated_impulse(&self) -> Vec2 {
        match self {
            Joint::Revolute(j) => j.impulse,
            Joint::Prismatic(j) => j.impulse,
        }
    }

    /// Replaces the accumulated impulse (for restoring a saved world).
    pub fn set_accumulated_impulse(&mut self, impulse: Vec2) {
        match self {
            Joint::Revolute(j) => j.impulse = impulse,
            Joint::Prismatic(j) => j.impulse = impulse,
        }
    }
}

/// A joint needs two distinct bodies of the world, not both static.
fn check_pair(bodies: &[Body], a: usize, b: usize) -> Result<()> {
    let reason = if a >= bodies.len() || b >= bodies.len() {
        format!("bodies {a} and {b} of a world of {}", bodies.len())
    } else if a == b {
        format!("a joint between body {a} and itself")
    } else if bodies[a].inv_mass == 0.0 && bodies[b].inv_mass == 0.0 {
        format!("bodies {a} and {b} are both static")
    } else {
        return Ok(());
    };
    Err(EnvError::InvalidParam {
        name: "joint bodies",
        reason,
    })
}

/// Box2D's `GetLocalPoint`: a world point in the body's frame.
fn local_point(body: &Body, world: Vec2) -> Vec2 {
    world.sub(body.origin()).rotate(-body.a)
}

impl RevoluteJoint {
    fn init_velocity(&mut self, bodies: &mut [Body], dt_ratio: f32) {
        let (ba, bb) = (bodies[self.body_a], bodies[self.body_b]);
        self.r_a = self.local_anchor_a.sub(ba.local_center).rotate(ba.a);
        self.r_b = self.local_anchor_b.sub(bb.local_center).rotate(bb.a);
        let (ra, rb) = (self.r_a, self.r_b);
        let (ma, mb, ia, ib) = (ba.inv_mass, bb.inv_mass, ba.inv_inertia, bb.inv_inertia);
        self.k = [
            ma + mb + ra.y * ra.y * ia + rb.y * rb.y * ib,
            -ra.y * ra.x * ia - rb.y * rb.x * ib,
            ma + mb + ra.x * ra.x * ia + rb.x * rb.x * ib,
        ];
        self.impulse = self.impulse.scale(dt_ratio);
        self.apply(bodies, self.impulse);
    }

    fn apply(&self, bodies: &mut [Body], p: Vec2) {
        let a = &mut bodies[self.body_a];
        a.v = a.v.sub(p.scale(a.inv_mass));
        a.w -= a.inv_inertia * self.r_a.cross(p);
        let b = &mut bodies[self.body_b];
        b.v = b.v.add(p.scale(b.inv_mass));
        b.w += b.inv_inertia * self.r_b.cross(p);
    }

    fn solve_velocity(&mut self, bodies: &mut [Body]) {
        let (ba, bb) = (bodies[self.body_a], bodies[self.body_b]);
        let cdot =
            bb.v.add(Vec2::spin(bb.w, self.r_b))
                .sub(ba.v)
                .sub(Vec2::spin(ba.w, self.r_a));
        let impulse = solve22(self.k[0], self.k[1], self.k[2], cdot.scale(-1.0));
        self.impulse = self.impulse.add(impulse);
        self.apply(bodies, impulse);
    }

    fn solve_position(&self, bodies: &mut [Body]) -> bool {
        let (ba, bb) = (bodies[self.body_a], bodies[self.body_b]);
        let ra = self.local_anchor_a.sub(ba.local_center).rotate(ba.a);
        let rb = self.local_anchor_b.sub(bb.local_center).rotate(bb.a);
        let c = bb.c.add(rb).sub(ba.c).sub(ra);
        let error = c.dot(c).sqrt();
        let (ma, mb, ia, ib) = (ba.inv_mass, bb.inv_mass, ba.inv_inertia, bb.inv_inertia);
        let k11 = ma + mb + ia * ra.y * ra.y + ib * rb.y * rb.y;
        let k12 = -ia * ra.x * ra.y - ib * rb.x * rb.y;
        let k22 = ma + mb + ia * ra.x * ra.x + ib * rb.x * rb.x;
        let impulse = solve22(k11, k12, k22, c).scale(-1.0);
        let a = &mut bodies[self.body_a];
        a.c = a.c.sub(impulse.scale(ma));
        a.a -= ia * ra.cross(impulse);
        let b = &mut bodies[self.body_b];
        b.c = b.c.add(impulse.scale(mb));
        b.a += ib * rb.cross(impulse);
        error <= LINEAR_SLOP
    }
}

impl PrismaticJoint {
    /// The anchors' separation `d`, the perpendicular axis and the lever arms
    /// `s1`, `s2` at the bodies' current positions. Box2D sums `d` in one
    /// order in the velocity step and in another in the position step
    /// (`in_position_step`); both are kept so that the rounding is Box2D's.
    fn geometry(&self, ba: &Body, bb: &Body, in_position_step: bool) -> (Vec2, Vec2, f32, f32) {
        let (qa, qb) = (Rot::new(ba.a), Rot::new(bb.a));
        let ra = qa.apply(self.local_anchor_a.sub(ba.local_center));
        let rb = qb.apply(self.local_anchor_b.sub(bb.local_center));
        let d = if in_position_step {
            bb.c.add(rb).sub(ba.c).sub(ra)
        } else {
            bb.c.sub(ba.c).add(rb).sub(ra)
        };
        // b2Cross(1.0, axis): the axis turned by 90 degrees.
        let perp = qa.apply(Vec2::new(-self.local_x_axis_a.y, self.local_x_axis_a.x));
        (d, perp, d.add(ra).cross(perp), rb.cross(perp))
    }

    /// The 2x2 block of the effective mass for the perpendicular and angular
    /// rows (`k22 = 1` when neither body turns, as Box2D sets it).
    fn mass(ba: &Body, bb: &Body, s1: f32, s2: f32) -> [f32; 3] {
        let (ma, mb, ia, ib) = (ba.inv_mass, bb.inv_mass, ba.inv_inertia, bb.inv_inertia);
        let mut k22 = ia + ib;
        if k22 == 0.0 {
            k22 = 1.0;
        }
        [
            ma + mb + ia * s1 * s1 + ib * s2 * s2,
            ia * s1 + ib * s2,
            k22,
        ]
    }

    fn init_velocity(&mut self, bodies: &mut [Body], dt_ratio: f32) {
        let (ba, bb) = (bodies[self.body_a], bodies[self.body_b]);
        let (_, perp, s1, s2) = self.geometry(&ba, &bb, false);
        (self.perp, self.s1, self.s2) = (perp, s1, s2);
        self.k = Self::mass(&ba, &bb, s1, s2);
        self.impulse = self.impulse.scale(dt_ratio);
        self.apply(bodies, self.impulse);
    }

    /// Applies `df.x` along the perpendicular and `df.y` as a torque.
    fn apply(&self, bodies: &mut [Body], df: Vec2) {
        let p = self.perp.scale(df.x);
        let la = df.x * self.s1 + df.y;
        let lb = df.x * self.s2 + df.y;
        let a = &mut bodies[self.body_a];
        a.v = a.v.sub(p.scale(a.inv_mass));
        a.w -= a.inv_inertia * la;
        let b = &mut bodies[self.body_b];
        b.v = b.v.add(p.scale(b.inv_mass));
        b.w += b.inv_inertia * lb;
    }

    fn solve_velocity(&mut self, bodies: &mut [Body]) {
        let (ba, bb) = (bodies[self.body_a], bodies[self.body_b]);
        let cdot = Vec2::new(
            self.perp.dot(bb.v.sub(ba.v)) + self.s2 * bb.w - self.s1 * ba.w,
            bb.w - ba.w,
        );
        let df = solve22(self.k[0], self.k[1], self.k[2], cdot.scale(-1.0));
        self.impulse = self.impulse.add(df);
        self.apply(bodies, df);
    }

    fn solve_position(&self, bodies: &mut [Body]) -> bool {
        let (ba, bb) = (bodies[self.body_a], bodies[self.body_b]);
        let (d, perp, s1, s2) = self.geometry(&ba, &bb, true);
        let c = Vec2::new(perp.dot(d), bb.a - ba.a - self.reference_angle);
        let k = Self::mass(&ba, &bb, s1, s2);
        let impulse = solve22(k[0], k[1], k[2], c.scale(-1.0));
        let p = perp.scale(impulse.x);
        let a = &mut bodies[self.body_a];
        a.c = a.c.sub(p.scale(a.inv_mass));
        a.a -= a.inv_inertia * (impulse.x * s1 + impulse.y);
        let b = &mut bodies[self.body_b];
        b.c = b.c.add(p.scale(b.inv_mass));
        b.a += b.inv_inertia * (impulse.x * s2 + impulse.y);
        c.x.abs() <= LINEAR_SLOP && c.y.abs() <= ANGULAR_SLOP
    }
}

/// Bodies, the joints between them in Box2D's island order, gravity and the
/// solver's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    /// The bodies, by index.
    pub(crate) bodies: Vec<Body>,
    /// The joints, in the order the solver visits them.
    pub(crate) joints: Vec<Joint>,
    /// Gravity (m/s^2).
    gravity: Vec2,
    /// Sweeps of the velocity solver per step.
    velocity_iterations: usize,
    /// Largest number of sweeps of the position solver per step.
    position_iterations: usize,
    /// `1 / dt` of the last step (0 before the first): warm starting scales
    /// the stored impulses by `dt * inv_dt0`, Box2D's `dtRatio`.
    pub(crate) inv_dt0: f32,
}

impl World {
    /// A world of `bodies` joined by `joints` (solved in this order), made
    /// with [`Joint::revolute`] and [`Joint::prismatic`] on the same bodies.
    /// A joint whose bodies are not in `bodies` is an error.
    pub fn new(
        bodies: Vec<Body>,
        joints: Vec<Joint>,
        gravity: Vec2,
        velocity_iterations: usize,
        position_iterations: usize,
    ) -> Result<Self> {
        for j in &joints {
            let (a, b) = match j {
                Joint::Revolute(r) => (r.body_a, r.body_b),
                Joint::Prismatic(p) => (p.body_a, p.body_b),
            };
            check_pair(&bodies, a, b)?;
        }
        Ok(World {
            bodies,
            joints,
            gravity,
            velocity_iterations,
            position_iterations,
            inv_dt0: 0.0,
        })
    }

    /// The bodies, by index.
    pub fn bodies(&self) -> &[Body] {
        &self.bodies
    }

    /// Becomes a copy of `other`, reusing this world's buffers (a derived
    /// `clone_from` would allocate).
    pub fn copy_from(&mut self, other: &World) {
        self.bodies.clone_from(&other.bodies);
        self.joints.clone_from(&other.joints);
        self.gravity = other.gravity;
        self.velocity_iterations = other.velocity_iterations;
        self.position_iterations = other.position_iterations;
        self.inv_dt0 = other.inv_dt0;
    }

    /// One `b2World::Step` of length `h` (see the module docs); clears the
    /// bodies' forces.
    pub fn step(&mut self, h: f32) {
        let World { bodies, joints, .. } = self;
        let gravity = self.gravity;
        for b in bodies.iter_mut().filter(|b| b.inv_mass > 0.0) {
            b.v = b.v.add(gravity.add(b.force.scale(b.inv_mass)).scale(h));
        }
        let dt_ratio = self.inv_dt0 * h;
        for j in joints.iter_mut() {
            match j {
                Joint::Revolute(r) => r.init_velocity(bodies, dt_ratio),
                Joint::Prismatic(p) => p.init_velocity(bodies, dt_ratio),
            }
        }
        for _ in 0..self.velocity_iterations {
            for j in joints.iter_mut() {
                match j {
                    Joint::Revolute(r) => r.solve_velocity(bodies),
                    Joint::Prismatic(p) => p.solve_velocity(bodies),
                }
            }
        }
        for b in bodies.iter_mut() {
            let t = b.v.scale(h);
            if t.dot(t) > MAX_TRANSLATION * MAX_TRANSLATION {
                b.v = b.v.scale(MAX_TRANSLATION / t.dot(t).sqrt());
            }
            let r = h * b.w;
            if r * r > MAX_ROTATION * MAX_ROTATION {
                b.w *= MAX_ROTATION / r.abs();
            }
            b.c = b.c.add(b.v.scale(h));
            b.a += h * b.w;
        }
        for _ in 0..self.position_iterations {
            let mut solved = true;
            for j in joints.iter() {
                let ok = match j {
                    Joint::Revolute(r) => r.solve_position(bodies),
                    Joint::Prismatic(p) => p.solve_position(bodies),
                };
                solved &= ok;
            }
            if solved {
                break;
            }
        }
        for b in bodies.iter_mut() {
            b.force = Vec2::default();
        }
        self.inv_dt0 = 1.0 / h;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 1 m rod pinned at one end to a static body, released horizontal.
    fn pendulum() -> World {
        let ground = Body::new(Vec2::default(), 0.0, Vec2::default(), 0.0, 0.0);
        // Rod along +x from the pin: centre of mass 0.5 m out, mass 1.
        let rod = Body::new(Vec2::default(), 0.0, Vec2::new(0.5, 0.0), 1.0, 1.0 / 12.0);
        let bodies = vec![ground, rod];
        let joints = vec![Joint::revolute(&bodies, 0, 1, Vec2::default()).unwrap()];
        World::new(bodies, joints, Vec2::new(0.0, -10.0), 8, 3).unwrap()
    }

    /// Kinetic plus potential energy of the rod.
    fn energy(w: &World) -> f32 {
        let r = &w.bodies[1];
        0.5 * r.v.dot(r.v) + 0.5 / 12.0 * r.w * r.w + 10.0 * r.c.y
    }

    #[test]
    fn the_pin_holds_and_the_pendulum_loses_energy() {
        let mut w = pendulum();
        let e0 = energy(&w);
        let mut lowest = f32::INFINITY;
        for _ in 0..400 {
            w.step(0.05);
            // The rod's frame origin stays at the pin within Box2D's slop.
            let gap = w.bodies[1].origin();
            assert!(gap.dot(gap).sqrt() < LINEAR_SLOP, "pin gap {gap:?}");
            assert_eq!(w.bodies[0].c, Vec2::default(), "the static body moved");
            lowest = lowest.min(w.bodies[1].c.y);
        }
        // It swings down (the centre reaches the bottom of its circle) and,
        // with a velocity-level solver, loses energy.
        assert!(lowest < -0.45, "lowest centre {lowest}");
        assert!(energy(&w) < e0 - 0.1, "energy {e0} -> {}", energy(&w));
    }

    #[test]
    fn bad_joints_are_errors() {
        let w = pendulum();
        assert!(Joint::revolute(&w.bodies, 0, 2, Vec2::default()).is_err());
        assert!(Joint::revolute(&w.bodies, 1, 1, Vec2::default()).is_err());
        let statics = [w.bodies[0], w.bodies[0]];
        assert!(Joint::prismatic(&statics, 0, 1).is_err());
        assert!(Joint::prismatic(&w.bodies, 0, 1).is_ok());
        // A joint made for another world's bodies.
        let three = [w.bodies[0], w.bodies[1], w.bodies[1]];
        let joint = Joint::revolute(&three, 0, 2, Vec2::default()).unwrap();
        assert!(World::new(w.bodies.clone(), vec![joint], Vec2::default(), 8, 3).is_err());
    }
}
