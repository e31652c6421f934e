//! Graph facts of a map: shortest action counts between nodes and which (start, goal) pairs an
//! episode can use.

use super::{Map, Target};

/// All-pairs shortest paths in actions; `None` where the goal cannot be reached.
#[derive(Clone, Debug, PartialEq)]
pub struct Distances {
    n: usize,
    d: Vec<Option<u32>>,
}

impl Distances {
    /// Breadth-first search from every node (maps have tens to thousands of nodes).
    pub fn of(map: &Map) -> Distances {
        let n = map.len();
        let mut d = vec![None; n * n];
        let mut queue = std::collections::VecDeque::new();
        for s in 0..n {
            d[s * n + s] = Some(0);
            queue.clear();
            queue.push_back(s);
            while let Some(u) = queue.pop_front() {
                let du = d[s * n + u].unwrap_or(0);
                for t in map.nodes[u].next {
                    if let Target::Node(v) = t {
                        if d[s * n + v].is_none() {
                            d[s * n + v] = Some(du + 1);
                            queue.push_back(v);
                        }
                    }
                }
            }
        }
        Distances { n, d }
    }

    pub fn get(&self, start: usize, goal: usize) -> Option<u32> {
        self.d[start * self.n + goal]
    }

    /// Ordered pairs (start ≠ goal) whose goal can be reached: the ones episodes are drawn from.
    pub fn reachable_pairs(&self) -> Vec<(u32, u32)> {
        let mut v = Vec::new();
        for s in 0..self.n {
            for g in 0..self.n {
                if s != g && self.get(s, g).is_some() {
                    v.push((s as u32, g as u32));
                }
            }
        }
        v
    }

    /// Number of ordered pairs (start ≠ goal) left out because the goal cannot be reached.
    pub fn unreachable_pairs(&self) -> usize {
        self.n * (self.n - 1) - self.reachable_pairs().len()
    }

    /// `hist[k]` = number of reachable ordered pairs whose shortest path takes k actions.
    pub fn histogram(&self) -> Vec<usize> {
        let mut h = Vec::new();
        for (s, g) in self.reachable_pairs() {
            let k = self.get(s as usize, g as usize).unwrap_or(0) as usize;
            if h.len() <= k {
                h.resize(k + 1, 0);
            }
            h[k] += 1;
        }
        h
    }
}
