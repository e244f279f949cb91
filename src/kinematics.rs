//! How a robot's drive turns a velocity target into motion: holonomic (any direction at
//! once, today's robots) or differential drive (two wheels on one axle: no sideways motion,
//! bounded wheel speeds and accelerations).
//!
//! Plain geometry, no rapier: [`crate::physics`] applies it every physics step. The
//! controllers do not change: every method still outputs a velocity target, and for a
//! differential-drive robot the **tracking law** here turns it into wheel speeds.
//!
//! # The tracking law: feedback linearisation about a point ahead of the axle
//!
//! The standard way to make a unicycle follow a planar velocity (Oriolo, De Luca and
//! Vendittelli 2002; the "offset point" of the multi-robot literature): the point
//! P = c + l h a distance l ahead of the axle centre c along the heading h moves at
//! dP/dt = v h + l omega n (n the left normal), which any planar velocity u can be: v = u.h,
//! omega = u.n / l. So the controller's velocity target u is given to P, exactly, while the
//! wheels allow it. Why this law rather than turn-then-go: it is smooth (no switching
//! threshold), it needs no gain beyond l, and it bounds how far the body strays from the
//! holonomic motion the controller planned: the centre is P - l h, so it lies within
//! l |h(t) - h(0)| of the planned path (see [`orca_margin`]).
//!
//! Two additions, both documented in docs/world-schema.md:
//!
//! - **Forward only** (the default, `reverse: false`): where u points behind the robot
//!   (u.h < 0) it does not back up but turns in place towards u, at the rate that moves P
//!   at |u| (to the left when u is straight behind). With `reverse: true` it backs up
//!   instead, tracking the point l *behind* the axle (v = u.h, omega = -u.n / l): the point
//!   on the side it moves to, since tracking the one ahead while reversing leaves the
//!   heading unstable (the law's zero dynamics; the robot would spin round at its goal).
//! - **Wheel speeds**: v and omega give the wheel speeds v -+ omega b / 2 (b the wheel
//!   base); where one exceeds the limit both are scaled down together, which keeps the
//!   path's curvature and slows the robot along it.
//!
//! The wheel acceleration limit, the no-slip constraint and the tyres' grip act in the
//! physics step ([`crate::physics`]).

use crate::geom::{Vec2, v2};

/// A differential-drive robot's drive, validated (SI units, radians).
#[derive(Clone, Debug, PartialEq)]
pub struct DiffDrive {
    /// Distance between the wheels, m.
    pub wheel_base: f64,
    /// Largest wheel (rim) speed, m/s.
    pub max_wheel_speed: f64,
    /// Largest change of a wheel's speed, m/s^2.
    pub max_wheel_acceleration: f64,
    /// Distance l of the tracked point ahead of the axle centre, m.
    pub lookahead: f64,
    /// Whether the robot may back up towards a target behind it (otherwise it turns in
    /// place).
    pub reverse: bool,
    /// Every robot's initial heading.
    pub heading: Heading,
}

/// The robots' initial headings.
#[derive(Clone, Debug, PartialEq)]
pub enum Heading {
    /// Each robot faces its own goal (the team's, or its own) at the start.
    TowardsGoal,
    /// Every robot faces this way, radians from +x, counter-clockwise.
    Angle(f64),
    /// One heading per robot, radians.
    PerRobot(Vec<f64>),
}

/// How a robot moves.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum Kinematics {
    /// Any direction at once: the velocity target is the body's (today's robots).
    #[default]
    Holonomic,
    /// Two wheels on one axle through the disk's centre.
    DifferentialDrive(DiffDrive),
}

impl Kinematics {
    /// The differential drive, if the robots have one.
    pub fn differential(&self) -> Option<&DiffDrive> {
        match self {
            Kinematics::Holonomic => None,
            Kinematics::DifferentialDrive(d) => Some(d),
        }
    }
}

/// The unit heading vector of angle `theta`.
pub fn heading_vector(theta: f64) -> Vec2 {
    v2(theta.cos(), theta.sin())
}

impl DiffDrive {
    /// The forward speed v (m/s) and turn rate omega (rad/s) by which the point ahead moves
    /// at the velocity target `u` from heading `theta`, within the wheel speed limit (see
    /// the module's documentation).
    pub fn track(&self, u: Vec2, theta: f64) -> (f64, f64) {
        let h = heading_vector(theta);
        let n = v2(-h.y, h.x);
        let l = self.lookahead;
        let along = u.dot(&h);
        let lateral = u.dot(&n);
        let (v, omega) = if along >= 0.0 {
            (along, lateral / l)
        } else if self.reverse {
            // Backing up, the tracked point is the one l behind the axle, on the side the
            // robot moves to: tracking the one ahead would leave the heading unstable
            // (it diverges as the robot slows at its goal).
            (along, -lateral / l)
        } else {
            let side = if lateral >= 0.0 { 1.0 } else { -1.0 };
            (0.0, side * u.norm() / l)
        };
        self.within_wheel_limits(v, omega)
    }

    /// (v, omega) scaled down together so that neither wheel exceeds its speed limit.
    pub fn within_wheel_limits(&self, v: f64, omega: f64) -> (f64, f64) {
        let [left, right] = self.wheels(v, omega);
        let fastest = left.abs().max(right.abs());
        if fastest > self.max_wheel_speed {
            let s = self.max_wheel_speed / fastest;
            (v * s, omega * s)
        } else {
            (v, omega)
        }
    }

    /// The wheel speeds [left, right] of forward speed v and turn rate omega, m/s.
    pub fn wheels(&self, v: f64, omega: f64) -> [f64; 2] {
        let half = omega * self.wheel_base / 2.0;
        [v - half, v + half]
    }

    /// The forward speed and turn rate of the wheel speeds [left, right].
    pub fn unicycle(&self, [left, right]: [f64; 2]) -> (f64, f64) {
        ((left + right) / 2.0, (right - left) / self.wheel_base)
    }

    /// The fastest turn the wheels allow, rad/s (one wheel forward, the other back at full
    /// speed).
    pub fn max_turn_rate(&self) -> f64 {
        2.0 * self.max_wheel_speed / self.wheel_base
    }
}

/// The margin ORCA's agent radius gets for a differential-drive robot, m: how far the
/// body's centre can stray from the holonomic path ORCA plans for it within one control
/// period `control_period`, which ORCA re-plans after.
///
/// The tracked point follows ORCA's velocity (while the wheels allow it) and the centre
/// lies l behind it, so the centre strays l |h(t) - h(0)| <= l min(2, turn) for a heading
/// change `turn`, at most the fastest turn rate times the period. This is the
/// effective-radius margin of the non-holonomic ORCA literature (Alonso-Mora et al. 2010:
/// the radius grows by the tracking error the law guarantees).
pub fn orca_margin(drive: &DiffDrive, control_period: f64) -> f64 {
    drive.lookahead * (drive.max_turn_rate() * control_period).min(2.0)
}

/// The angle of `theta` in (-pi, pi].
pub fn wrap(theta: f64) -> f64 {
    let t = theta.rem_euclid(std::f64::consts::TAU);
    if t > std::f64::consts::PI {
        t - std::f64::consts::TAU
    } else {
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn drive() -> DiffDrive {
        DiffDrive {
            wheel_base: 0.4,
            max_wheel_speed: 1.0,
            max_wheel_acceleration: 3.0,
            lookahead: 0.1,
            reverse: false,
            heading: Heading::TowardsGoal,
        }
    }

    #[test]
    fn the_point_ahead_moves_at_the_target_velocity() {
        let d = drive();
        for (u, theta) in [
            (v2(0.3, 0.1), 0.2),
            (v2(-0.05, 0.2), 1.0),
            (v2(0.0, 0.0), -2.0),
        ] {
            let (v, omega) = d.track(u, theta);
            let h = heading_vector(theta);
            let n = v2(-h.y, h.x);
            let p_dot = h * v + n * (d.lookahead * omega);
            assert!((p_dot - u).norm() < 1e-12, "{u:?} {theta}: {p_dot:?}");
        }
    }

    #[test]
    fn a_target_behind_turns_the_robot_in_place_unless_it_may_reverse() {
        let d = drive();
        let (v, omega) = d.track(v2(-0.5, 0.0), 0.0);
        assert_eq!(v, 0.0);
        assert!(omega > 0.0);
        let (v, omega) = d.track(v2(-0.5, -0.01), 0.0);
        assert_eq!(v, 0.0);
        assert!(omega < 0.0, "turns the short way: {omega}");
        let back = DiffDrive { reverse: true, ..d };
        let (v, omega) = back.track(v2(-0.5, 0.0), 0.0);
        assert_eq!((v, omega), (-0.5, 0.0));
        // Backing up, the point behind the axle moves at the target velocity.
        let (u, theta) = (v2(-0.3, 0.1), 0.4);
        let (v, omega) = back.track(u, theta);
        let h = heading_vector(theta);
        let n = v2(-h.y, h.x);
        assert!((h * v - n * (back.lookahead * omega) - u).norm() < 1e-12);
    }

    #[test]
    fn wheel_speeds_stay_within_their_limit_and_keep_the_curvature() {
        let d = drive();
        let (v0, w0) = (0.9, 4.0);
        let (v, omega) = d.within_wheel_limits(v0, w0);
        let [l, r] = d.wheels(v, omega);
        assert!(l.abs().max(r.abs()) <= d.max_wheel_speed * (1.0 + 1e-12));
        assert!((omega / v - w0 / v0).abs() < 1e-12);
        let (v, omega) = d.unicycle(d.wheels(0.3, 0.7));
        assert!((v - 0.3).abs() < 1e-15 && (omega - 0.7).abs() < 1e-12);
    }

    #[test]
    fn angles_wrap_into_the_half_open_interval() {
        assert!((wrap(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap(-0.5) + 0.5).abs() < 1e-15);
        assert!((wrap(7.0) - (7.0 - std::f64::consts::TAU)).abs() < 1e-12);
    }
}
