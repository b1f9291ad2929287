//! Finishing (thesis §6.4): crack tips left inside the surface keep cracking straight on
//! until they reach the outline or another crack.

use super::Simulation;
use super::{crack_node, Event};
use crate::error::Error;
use crate::math::{cross, max_eigenpair, normalize};
use crate::mesh::{vertex_normal, CrackTag, NONE};
use std::time::Instant;

impl Simulation {
    /// True if v is a crack tip inside the surface: its one fan is bounded by the two sides
    /// of a single crack edge.
    pub fn is_tip(&self, v: u32) -> bool {
        let h = self.mesh.out_halfedge(v);
        let m = self.mesh.mate(h);
        self.mesh.is_boundary(h) && m != NONE && self.mesh.head(m) == v
    }

    /// Finishing (§6.4): every crack tip keeps cracking in its last direction — the residual
    /// tensor's, or perpendicular to its last crack edge where it has none — with the τ test
    /// bypassed and relaxation between rounds (so widening data stays right), until no tip
    /// ends inside the surface or `max_rounds` rounds have passed. Returns the rounds taken.
    pub fn finish(&mut self, max_rounds: u32) -> Result<u32, Error> {
        let mut settings = self.settings();
        settings.boost = 0.0;
        let mut stuck = vec![false; self.mesh.n_vertices()];
        let mut rounds = 0;
        while rounds < max_rounds {
            let t0 = Instant::now();
            let tips: Vec<u32> = (0..self.mesh.n_vertices() as u32)
                .filter(|&v| self.is_tip(v))
                .collect();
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
                if stuck[t as usize] || !self.is_tip(t) {
                    continue;
                }
                let dir = self.tip_direction(t);
                // v⁺ = τ + 1 hands each new tip a unit residual along the same direction.
                match crack_node(
                    &mut self.mesh,
                    &mut self.at,
                    t,
                    settings.tau + 1.0,
                    dir,
                    &settings,
                    tag,
                ) {
                    Event::Cracked { .. } => {
                        progressed = true;
                        self.crack_events += 1;
                        self.refresh_local();
                    }
                    Event::NoOp => {
                        stuck[t as usize] = true;
                        if !self.at.dirty.is_empty() {
                            self.refresh_local(); // an edge was flipped before giving up
                        }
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

    /// Crack-plane normal that continues tip t straight on: the residual's direction if it
    /// has one, else perpendicular (in the tangent plane) to the tip's crack edge.
    fn tip_direction(&self, t: u32) -> [f64; 3] {
        let rho = self.at.rho[t as usize];
        if rho[0] + rho[3] + rho[5] > 1e-12 {
            return max_eigenpair(&rho).1;
        }
        let h = self.mesh.out_halfedge(t);
        let c = normalize(&self.mesh.edge_vector(h).map(|x| -x));
        let n = vertex_normal(&self.mesh, t);
        normalize(&cross(&n, &c))
    }
}
