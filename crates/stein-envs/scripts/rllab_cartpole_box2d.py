"""rllab's CartpoleSwingupEnv rebuilt in pybox2d, against this crate's reduced model.

rllab (Duan et al. 2016) builds its cart-pole from `cartpole.xml.mako` through its
XML parser: a 1.1547 x 0.8660 cart at density 1 (friction 0.0005), a 0.1 x 1.0
pole from the pivot up (density 1, friction 2e-6, group -1), a static track
(box 100 x 0.1 at y = -0.1), a revolute joint at the cart's top and a prismatic
joint track-cart with no axis given (Box2D's default x axis, anchors at the two
bodies' origins); world gravity is Box2D's default (0, -10), no sleeping, warm
starting on, time step 0.05 with 8 velocity and 3 position iterations. Forces are
applied at the cart's centre. `reset` restores the bodies' initial state, then
moves the cart to (x, its initial height) with velocity (xd, 0) and sets the
pole body's angle and angular velocity, leaving the pole body where it was
built (pivot at x = 0) and its linear velocity at 0.

What it prints (`pip install box2d numpy`, then `python3 rllab_cartpole_box2d.py`):
1. one-step differences between Box2D and the reduced model
   (`src/tasks/cartpole_swingup.rs`) from Box2D's own states under random forces,
   once the reset's first steps are past;
2. how far from upright the pole is at rllab's reset and after the first step,
   where Box2D joins the displaced pole body to the cart (the "snap").

`python3 rllab_cartpole_box2d.py --table FILE [N]` writes instead N (default
20000) states `x,xd,th,thd` that rllab's env is in after the first step from its
reset (zero force in that step), one per line, for stein-envs' `InitialStates`
(used by stein-svpg's `swingup_behaviour` example).

`python3 rllab_cartpole_box2d.py --trajectory FILE` writes
`tests/fixtures/rllab_cartpole_box2d.csv` style rows instead: in one fresh world,
12 episodes of 60 steps, each from rllab's reset at a sampled state, under
random forces; one row per step, `episode,step,x0,xd0,th0,thd0,force,x,xd,th,thd`
(the state rllab's reset set, the force, the observation after the step), for
stein-envs' Box2D solver test (`tests/box2d_cartpole.rs`).
"""
import sys
import numpy as np
import Box2D

CART_W, CART_H = 4.0 / 12 ** 0.5, 3.0 / 12 ** 0.5
DT = 0.05
M, m, L, I, G = 1.0, 0.1, 0.5, 0.1 * (0.1 ** 2 + 1.0) / 12.0, 10.0


def build():
    world = Box2D.b2World(allow_sleeping=False)
    world.warmStarting, world.continuousPhysics, world.subStepping = True, True, False
    cart = world.CreateBody(type=Box2D.b2_dynamicBody)
    cart.position = (0, CART_H / 2)
    cart.CreatePolygonFixture(box=(CART_W / 2, CART_H / 2), density=1, friction=0.0005)
    pole = world.CreateBody(type=Box2D.b2_dynamicBody)
    pole.position = (0, CART_H)
    pole.CreatePolygonFixture(vertices=[(0.05, 0), (0.05, 1), (-0.05, 1), (-0.05, 0)],
                              density=1, friction=0.000002, groupIndex=-1)
    track = world.CreateBody(type=Box2D.b2_staticBody)
    track.position = (0, -0.1)
    track.CreatePolygonFixture(box=(100, 0.1), friction=0.000002, groupIndex=-1)
    world.CreateJoint(type=Box2D.b2RevoluteJoint, bodyA=cart, bodyB=pole, anchor=(0, CART_H))
    world.CreateJoint(type=Box2D.b2PrismaticJoint, bodyA=track, bodyB=cart)
    initial = [(tuple(b.position), b.angle, tuple(b.linearVelocity), b.angularVelocity)
               for b in world.bodies]
    return world, cart, pole, initial


def rllab_reset(world, cart, pole, initial, s):
    for body, (p, a, v, w) in zip(world.bodies, initial):
        body.position, body.angle, body.linearVelocity, body.angularVelocity = p, a, v, w
    x, xd, th, thd = s
    cart.position = (x, cart.position[1])
    cart.linearVelocity = (xd, cart.linearVelocity[1])
    pole.angle, pole.angularVelocity = th, thd


def observe(cart, pole):
    """rllab's observation (x, xd, th, thd): the XML's four `state` entries."""
    return np.array([cart.position[0], cart.linearVelocity[0], pole.angle, pole.angularVelocity])


def box2d_step(world, cart, pole, force):
    force = float(np.clip(force, -10, 10))
    cart.ApplyForce(cart.GetWorldVector((force, 0)), cart.GetWorldPoint((0, 0)), True)
    world.Step(DT, 8, 3)
    return observe(cart, pole)


def reduced_step(s, force):
    """The crate's model: the closed-form accelerations, semi-implicit Euler."""
    x, xd, th, thd = s
    sin, cos = np.sin(th), np.cos(th)
    a11, a12, a22 = M + m, -m * L * cos, m * L * L + I
    b1, b2 = force - m * L * sin * thd * thd, m * G * L * sin
    det = a11 * a22 - a12 * a12
    xdd, thdd = (b1 * a22 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det
    xd, thd = xd + DT * xdd, thd + DT * thdd
    return np.array([x + DT * xd, xd, th + DT * thd, thd])


def from_upright(th):
    return np.abs((np.asarray(th) + np.pi) % (2 * np.pi) - np.pi)


def reset_sample(rng):
    return rng.uniform([-1, -2, np.pi - 1, -3], [1, 2, np.pi + 1, 3])


def main():
    rng = np.random.default_rng(0)
    world, cart, pole, initial = build()
    errors = []
    for _ in range(20):
        rllab_reset(world, cart, pole, initial, reset_sample(rng))
        for t in range(200):
            force = rng.uniform(-10, 10)
            before = observe(cart, pole)
            after = box2d_step(world, cart, pole, force)
            if t >= 5:
                errors.append(np.abs(after - reduced_step(before, force)))
            if abs(after[0]) > 3:
                break
    e = np.array(errors)
    print("1. one-step |Box2D - reduced model| over %d steps (x, xd, th, thd)" % len(e))
    print("   mean", np.array2string(e.mean(0), precision=5))
    print("   max ", np.array2string(e.max(0), precision=5))
    print("   cart body height after the steps: %.4f (built at %.4f)" % (cart.position[1], CART_H / 2))

    at_reset, after_first = [], []
    for _ in range(4000):
        s0 = reset_sample(rng)
        rllab_reset(world, cart, pole, initial, s0)
        after_first.append(box2d_step(world, cart, pole, 0.0)[2])
        at_reset.append(s0[2])
    print("2. pole angle from upright (rad), 4000 resets, zero force in the first step")
    for name, th in [("at rllab's reset", at_reset), ("after Box2D's first step", after_first)]:
        d = from_upright(th)
        q = np.quantile(d, [0, 0.1, 0.5, 0.9, 1])
        print("   %-25s quantiles 0/10/50/90/100%%: %s; above horizontal: %.1f%%; within 1 rad: %.1f%%"
              % (name, np.array2string(q, precision=2), 100 * np.mean(d < np.pi / 2), 100 * np.mean(d < 1)))


def table(path, n):
    rng = np.random.default_rng(12345)
    world, cart, pole, initial = build()
    rows = []
    for _ in range(n):
        s0 = reset_sample(rng)
        # Leave the warm-starting impulses of a few random steps behind, as an
        # earlier episode in the same world would.
        rllab_reset(world, cart, pole, initial, reset_sample(rng))
        for _ in range(int(rng.integers(0, 20))):
            box2d_step(world, cart, pole, rng.uniform(-10, 10))
        rllab_reset(world, cart, pole, initial, s0)
        rows.append(box2d_step(world, cart, pole, 0.0))
    np.savetxt(path, np.array(rows), fmt="%.6f", delimiter=",")


def trajectory(path):
    rng = np.random.default_rng(2024)
    world, cart, pole, initial = build()
    rows = []
    for episode in range(12):
        s0 = reset_sample(rng)
        rllab_reset(world, cart, pole, initial, s0)
        for step in range(60):
            force = float(rng.uniform(-12, 12))  # past the bound too: the env clips
            s = box2d_step(world, cart, pole, force)
            rows.append([episode, step, *s0, force, *s])
    with open(path, "w") as f:
        f.write("episode,step,x0,xd0,th0,thd0,force,x,xd,th,thd\n")
        for r in rows:
            f.write("%d,%d," % (r[0], r[1]) + ",".join(repr(float(v)) for v in r[2:]) + "\n")


if __name__ == "__main__":
    if len(sys.argv) > 2 and sys.argv[1] == "--trajectory":
        trajectory(sys.argv[2])
    elif len(sys.argv) > 2 and sys.argv[1] == "--table":
        table(sys.argv[2], int(sys.argv[3]) if len(sys.argv) > 3 else 20000)
    else:
        main()
