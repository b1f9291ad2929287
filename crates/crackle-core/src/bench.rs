//! Machine measurements for `crackle bench` (not part of a simulation).

use rayon::prelude::*;
use std::time::Instant;

/// STREAM-like triad a = b + s·c over arrays of `n` doubles, best of `reps`, on `threads`
/// threads (0: all). Returns GB/s counting 24 bytes per element (two reads, one write), as
/// STREAM does.
pub fn triad_bandwidth(n: usize, reps: usize, threads: usize) -> f64 {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool");
    pool.install(|| {
        let mut a = vec![0.0f64; n];
        let b: Vec<f64> = (0..n).into_par_iter().map(|i| i as f64).collect();
        let c: Vec<f64> = (0..n).into_par_iter().map(|i| (n - i) as f64).collect();
        let s = 3.0;
        let mut best = f64::INFINITY;
        for _ in 0..reps.max(1) {
            let t0 = Instant::now();
            a.par_chunks_mut(1 << 16)
                .zip(b.par_chunks(1 << 16).zip(c.par_chunks(1 << 16)))
                .for_each(|(a, (b, c))| {
                    for i in 0..a.len() {
                        a[i] = b[i] + s * c[i];
                    }
                });
            best = best.min(t0.elapsed().as_secs_f64());
        }
        assert!(a[n / 2].is_finite());
        24.0 * n as f64 / best / 1e9
    })
}

/// Bytes the relaxation kernel must move per triangle-step (the byte model of the bench), for
/// the gather formulation's two passes: the node pass reads each face's element (basis 6, area
/// 1, gradients 6 doubles = 104 B) and stress (24 B) once, the face pass reads them again and
/// writes the stress (104 + 48 B) with its three corner indices (12 B); per vertex (≈ ½ per
/// triangle on a surface) the CSR corner list (≈ 6 × 4 B), Δp written and read (2 × 24 B) and
/// the widening displacement D read and written (2 × 24 B). (The stored-corner-force scheme
/// before it moved 368 B: its corner forces written and read back, 144 B, instead of the second
/// element and stress read, 128 B.) Compare kernels by triangle-steps per GB/s of triad, which
/// does not depend on this model.
pub const RELAX_BYTES_PER_TRI_STEP: f64 =
    104.0 + 24.0 + 104.0 + 48.0 + 12.0 + 0.5 * (24.0 + 48.0 + 48.0);

/// CPU seconds of all this process's threads so far (`/proc/self/task/*/schedstat`, Linux; NaN
/// elsewhere): on a machine shared with other work, CPU time does not count the time the
/// kernel ran others, so A/B examples compare it rather than wall clocks.
pub fn cpu_seconds() -> f64 {
    let Ok(dir) = std::fs::read_dir("/proc/self/task") else {
        return f64::NAN;
    };
    dir.filter_map(|t| std::fs::read_to_string(t.ok()?.path().join("schedstat")).ok())
        .filter_map(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .sum::<f64>()
        * 1e-9
}

#[cfg(test)]
mod tests {
    #[test]
    fn triad_reports_a_positive_finite_bandwidth() {
        let g = super::triad_bandwidth(1 << 16, 2, 1);
        assert!(g.is_finite() && g > 0.0);
    }
}
