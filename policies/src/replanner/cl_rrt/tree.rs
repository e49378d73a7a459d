//! The tree of CL-RRT*: its nodes are reference points, and each edge is the vehicle's
//! closed-loop response ([`super::closed_loop`]) to a reference that moves from the parent's
//! reference point to the node's at the cruise speed. A node keeps the state the vehicle reaches
//! when its reference arrives; its cost is the length of the closed-loop path from the root.
//!
//! RRT*'s two steps (Karaman and Frazzoli, 2011, Alg. 6) act on these closed-loop edges: a new
//! node takes, among the nodes near it, the parent whose feasible edge gives it the least cost;
//! then each near node whose cost would fall is rewired through the new node, if the whole
//! subtree below it, propagated again from its new state, stays feasible (a closed-loop edge's
//! end depends on where it starts, so a rewired node's descendants move too).

use super::closed_loop::{
    Breach, EdgeCheck, Path, Reference, State, TrackingLaw, Until, propagate,
};
use knotfly_envs::bspline::{Point, SplineError};

/// One reference point and what the vehicle does to reach it.
#[derive(Debug, Clone, PartialEq)]
pub struct Node {
    pub reference: Point,
    /// When the reference arrives at `reference`, seconds of the plan.
    pub reference_s: f64,
    pub parent: Option<usize>,
    pub children: Vec<usize>,
    /// The closed-loop path from the parent's state to this node's (the root's: its state
    /// alone).
    pub edge: Path,
    /// Length of the closed-loop path from the root, metres.
    pub cost: f64,
}

impl Node {
    /// The vehicle's state when the reference arrives.
    pub fn state(&self) -> &State {
        self.edge.end()
    }
}

/// How edges are grown and checked.
#[derive(Debug, Clone)]
pub struct Growth<'a> {
    pub law: &'a TrackingLaw,
    pub check: &'a EdgeCheck,
    /// The pace the reference keeps: it arrives at a point when the current plan passes the
    /// point's projection on the line `pace.0` + s `pace.1` (s the time after `pace.2`,
    /// `pace.1` the plan's velocity there), so that a branch stays on the plan's time and its
    /// rejoin has no lag to make up.
    pub pace: (Point, Point, f64),
    /// The reference's slowest and fastest speeds, m/s.
    pub speeds: (f64, f64),
    /// No edge may end after this, seconds.
    pub deadline_s: f64,
}

impl Growth<'_> {
    /// The closed-loop edge from `state` (whose reference is at `from` at `from_s`) to the
    /// reference point `to`, and the time its reference arrives.
    pub fn edge(
        &self,
        state: &State,
        from: Point,
        from_s: f64,
        to: Point,
    ) -> Result<Result<(Path, f64), Breach>, SplineError> {
        let gap = to - from;
        let length = gap.norm();
        if length < 1e-9 {
            return Ok(Err(Breach::Deadline));
        }
        let (origin, velocity, origin_s) = self.pace;
        let paced = origin_s + (to - origin).dot(&velocity) / velocity.norm_squared();
        let (slowest, fastest) = self.speeds;
        let arrival = paced.clamp(from_s + length / fastest, from_s + length / slowest);
        if arrival > self.deadline_s {
            return Ok(Err(Breach::Deadline));
        }
        let mut reference = Reference::Segment {
            from,
            velocity: gap / (arrival - from_s),
            start_s: from_s,
        };
        let path = propagate(
            self.law,
            self.check,
            state,
            &mut reference,
            Until::Time(arrival),
            self.deadline_s,
        )?;
        Ok(path.map(|p| (p, arrival)))
    }
}

/// The tree, its root first.
#[derive(Debug, Clone, PartialEq)]
pub struct Tree {
    pub nodes: Vec<Node>,
}

impl Tree {
    /// A tree of one node: the vehicle at `root` with its reference there.
    pub fn new(root: State) -> Self {
        Self {
            nodes: vec![Node {
                reference: root.p,
                reference_s: root.t,
                parent: None,
                children: Vec::new(),
                edge: Path {
                    states: vec![root],
                    length_m: 0.0,
                },
                cost: 0.0,
            }],
        }
    }

    /// The node whose reference point is nearest `point` among those flying toward it (a
    /// vehicle held inside a speed band cannot turn back); `None` when none is.
    pub fn nearest(&self, point: Point) -> Option<usize> {
        self.nodes
            .iter()
            .enumerate()
            .filter(|(_, n)| n.state().v.dot(&(point - n.reference)) > 0.0)
            .min_by(|(_, a), (_, b)| {
                let (da, db) = (
                    (a.reference - point).norm_squared(),
                    (b.reference - point).norm_squared(),
                );
                da.total_cmp(&db)
            })
            .map(|(i, _)| i)
    }

    /// The nodes whose reference points lie within `radius` of `point`, in index order.
    pub fn near(&self, point: Point, radius: f64) -> Vec<usize> {
        let r2 = radius * radius;
        (0..self.nodes.len())
            .filter(|&i| (self.nodes[i].reference - point).norm_squared() <= r2)
            .collect()
    }

    /// Adds the node `point` under the parent among `candidates` whose feasible edge costs
    /// least (the first of equals); `None` when no candidate's edge is feasible.
    pub fn add_best(
        &mut self,
        growth: &Growth<'_>,
        point: Point,
        candidates: &[usize],
    ) -> Result<Option<usize>, SplineError> {
        let mut best: Option<(usize, Path, f64, f64)> = None;
        for &c in candidates {
            let parent = &self.nodes[c];
            let Ok((path, arrival)) =
                growth.edge(parent.state(), parent.reference, parent.reference_s, point)?
            else {
                continue;
            };
            let cost = parent.cost + path.length_m;
            if best.as_ref().is_none_or(|b| cost < b.3) {
                best = Some((c, path, arrival, cost));
            }
        }
        let Some((parent, edge, reference_s, cost)) = best else {
            return Ok(None);
        };
        let index = self.nodes.len();
        self.nodes.push(Node {
            reference: point,
            reference_s,
            parent: Some(parent),
            children: Vec::new(),
            edge,
            cost,
        });
        self.nodes[parent].children.push(index);
        Ok(Some(index))
    }

    /// Whether `ancestor` lies on the path from the root to `node` (`node` itself included).
    pub fn is_ancestor(&self, ancestor: usize, node: usize) -> bool {
        let mut at = Some(node);
        while let Some(i) = at {
            if i == ancestor {
                return true;
            }
            at = self.nodes[i].parent;
        }
        false
    }

    /// RRT*'s rewiring around the new node `new`: each node of `near` (not an ancestor of
    /// `new`) whose cost falls through `new` takes `new` as its parent, if its whole subtree,
    /// propagated again, stays feasible. Returns the nodes rewired.
    pub fn rewire(
        &mut self,
        growth: &Growth<'_>,
        new: usize,
        near: &[usize],
    ) -> Result<Vec<usize>, SplineError> {
        let mut rewired = Vec::new();
        for &x in near {
            if self.is_ancestor(x, new) {
                continue;
            }
            let via =
                self.nodes[new].cost + (self.nodes[x].reference - self.nodes[new].reference).norm();
            if via >= self.nodes[x].cost {
                continue;
            }
            if let Some(moved) = self.repropagated(growth, new, x)?
                && moved[0].2 < self.nodes[x].cost
            {
                self.reattach(new, x, moved);
                rewired.push(x);
            }
        }
        Ok(rewired)
    }

    /// The subtree of `x` propagated again with `x` hung under `parent`, breadth first, as
    /// (node, edge, reference time, cost); `None` when some edge is no longer feasible.
    #[allow(clippy::type_complexity)]
    fn repropagated(
        &self,
        growth: &Growth<'_>,
        parent: usize,
        x: usize,
    ) -> Result<Option<Vec<(usize, Path, f64, f64)>>, SplineError> {
        let mut out: Vec<(usize, Path, f64, f64)> = Vec::new();
        // (node, its new parent's state, reference, reference time, cost)
        let p = &self.nodes[parent];
        let mut queue = vec![(x, *p.state(), p.reference, p.reference_s, p.cost)];
        let mut next = 0;
        while next < queue.len() {
            let (node, state, from, from_s, cost) = queue[next];
            next += 1;
            let target = self.nodes[node].reference;
            let Ok((path, arrival)) = growth.edge(&state, from, from_s, target)? else {
                return Ok(None);
            };
            let total = cost + path.length_m;
            let end = *path.end();
            for &child in &self.nodes[node].children {
                queue.push((child, end, target, arrival, total));
            }
            out.push((node, path, arrival, total));
        }
        Ok(Some(out))
    }

    fn reattach(&mut self, parent: usize, x: usize, moved: Vec<(usize, Path, f64, f64)>) {
        if let Some(old) = self.nodes[x].parent {
            self.nodes[old].children.retain(|&c| c != x);
        }
        self.nodes[x].parent = Some(parent);
        self.nodes[parent].children.push(x);
        for (node, edge, reference_s, cost) in moved {
            let n = &mut self.nodes[node];
            n.edge = edge;
            n.reference_s = reference_s;
            n.cost = cost;
        }
    }

    /// The closed-loop path from the root to `node`, one state per step (where two edges meet,
    /// the later edge's start, which holds the jerk flown next).
    pub fn path_to(&self, node: usize) -> Vec<State> {
        let mut chain = Vec::new();
        let mut at = Some(node);
        while let Some(i) = at {
            chain.push(i);
            at = self.nodes[i].parent;
        }
        let mut states: Vec<State> = Vec::new();
        for &i in chain.iter().rev() {
            states.pop();
            states.extend_from_slice(&self.nodes[i].edge.states);
        }
        states
    }
}
