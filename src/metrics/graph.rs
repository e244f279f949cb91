//! The neighbour lists as a graph: degrees and connectedness.

use crate::sensing::Neighbours;

/// The neighbour lists as the sensing graph.
impl Neighbours {
    pub(super) fn degree(&self, i: usize) -> f64 {
        self.of(i).len() as f64
    }

    pub(super) fn connected(&self) -> bool {
        let n = self.len();
        let mut seen = vec![false; n];
        let mut stack = vec![0usize];
        seen[0] = true;
        let mut count = 1;
        while let Some(i) = stack.pop() {
            for &j in self.of(i) {
                if !seen[j as usize] {
                    seen[j as usize] = true;
                    count += 1;
                    stack.push(j as usize);
                }
            }
        }
        count == n
    }
}
