//! The team's observations as padded NumPy arrays: what a Python controller is given.

use gamenav::controller::Observation;
use gamenav::geom::Vec2;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::array;

/// `obs` as a dict of arrays, one row per observation (M rows; K = the most neighbours and
/// L = the most obstacle points any of them senses; shorter rows padded with zeros and
/// masked out):
///
/// - `robot` (M,) int64: whose observation each row is;
/// - `position`, `velocity`, `goal` (M, 2): own state and goal, world frame, m and m/s;
/// - `heading` (M,): radians (NaN for holonomic robots);
/// - `neighbours`, `neighbour_velocities` (M, K, 2) and `neighbour_mask` (M, K) bool;
/// - `obstacles` (M, L, 2), each sensed obstacle's nearest boundary point, and
///   `obstacle_mask` (M, L);
/// - `step` (int) and `sensing_range` (float);
/// - with a LiDAR, `scan` (M, rays): each beam's range (inf: no return), `scan_start` (M,):
///   the first beam's direction, radians, and `scan_step` (float) between beams.
pub fn team_arrays<'py>(py: Python<'py>, obs: &[Observation]) -> PyResult<Bound<'py, PyDict>> {
    let m = obs.len();
    let k = obs.iter().map(|o| o.neighbours.len()).max().unwrap_or(0);
    let l = obs.iter().map(|o| o.obstacles.len()).max().unwrap_or(0);
    let d = PyDict::new(py);
    d.set_item(
        "robot",
        array(py, obs.iter().map(|o| o.robot as i64), &[m])?,
    )?;
    let pair = |f: fn(&Observation) -> Vec2| -> PyResult<Bound<'py, PyAny>> {
        let v: Vec<f64> = obs
            .iter()
            .flat_map(|o| {
                let p = f(o);
                [p.x, p.y]
            })
            .collect();
        array(py, v.into_iter(), &[m, 2])
    };
    d.set_item("position", pair(|o| o.position)?)?;
    d.set_item("velocity", pair(|o| o.velocity)?)?;
    d.set_item("goal", pair(|o| o.goal)?)?;
    d.set_item(
        "heading",
        array(py, obs.iter().map(|o| o.heading.unwrap_or(f64::NAN)), &[m])?,
    )?;
    let padded = |f: fn(&Observation) -> &[Vec2], width: usize| -> PyResult<Bound<'py, PyAny>> {
        let mut v = Vec::with_capacity(m * width * 2);
        for o in obs {
            let pts = f(o);
            for j in 0..width {
                let p = pts.get(j).copied().unwrap_or_else(Vec2::zeros);
                v.extend([p.x, p.y]);
            }
        }
        array(py, v.into_iter(), &[m, width, 2])
    };
    let mask = |f: fn(&Observation) -> usize, width: usize| -> PyResult<Bound<'py, PyAny>> {
        let v: Vec<bool> = obs
            .iter()
            .flat_map(|o| {
                let n = f(o);
                (0..width).map(move |j| j < n)
            })
            .collect();
        array(py, v.into_iter(), &[m, width])
    };
    d.set_item("neighbours", padded(|o| &o.neighbours, k)?)?;
    d.set_item(
        "neighbour_velocities",
        padded(|o| &o.neighbour_velocities, k)?,
    )?;
    d.set_item("neighbour_mask", mask(|o| o.neighbours.len(), k)?)?;
    d.set_item("obstacles", padded(|o| &o.obstacles, l)?)?;
    d.set_item("obstacle_mask", mask(|o| o.obstacles.len(), l)?)?;
    // A LiDAR's scans: (M, rays) ranges (inf: no return), each row's first beam angle.
    let rays = obs.iter().map(|o| o.scan.len()).max().unwrap_or(0);
    if rays > 0 {
        let ranges: Vec<f64> = obs
            .iter()
            .flat_map(|o| (0..rays).map(move |k| o.scan.get(k).copied().unwrap_or(f64::INFINITY)))
            .collect();
        d.set_item("scan", array(py, ranges.into_iter(), &[m, rays])?)?;
        d.set_item(
            "scan_start",
            array(py, obs.iter().map(|o| o.scan_start), &[m])?,
        )?;
        d.set_item("scan_step", obs.first().map_or(0.0, |o| o.scan_step))?;
    }
    d.set_item("step", obs.first().map_or(0, |o| o.step))?;
    d.set_item(
        "sensing_range",
        obs.first().map_or(f64::INFINITY, |o| o.sensing_range),
    )?;
    Ok(d)
}
