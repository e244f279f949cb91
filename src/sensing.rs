//! Sensing: turns the true state into each robot's [`Observation`].
//!
//! Robot i senses every other robot whose centre is within the sensing distance of its own,
//! and every obstacle whose surface is within that distance, as the obstacle's boundary
//! point nearest to i (what a range sensor returns).

use crate::controller::Observation;
use crate::geom::{Shape, Vec2, pv};

/// A uniform grid over the robots' positions with cells one sensing distance wide: the
/// robots within that distance of a point lie in its cell and the eight around it, so a
/// query costs the same however large the team is at a fixed density.
///
/// The cells are a dense array over the team's bounding box when that box holds at most a
/// few cells per robot (the usual case), and a hash map of the occupied cells otherwise (a
/// team spread thinly over a large area).
pub(crate) struct Grid {
    cell: f64,
    /// Robot indices sorted by cell (then index).
    order: Vec<u32>,
    /// Their positions, in the same order (a query scans them without jumping around).
    points: Vec<Vec2>,
    cells: Cells,
}

enum Cells {
    /// Cell (cx, cy) is entry (cx - x0) + (cy - y0) w; `start[c]..start[c + 1]` its range
    /// of `order`.
    Dense {
        x0: i64,
        y0: i64,
        w: i64,
        h: i64,
        start: Vec<u32>,
    },
    /// The occupied cells' ranges of `order`.
    Hashed(std::collections::HashMap<(i64, i64), (u32, u32), FastHash>),
}

/// A multiply-xorshift hasher for cell keys (the default SipHash costs more than the
/// lookups it serves; the keys are not attacker-controlled).
#[derive(Default, Clone, Copy)]
pub(crate) struct FastHash;

impl std::hash::BuildHasher for FastHash {
    type Hasher = FastHasher;
    fn build_hasher(&self) -> FastHasher {
        FastHasher(0)
    }
}

/// See [`FastHash`].
pub(crate) struct FastHasher(u64);

impl std::hash::Hasher for FastHasher {
    fn finish(&self) -> u64 {
        let z = self.0.wrapping_mul(0x9e37_79b9_7f4a_7c15);
        z ^ (z >> 29)
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }
    fn write_u64(&mut self, x: u64) {
        self.0 = (self.0.rotate_left(23) ^ x).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    }
    fn write_i64(&mut self, x: i64) {
        self.write_u64(x as u64);
    }
}

impl Grid {
    /// Indexes `positions` for queries within `range`.
    pub fn new(positions: &[Vec2], range: f64) -> Self {
        let cell = range.max(1e-9);
        let key = |p: &Vec2| ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64);
        let keys: Vec<(i64, i64)> = positions.iter().map(key).collect();
        let n = positions.len();
        let (mut x0, mut y0, mut x1, mut y1) = (i64::MAX, i64::MAX, i64::MIN, i64::MIN);
        for &(x, y) in &keys {
            x0 = x0.min(x);
            y0 = y0.min(y);
            x1 = x1.max(x);
            y1 = y1.max(y);
        }
        let (w, h) = (
            x1.saturating_sub(x0).saturating_add(1),
            y1.saturating_sub(y0).saturating_add(1),
        );
        if n > 0 && w.checked_mul(h).is_some_and(|c| c <= 4 * n as i64 + 64) {
            // Counting sort by cell: order within a cell stays ascending.
            let index = |&(x, y): &(i64, i64)| ((x - x0) + (y - y0) * w) as usize;
            let mut start = vec![0u32; (w * h) as usize + 1];
            for k in &keys {
                start[index(k) + 1] += 1;
            }
            for c in 1..start.len() {
                start[c] += start[c - 1];
            }
            let mut fill = start.clone();
            let mut order = vec![0u32; n];
            for (i, k) in keys.iter().enumerate() {
                let c = index(k);
                order[fill[c] as usize] = i as u32;
                fill[c] += 1;
            }
            return Self {
                cell,
                points: order.iter().map(|&i| positions[i as usize]).collect(),
                order,
                cells: Cells::Dense {
                    x0,
                    y0,
                    w,
                    h,
                    start,
                },
            };
        }
        let mut order: Vec<u32> = (0..n as u32).collect();
        order.sort_unstable_by_key(|&i| (keys[i as usize], i));
        let mut cells = std::collections::HashMap::with_hasher(FastHash);
        let mut a = 0;
        while a < n {
            let k = keys[order[a] as usize];
            let mut b = a + 1;
            while b < n && keys[order[b] as usize] == k {
                b += 1;
            }
            cells.insert(k, (a as u32, b as u32));
            a = b;
        }
        Self {
            cell,
            points: order.iter().map(|&i| positions[i as usize]).collect(),
            order,
            cells: Cells::Hashed(cells),
        }
    }

    /// Adds to `out` the robots other than `i` in `order[a..b]` within `r2` (squared) of
    /// `p`.
    fn scan(&self, a: usize, b: usize, i: usize, p: Vec2, r2: f64, out: &mut Vec<u32>) {
        for (&j, q) in self.order[a..b].iter().zip(&self.points[a..b]) {
            if (q - p).norm_squared() <= r2 && j as usize != i {
                out.push(j);
            }
        }
    }

    /// Indices of the robots other than `i` within `range` of robot `i`, ascending: the
    /// same list, in the same order, as the all-pairs scan.
    pub fn neighbours(&self, positions: &[Vec2], i: usize, range: f64, out: &mut Vec<u32>) {
        out.clear();
        let p = positions[i];
        let r2 = range * range;
        let (cx, cy) = (
            (p.x / self.cell).floor() as i64,
            (p.y / self.cell).floor() as i64,
        );
        match &self.cells {
            Cells::Dense {
                x0,
                y0,
                w,
                h,
                start,
            } => {
                // The three cells of a row are consecutive in `order`: one range per row.
                let x = cx.saturating_sub(*x0);
                let (xa, xb) = (x.saturating_sub(1).max(0), x.saturating_add(1).min(w - 1));
                if xa <= xb {
                    for dy in -1..=1 {
                        let y = cy.saturating_add(dy).saturating_sub(*y0);
                        if y < 0 || y >= *h {
                            continue;
                        }
                        let (ca, cb) = ((xa + y * w) as usize, (xb + y * w) as usize);
                        self.scan(start[ca] as usize, start[cb + 1] as usize, i, p, r2, out);
                    }
                }
            }
            Cells::Hashed(map) => {
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let k = (cx.saturating_add(dx), cy.saturating_add(dy));
                        if let Some(&(a, b)) = map.get(&k) {
                            self.scan(a as usize, b as usize, i, p, r2, out);
                        }
                    }
                }
            }
        }
        out.sort_unstable();
    }
}

/// Every robot's neighbours within a range, in compressed rows: computed once per frame and
/// shared by the next step's sensing and this frame's connectivity graph.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Neighbours {
    start: Vec<usize>,
    list: Vec<u32>,
}

/// A way to run independent chunks of work: one after another, or shared between threads;
/// the results in chunk order. The simulation's schedules implement it; [`InOrder`] runs
/// everything on the calling thread.
pub(crate) trait Split {
    /// `rows` over chunks covering `0..n` in order, their results in the same order.
    fn rows(
        &mut self,
        n: usize,
        rows: &(dyn Fn(std::ops::Range<usize>) -> NeighbourRows + Sync),
    ) -> Vec<NeighbourRows>;
}

/// [`Split`] on the calling thread, in one chunk.
pub(crate) struct InOrder;

impl Split for InOrder {
    fn rows(
        &mut self,
        n: usize,
        rows: &(dyn Fn(std::ops::Range<usize>) -> NeighbourRows + Sync),
    ) -> Vec<NeighbourRows> {
        vec![rows(0..n)]
    }
}

/// The neighbour lists of a run of consecutive robots (a part of [`Neighbours`]).
pub(crate) struct NeighbourRows {
    list: Vec<u32>,
    lengths: Vec<usize>,
}

impl Neighbours {
    /// The neighbours of every robot within `range`, through a uniform grid of sensing-distance cells, on this thread.
    pub fn new(positions: &[Vec2], range: f64) -> Self {
        Self::build(positions, range, &mut InOrder)
    }

    /// [`Neighbours::new`], the robots' rows computed in the chunks `split` runs.
    pub(crate) fn build(positions: &[Vec2], range: f64, split: &mut impl Split) -> Self {
        let grid = Grid::new(positions, range);
        let n = positions.len();
        let rows = |range_of_robots: std::ops::Range<usize>| {
            let mut list = Vec::with_capacity(range_of_robots.len() * 9);
            let mut lengths = Vec::with_capacity(range_of_robots.len());
            let mut scratch = Vec::new();
            for i in range_of_robots {
                grid.neighbours(positions, i, range, &mut scratch);
                list.extend_from_slice(&scratch);
                lengths.push(scratch.len());
            }
            NeighbourRows { list, lengths }
        };
        let parts = split.rows(n, &rows);
        let mut start = Vec::with_capacity(n + 1);
        start.push(0);
        let mut list = Vec::with_capacity(parts.iter().map(|p| p.list.len()).sum());
        for NeighbourRows { list: l, lengths } in parts {
            for len in lengths {
                start.push(start.last().copied().unwrap_or(0) + len);
            }
            list.extend(l);
        }
        Self { start, list }
    }

    /// The graph of the given rows (robot i's neighbours, ascending), robot by robot.
    pub fn from_rows<R: Iterator<Item = u32>>(rows: impl Iterator<Item = R>) -> Self {
        let mut start = vec![0];
        let mut list = Vec::new();
        for row in rows {
            list.extend(row);
            start.push(list.len());
        }
        Self { start, list }
    }

    /// Robots indexed.
    pub fn len(&self) -> usize {
        self.start.len().saturating_sub(1)
    }

    /// Whether no robot is indexed.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The neighbours of robot `i`, ascending.
    pub fn of(&self, i: usize) -> &[u32] {
        &self.list[self.start[i]..self.start[i + 1]]
    }
}

/// The observation of robot `i`, whose neighbours are `neighbours`; its goal is `goal`, or
/// with per-robot goals `robot_goals[i]` (and its neighbours' goals are passed on).
#[allow(clippy::too_many_arguments)]
pub fn observe(
    positions: &[Vec2],
    velocities: &[Vec2],
    neighbours: &[u32],
    obstacles: &[Shape],
    i: usize,
    goal: Vec2,
    robot_goals: Option<&[Vec2]>,
    sensing_distance: f64,
) -> Observation {
    let mut obs = Observation::default();
    observe_into(
        positions,
        velocities,
        neighbours,
        obstacles,
        &[],
        None,
        i,
        goal,
        robot_goals,
        sensing_distance,
        &mut obs,
    );
    obs
}

/// [`observe`] into `obs`, reusing its allocations (a step senses once per robot), with the
/// obstacles looked up in `index` (when given) instead of all checked: the same observation.
/// `groups` are the obstacles' groups ([`crate::world::World::obstacle_groups`]; empty when
/// each is its own), passed on for the obstacles sensed.
#[doc(hidden)]
#[allow(clippy::too_many_arguments)]
pub fn observe_into(
    positions: &[Vec2],
    velocities: &[Vec2],
    neighbours: &[u32],
    obstacles: &[Shape],
    groups: &[u32],
    index: Option<&ObstacleIndex>,
    i: usize,
    goal: Vec2,
    robot_goals: Option<&[Vec2]>,
    sensing_distance: f64,
    obs: &mut Observation,
) {
    let p = positions[i];
    obs.robot = i;
    obs.sensing_range = sensing_distance;
    obs.position = p;
    obs.velocity = velocities[i];
    obs.goal = robot_goals.map_or(goal, |g| g[i]);
    obs.neighbours.clear();
    obs.neighbours
        .extend(neighbours.iter().map(|&j| positions[j as usize]));
    obs.neighbour_velocities.clear();
    obs.neighbour_velocities
        .extend(neighbours.iter().map(|&j| velocities[j as usize]));
    obs.neighbour_goals.clear();
    if let Some(g) = robot_goals {
        obs.neighbour_goals
            .extend(neighbours.iter().map(|&j| g[j as usize]));
    }
    obs.obstacles.clear();
    obs.obstacle_shapes.clear();
    obs.obstacle_groups.clear();
    let mut sense = |k: usize| {
        let o = &obstacles[k];
        if let Some(q) = o.sensed_point(p, sensing_distance) {
            obs.obstacles.push(q);
            obs.obstacle_shapes.push(o.clone());
            if let Some(&g) = groups.get(k) {
                obs.obstacle_groups.push(g);
            }
        }
    };
    match index {
        Some(index) => {
            index.for_each_candidate(p, |k| sense(k as usize));
        }
        None => (0..obstacles.len()).for_each(sense),
    }
}

/// Perturbs every detection of `obs` (sensed neighbour and obstacle point) in polar
/// coordinates about the robot: its range by Gaussian noise of standard deviation
/// `range_sd` (m, the range kept non-negative) and its bearing by `bearing_sd` (radians);
/// each obstacle's shape moves with its point. Neighbours first, then obstacles, two draws
/// each.
pub fn add_detection_noise(
    obs: &mut Observation,
    range_sd: f64,
    bearing_sd: f64,
    rng: &mut impl rand::Rng,
) {
    use rand_distr::{Distribution, StandardNormal};
    let p = obs.position;
    let mut perturb = |q: Vec2| -> Vec2 {
        let dr: f64 = StandardNormal.sample(rng);
        let db: f64 = StandardNormal.sample(rng);
        let d = q - p;
        let r = (d.norm() + dr * range_sd).max(0.0);
        let b = d.y.atan2(d.x) + db * bearing_sd;
        p + Vec2::new(b.cos(), b.sin()) * r
    };
    for q in obs.neighbours.iter_mut() {
        *q = perturb(*q);
    }
    for (k, q) in obs.obstacles.iter_mut().enumerate() {
        let moved = perturb(*q);
        if let Some(shape) = obs.obstacle_shapes.get_mut(k) {
            *shape = shape.translated(moved - *q);
        }
        *q = moved;
    }
}

/// Perturbs every sensed position of `obs` by Gaussian noise whose standard deviation, per
/// axis, is `noise` times the sensed distance; each sensed obstacle's shape moves with its
/// point; each sensed neighbour velocity gets Gaussian noise of `noise` times its speed per
/// axis (drawn after the positions, so the positions' draws do not depend on it).
pub fn add_noise(obs: &mut Observation, noise: f64, rng: &mut impl rand::Rng) {
    use rand_distr::{Distribution, StandardNormal};
    let p = obs.position;
    let mut gaussian = |sd: f64| {
        let dx: f64 = StandardNormal.sample(rng);
        let dy: f64 = StandardNormal.sample(rng);
        Vec2::new(dx, dy) * sd
    };
    for q in obs.neighbours.iter_mut() {
        *q += gaussian(noise * (*q - p).norm());
    }
    for (k, q) in obs.obstacles.iter_mut().enumerate() {
        let e = gaussian(noise * (*q - p).norm());
        *q += e;
        if let Some(s) = obs.obstacle_shapes.get_mut(k) {
            *s = s.translated(e);
        }
    }
    for v in obs.neighbour_velocities.iter_mut() {
        *v += gaussian(noise * v.norm());
    }
}

/// Number of obstacles from which sensing looks them up in an [`ObstacleIndex`] rather than
/// checking each: from about there, an index is the cheaper (`benches/sensing.rs` measures
/// both; the figures are in PERFORMANCE.md).
#[doc(hidden)]
pub const OBSTACLE_INDEX_FROM: usize = 8;

#[doc(hidden)]
/// The fixed obstacles by place, built once per run: what a robot at a point may sense, in
/// index order. Two structures, chosen by the obstacles' size (`benches/sensing.rs` measures
/// both on the same obstacles; the figures are in PERFORMANCE.md):
/// - a uniform grid of sensing-distance cells, each listing every obstacle whose bounding
///   disk grown by the sensing distance touches it, when every obstacle is small (bounding
///   radius within half the sensing distance): one hash lookup per query, which finds an
///   empty cell at once among small, spread obstacles, where the BVH always descends;
/// - parry's bounding-volume hierarchy over the obstacles' bounding boxes otherwise: a
///   long or large shape (a wall, a map block) enters only the boxes it overlaps where the
///   grid would list it in every cell of its grown bounding disk.
pub struct ObstacleIndex(Index);

/// [`ObstacleIndex`]'s two structures.
enum Index {
    Grid {
        cell: f64,
        cells: std::collections::HashMap<(i64, i64), Vec<u32>, FastHash>,
    },
    Tree {
        bvh: parry2d_f64::partitioning::Bvh,
        sensing_distance: f64,
    },
}

impl ObstacleIndex {
    /// The index sensing uses for `obstacles`: the grid when all are small, else the BVH.
    pub fn new(obstacles: &[Shape], sensing_distance: f64) -> Self {
        if obstacles
            .iter()
            .all(|o| o.bounding_radius() <= sensing_distance / 2.0)
        {
            Self::grid(obstacles, sensing_distance)
        } else {
            Self::tree(obstacles, sensing_distance)
        }
    }

    /// The grid over `obstacles`, whatever their size.
    pub fn grid(obstacles: &[Shape], sensing_distance: f64) -> Self {
        let cell = sensing_distance.max(1e-3);
        let mut cells: std::collections::HashMap<(i64, i64), Vec<u32>, FastHash> =
            Default::default();
        let f = |x: f64| (x / cell).floor() as i64;
        for (k, o) in obstacles.iter().enumerate() {
            // A sensed obstacle's centre is within this of the robot.
            let r = o.bounding_radius() + sensing_distance;
            let c = o.center();
            for cx in f(c.x - r)..=f(c.x + r) {
                for cy in f(c.y - r)..=f(c.y + r) {
                    cells.entry((cx, cy)).or_default().push(k as u32);
                }
            }
        }
        Self(Index::Grid { cell, cells })
    }

    /// Parry's BVH over `obstacles`, whatever their size.
    pub fn tree(obstacles: &[Shape], sensing_distance: f64) -> Self {
        Self(Index::Tree {
            bvh: obstacle_bvh(obstacles),
            sensing_distance,
        })
    }

    /// Whether this is the grid (else the BVH).
    pub fn is_grid(&self) -> bool {
        matches!(self.0, Index::Grid { .. })
    }

    /// Calls `f` with every obstacle a robot at `p` may sense, in index order (the grid:
    /// those listed in p's cell; the BVH: those whose bounding box lies within the sensing
    /// distance of `p` on both axes).
    pub fn for_each_candidate(&self, p: Vec2, mut f: impl FnMut(u32)) {
        match &self.0 {
            Index::Grid { cell, cells } => {
                let key = ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64);
                if let Some(v) = cells.get(&key) {
                    v.iter().for_each(|&k| f(k));
                }
            }
            Index::Tree {
                bvh,
                sensing_distance,
            } => {
                let r = parry2d_f64::math::Vector::splat(*sensing_distance);
                let query = parry2d_f64::bounding_volume::Aabb::new(pv(p) - r, pv(p) + r);
                let mut found: smallvec::SmallVec<[u32; 16]> = bvh.intersect_aabb(&query).collect();
                found.sort_unstable();
                found.into_iter().for_each(f);
            }
        }
    }
}

/// Parry's bounding-volume hierarchy over the obstacles' bounding boxes, leaf k obstacle k
/// (sensing's index, and the line of sight's and the LiDAR's candidates).
pub(crate) fn obstacle_bvh(obstacles: &[Shape]) -> parry2d_f64::partitioning::Bvh {
    use parry2d_f64::bounding_volume::Aabb;
    let boxes: Vec<Aabb> = obstacles
        .iter()
        .map(|o| {
            let (lo, hi) = o.aabb();
            Aabb::new(pv(lo), pv(hi))
        })
        .collect();
    parry2d_f64::partitioning::Bvh::from_leaves(
        parry2d_f64::partitioning::BvhBuildStrategy::Binned,
        &boxes,
    )
}

/// Indices of the robots within sensing distance of each robot, by all-pairs scan: the
/// reference the grid is tested against.
pub fn neighbour_lists(positions: &[Vec2], sensing_distance: f64) -> Vec<Vec<usize>> {
    let s2 = sensing_distance * sensing_distance;
    (0..positions.len())
        .map(|i| {
            (0..positions.len())
                .filter(|&j| j != i && (positions[j] - positions[i]).norm_squared() <= s2)
                .collect()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn obstacle_index_gives_the_same_observations_as_checking_every_obstacle() {
        use crate::geom::v2;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut sensed = 0;
        for trial in 0..20 {
            let range = rng.random_range(0.5..5.0);
            let obstacles: Vec<Shape> = (0..60)
                .map(|k| {
                    let center = v2(rng.random_range(-30.0..30.0), rng.random_range(-30.0..30.0));
                    if k % 3 == 0 {
                        Shape::Rect {
                            center,
                            half_extents: v2(
                                rng.random_range(0.1..6.0),
                                rng.random_range(0.1..2.0),
                            ),
                            angle: rng.random_range(0.0..3.0),
                        }
                    } else if k % 3 == 1 {
                        // Long walls at any angle, and triangles.
                        let t: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                        let b = center + v2(t.cos(), t.sin()) * rng.random_range(0.5..12.0);
                        if k % 2 == 0 {
                            Shape::Wall {
                                a: center,
                                b,
                                half_thickness: rng.random_range(0.02..0.3),
                            }
                        } else {
                            Shape::Polygon {
                                points: vec![center, b, center + v2(-(b - center).y, 0.5)],
                            }
                        }
                    } else {
                        Shape::Disk {
                            center,
                            radius: rng.random_range(0.05..1.0),
                        }
                    }
                })
                .collect();
            for index in [
                ObstacleIndex::grid(&obstacles, range),
                ObstacleIndex::tree(&obstacles, range),
            ] {
                let positions: Vec<Vec2> = (0..300)
                    .map(|_| v2(rng.random_range(-40.0..40.0), rng.random_range(-40.0..40.0)))
                    .collect();
                let velocities = vec![Vec2::zeros(); positions.len()];
                for i in 0..positions.len() {
                    let all = observe(
                        &positions,
                        &velocities,
                        &[],
                        &obstacles,
                        i,
                        Vec2::zeros(),
                        None,
                        range,
                    );
                    let mut looked_up = Observation::default();
                    observe_into(
                        &positions,
                        &velocities,
                        &[],
                        &obstacles,
                        &[],
                        Some(&index),
                        i,
                        Vec2::zeros(),
                        None,
                        range,
                        &mut looked_up,
                    );
                    assert_eq!(
                        all.obstacles, looked_up.obstacles,
                        "trial {trial}, robot {i}"
                    );
                    assert_eq!(all.obstacle_shapes, looked_up.obstacle_shapes);
                    sensed += all.obstacles.len();
                }
            }
        }
        // The worlds are dense enough that robots do sense obstacles.
        assert!(sensed > 1000, "{sensed}");
    }

    #[test]
    fn the_index_is_a_grid_for_small_obstacles_and_a_tree_for_large_ones() {
        use crate::geom::v2;
        let disks: Vec<Shape> = (0..20)
            .map(|k| Shape::Disk {
                center: v2(k as f64, 0.0),
                radius: 0.2,
            })
            .collect();
        assert!(ObstacleIndex::new(&disks, 2.0).is_grid());
        let mut with_wall = disks.clone();
        with_wall.push(Shape::Wall {
            a: v2(0.0, 1.0),
            b: v2(5.0, 1.0),
            half_thickness: 0.05,
        });
        assert!(!ObstacleIndex::new(&with_wall, 2.0).is_grid());
    }

    #[test]
    fn grid_neighbours_equal_the_all_pairs_answer() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for case in 0..40 {
            let n = rng.random_range(1..3000);
            let extent = rng.random_range(1.0..60.0);
            let range = rng.random_range(0.5..8.0);
            let positions: Vec<Vec2> = (0..n)
                .map(|_| {
                    Vec2::new(
                        rng.random_range(-extent..extent),
                        rng.random_range(-extent..extent),
                    )
                })
                .collect();
            // Now and then a team spread so thinly that the grid hashes its cells.
            let spread = case % 5 == 4;
            let positions: Vec<Vec2> = if spread {
                positions.iter().map(|p| p * 40.0).collect()
            } else {
                positions
            };
            let grid = Neighbours::new(&positions, range);
            let all = neighbour_lists(&positions, range);
            for (i, want) in all.iter().enumerate() {
                let got: Vec<usize> = grid.of(i).iter().map(|&j| j as usize).collect();
                assert_eq!(&got, want, "case {case}, robot {i}");
            }
        }
    }
}
