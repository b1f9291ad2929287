//! Finishing (thesis §6.4): crack tips left inside the surface keep cracking until they reach
//! the outline or another crack — the tips of cracks, and the tips that intersections make:
//! two crack edges meeting below θ_f (`finish_angle`, Fig. 6.8).

use super::Simulation;
use super::{crack_node_towards, Event};
use crate::error::Error;
use crate::math::{add, cross, dot, max_eigenpair, norm, normalize, scale, sub};
use crate::mesh::{prev, vertex_normal, CrackTag, NONE};
use std::time::Instant;

/// How many crack edges back from a tip count as its own crack (never a target to end on).
const OWN_HOPS: usize = 6;
/// Only a crack or outline point within 60° of straight on is turned to (cosine): a finishing
/// crack bends towards a crack ahead or beside it and meets it, but never turns back onto its
/// own crack or hooks round.
const AHEAD_COS: f64 = 0.5;

impl Simulation {
    /// True if v is a crack tip inside the surface: its one fan is bounded by the two sides
    /// of a single crack edge.
    pub fn is_tip(&self, v: u32) -> bool {
        let h = self.mesh.out_halfedge(v);
        let m = self.mesh.mate(h);
        self.mesh.is_boundary(h) && m != NONE && self.mesh.head(m) == v
    }

    /// The two crack edges bounding v's fan, as the vectors from v to the vertices they run
    /// to (each read in its own face's corners: a periodic mesh places a vertex differently
    /// across a seam), when v's origin has exactly two crack edges: v sits inside one crack
    /// line (or where two met).
    fn crack_pair(&self, v: u32) -> Option<([f64; 3], [f64; 3])> {
        let first = self.mesh.out_halfedge(v);
        if !self.mesh.is_boundary(first) || !self.mesh.is_crack(first) || self.is_tip(v) {
            return None;
        }
        let last = prev(self.mesh.outgoing(v).last()?);
        if !self.mesh.is_crack(last) || self.mesh.crack_degree(v) != 2 {
            return None;
        }
        // first runs v → a, last runs b → v.
        Some((
            self.mesh.edge_vector(first),
            scale(&self.mesh.edge_vector(last), -1.0),
        ))
    }

    /// True if v is the tip an intersection made (§6.4, Fig. 6.8): its origin has two crack
    /// edges meeting at less than θ_f (`finish_angle`), two cracks that ran into each other
    /// rather than one crack going on, and v is the copy on the open side of that angle (its
    /// fan turns through more than 180°), where the crack is continued.
    pub fn is_intersection_tip(&self, v: u32) -> bool {
        let Some((ea, eb)) = self.crack_pair(v) else {
            return false;
        };
        let (ua, ub) = (normalize(&ea), normalize(&eb));
        if dot(&ua, &ub) <= self.params.finish_angle.to_radians().cos() {
            return false; // the edges meet at θ_f or more: one crack going on
        }
        let turn: f64 = self
            .mesh
            .outgoing(v)
            .map(|h| {
                // The fan's corner at v, in h's face.
                let x = normalize(&self.mesh.edge_vector(h));
                let y = normalize(&scale(&self.mesh.edge_vector(prev(h)), -1.0));
                dot(&x, &y).clamp(-1.0, 1.0).acos()
            })
            .sum();
        turn > std::f64::consts::PI
    }

    /// Finishing (§6.4): every crack tip, and every tip an intersection made (θ_f), keeps
    /// cracking — straight on in the direction of its residual tensor (or perpendicular to its
    /// last crack edge where it has none), or, where another crack or the outline lies within
    /// `relief_radius` mean edges ahead or beside, towards it, so that it ends there at a T
    /// instead of running along it — with the τ test bypassed and relaxation between rounds
    /// (so widening data stays right), until no tip ends inside the surface or `max_rounds`
    /// rounds have passed. Returns the rounds taken.
    pub fn finish(&mut self, max_rounds: u32) -> Result<u32, Error> {
        let mut settings = self.settings();
        settings.boost = 0.0;
        let mut stuck = vec![false; self.mesh.n_vertices()];
        // The intersections the run left (finishing's own cracks make none to finish).
        let mut crossing: Vec<u32> = (0..self.mesh.n_vertices() as u32)
            .filter(|&v| self.is_intersection_tip(v))
            .collect();
        let mut rounds = 0;
        while rounds < max_rounds {
            let t0 = Instant::now();
            let mut tips: Vec<u32> = std::mem::take(&mut crossing);
            tips.extend((0..self.mesh.n_vertices() as u32).filter(|&v| self.is_tip(v)));
            let tag = CrackTag {
                set: self.set,
                iteration: self.iteration,
            };
            let mut progressed = false;
            for t in tips {
                if crate::error::stop_requested() {
                    self.done = true;
                    return Err(Error::Interrupted);
                }
                stuck.resize(self.mesh.n_vertices(), false);
                if stuck[t as usize]
                    || !(self.is_tip(t) || rounds == 0 && self.is_intersection_tip(t))
                {
                    continue;
                }
                // Towards a crack beside it if there is one, else (or if that way is blocked)
                // straight on.
                let (straight, ahead) = self.straight_on(t);
                let turned = self.finish_direction(t);
                let mut ways = vec![turned];
                if turned != (straight, ahead) {
                    ways.push((straight, ahead));
                }
                let mut cracked = false;
                for (dir, forward) in ways {
                    // v⁺ = τ + 1 hands each new tip a unit residual along the same direction.
                    let ev = crack_node_towards(
                        &mut self.mesh,
                        &mut self.at,
                        t,
                        settings.tau + 1.0,
                        dir,
                        Some(forward),
                        &settings,
                        tag,
                    );
                    if let Event::Cracked { .. } = ev {
                        cracked = true;
                        break;
                    }
                }
                if cracked {
                    progressed = true;
                    self.crack_events += 1;
                    self.refresh_local();
                } else {
                    stuck[t as usize] = true;
                    if !self.at.dirty.is_empty() {
                        self.refresh_local(); // an edge was flipped before giving up
                    }
                }
            }
            if !progressed {
                break;
            }
            self.timings.crack += t0.elapsed().as_secs_f64();
            self.relax_phase()?;
            self.iteration += 1;
            self.finish_rounds += 1;
            rounds += 1;
        }
        self.refresh_all();
        Ok(rounds)
    }

    /// (crack-plane normal, the way on) for finishing tip t: towards the nearest other crack
    /// or outline point within `relief_radius` mean edges that is not behind it, else
    /// straight on.
    fn finish_direction(&self, t: u32) -> ([f64; 3], [f64; 3]) {
        let (straight, forward) = self.straight_on(t);
        let n = vertex_normal(&self.mesh, t);
        let radius = self.params.relief_radius * super::SIM_MEAN_EDGE;
        if let Some(c) = self.nearest_target(t, radius, &forward) {
            let c = sub(&c, &scale(&n, dot(&c, &n)));
            if norm(&c) > 0.0 {
                let c = normalize(&c);
                return (normalize(&cross(&n, &c)), c);
            }
        }
        (straight, forward)
    }

    /// (crack-plane normal, crack line direction) that continue t straight on: a tip's
    /// residual direction (else perpendicular to its crack edge); an intersection tip's
    /// outward bisector of its two crack edges.
    fn straight_on(&self, t: u32) -> ([f64; 3], [f64; 3]) {
        let n = vertex_normal(&self.mesh, t);
        let line = if let Some((ea, eb)) = self.crack_pair(t) {
            let (ua, ub) = (normalize(&ea), normalize(&eb));
            normalize(&[-(ua[0] + ub[0]), -(ua[1] + ub[1]), -(ua[2] + ub[2])])
        } else {
            // Away from the tip's crack edge, read in its face.
            normalize(&scale(
                &self.mesh.edge_vector(self.mesh.out_halfedge(t)),
                -1.0,
            ))
        };
        let rho = self.at.rho[t as usize];
        if rho[0] + rho[3] + rho[5] > 1e-12 && !self.is_intersection_tip(t) {
            let normal = max_eigenpair(&rho).1;
            let dir = normalize(&cross(&normal, &n));
            let forward = if dot(&dir, &line) < 0.0 {
                scale(&dir, -1.0)
            } else {
                dir
            };
            return (normal, forward);
        }
        (normalize(&cross(&n, &line)), line)
    }

    /// The nearest vertex within `radius` of tip t (walking the mesh from t) that lies on
    /// another crack or on the outline and not behind t's `forward` direction, as its
    /// position relative to t; the tip's own crack (`OWN_HOPS` edges back) is not a target.
    fn nearest_target(&self, t: u32, radius: f64, forward: &[f64; 3]) -> Option<[f64; 3]> {
        let m = &self.mesh;
        // The tip's own crack, as origins: walk back along it.
        let mut own = vec![m.origin[t as usize]];
        let mut cur = t;
        for _ in 0..OWN_HOPS {
            let h = m.out_halfedge(cur);
            if !m.is_crack(h) {
                break;
            }
            let next = m.head(h);
            if own.contains(&m.origin[next as usize]) {
                break;
            }
            own.push(m.origin[next as usize]);
            if m.crack_degree(next) != 2 {
                break;
            }
            // continue through the copy on the other side of next's crack pair
            let Some(c) = m.copies(next).into_iter().find(|&c| {
                let f = m.out_halfedge(c);
                m.is_crack(f) && !own.contains(&m.origin[m.head(f) as usize])
            }) else {
                break;
            };
            cur = c;
        }
        let mut best: Option<(f64, [f64; 3])> = None;
        let mut seen = vec![t];
        // (vertex, its position relative to t): carried along the walk edge by edge, each
        // neighbour read against v's corner in the same face (a periodic mesh places a
        // vertex differently across a seam), then taken exactly as the image of w that the
        // walk reached (the plain difference when not periodic).
        let period = m.period();
        let image = |w: u32, walk: &[f64; 3]| {
            let raw = sub(&m.pos[w as usize], &m.pos[t as usize]);
            let k = m.offset_between(&raw, walk);
            [
                raw[0] + k[0] as f64 * period[0],
                raw[1] + k[1] as f64 * period[1],
                raw[2],
            ]
        };
        let mut queue = std::collections::VecDeque::from([(t, [0.0; 3])]);
        while let Some((v, pv)) = queue.pop_front() {
            for h in m.outgoing(v) {
                let ring = [
                    (m.head(h), m.edge_vector(h)),
                    (m.vert(prev(h)), scale(&m.edge_vector(prev(h)), -1.0)),
                ];
                for (w, e) in ring {
                    if seen.contains(&w) {
                        continue;
                    }
                    seen.push(w);
                    let q = image(w, &add(&pv, &e));
                    let d = norm(&q);
                    if d > radius {
                        continue;
                    }
                    queue.push_back((w, q));
                    if own.contains(&m.origin[w as usize]) || !m.is_boundary_vertex(w) {
                        continue;
                    }
                    if dot(&q, forward) < AHEAD_COS * d {
                        continue;
                    }
                    if best.map_or(true, |(bd, _)| d < bd) {
                        best = Some((d, q));
                    }
                }
            }
        }
        best.map(|(_, q)| q)
    }
}
