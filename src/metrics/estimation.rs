//! How wrong each robot's estimates of its neighbours were: the paper's claim that robots
//! can estimate their neighbours' strategies without communicating, measured.
//!
//! At step t robot i decides on frame t and reports, with its decision, the strategy it
//! estimated for each neighbour it sensed ([`crate::controller::Diagnostics::estimates`]).
//! After the step the simulator knows what each neighbour j really chose (its decision's
//! strategy) and where it really went (frame t + 1): the two errors of every pair (i, j).

use crate::controller::Decision;
use crate::geom::Vec2;
use crate::sensing::Neighbours;

/// Robot `robot`'s estimate of sensed neighbour `neighbour` at one step, against what the
/// neighbour did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EstimateError {
    /// The robot that estimated.
    pub robot: u32,
    /// The neighbour it estimated.
    pub neighbour: u32,
    /// |estimated strategy - the strategy the neighbour chose|, m.
    pub strategy: f64,
    /// |estimated strategy - the neighbour's position after the step|, m: the strategy
    /// error plus the neighbour's actuation lag and whatever the contacts did to it.
    pub position: f64,
}

/// Every pair's error at one step, into `out` (grouped by robot, ascending): `decisions`
/// were made on a frame whose sensing graph is `sensed` (the robots' neighbours in the order
/// their observations listed them), and led to `positions`. A robot whose decision reports
/// no estimates, or a number of them other than its sensed neighbours, adds nothing; so
/// does a neighbour whose decision chose no strategy.
pub fn estimate_errors(
    decisions: &[Decision],
    sensed: &Neighbours,
    positions: &[Vec2],
    out: &mut Vec<EstimateError>,
) {
    out.clear();
    if decisions.len() != positions.len() {
        return;
    }
    for (i, d) in decisions.iter().enumerate() {
        let Some(estimates) = d.report.as_deref().and_then(|r| r.estimates()) else {
            continue;
        };
        let row = sensed.of(i);
        if estimates.len() != row.len() {
            continue;
        }
        for (&j, e) in row.iter().zip(estimates) {
            let Some(chosen) = decisions[j as usize].strategy else {
                continue;
            };
            out.push(EstimateError {
                robot: i as u32,
                neighbour: j,
                strategy: (e - chosen).norm(),
                position: (e - positions[j as usize]).norm(),
            });
        }
    }
}

/// The errors of robot `robot`'s estimates among `errors` (grouped by robot, ascending, as
/// [`estimate_errors`] writes them).
pub fn of_robot(errors: &[EstimateError], robot: u32) -> &[EstimateError] {
    let start = errors.partition_point(|e| e.robot < robot);
    let end = start + errors[start..].partition_point(|e| e.robot == robot);
    &errors[start..end]
}

/// Mean and max over a frame's pairs of both errors.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EstimationStats {
    /// Pairs (robot, sensed neighbour) with an estimate.
    pub pairs: u64,
    /// Mean strategy error, m.
    pub strategy_mean: f64,
    /// Largest strategy error, m.
    pub strategy_max: f64,
    /// Mean position error, m.
    pub position_mean: f64,
    /// Largest position error, m.
    pub position_max: f64,
}

impl EstimationStats {
    /// The stats of `errors`, or `None` when there are none.
    pub fn of(errors: &[EstimateError]) -> Option<Self> {
        if errors.is_empty() {
            return None;
        }
        let mut s = Self {
            pairs: errors.len() as u64,
            ..Self::default()
        };
        for e in errors {
            s.strategy_mean += e.strategy;
            s.strategy_max = s.strategy_max.max(e.strategy);
            s.position_mean += e.position;
            s.position_max = s.position_max.max(e.position);
        }
        s.strategy_mean /= errors.len() as f64;
        s.position_mean /= errors.len() as f64;
        Some(s)
    }
}
