//! The wall time of each continuation step of the clamped-clamped NNM1 job
//! (`jobs/cc-nnm1-se2.json`: half periods, 256 steps) on a given mesh, with the matrix-free
//! solver's counts after it (renewed preconditioners, fallbacks, tangent directions, Arnoldi
//! perturbations, points whose multipliers came from the half-period map), and at the end the
//! mean per point against one plain period (no sensitivities) of the first orbit, timed in the
//! same run: the best of 5 at the start, and one after each point (the ratio of the sums, which
//! follows a machine whose speed drifts during the run). One thread by default (pin it to a
//! core); `threads=2` gives the sensitivity columns and the tape's multi-lane sweeps two, as
//! `lienm run` does on a machine with two cores (the plain period has no columns and runs on one).
//!
//! ```sh
//! cargo run --release --example krylov_point -- 240 4             # elements, points (krylov)
//! cargo run --release --example krylov_point -- 240 4 direct      # the direct solver
//! cargo run --release --example krylov_point -- 240 4 threads=2   # two threads
//! ```

mod common;

use lienm::integrate::Silent;
use lienm::job::{JobSpec, build};
use lienm::nnm::{Collect, Continuation, IntegratorOptions, LinearSolver, Shooter, Step};
use std::time::Instant;

fn main() -> Result<(), String> {
    common::init_tracing();
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: krylov_point ELEMENTS POINTS [direct] [threads=1|2]";
    let elements: usize = args.get(1).and_then(|a| a.parse().ok()).ok_or(usage)?;
    let points: usize = args.get(2).and_then(|a| a.parse().ok()).ok_or(usage)?;
    let mut solver = LinearSolver::Krylov;
    let mut threads = 1;
    for a in &args[3.min(args.len())..] {
        match (a.as_str(), a.strip_prefix("threads=").and_then(|t| t.parse().ok())) {
            ("direct", _) => solver = LinearSolver::Direct,
            (_, Some(t @ 1..=2)) => threads = t,
            _ => return Err(usage.into()),
        }
    }
    let mut spec = JobSpec::from_json(include_str!("../jobs/cc-nnm1-se2.json")).map_err(|e| e.to_string())?;
    spec.beam.elements = elements;
    let model = build::model(&spec).map_err(|e| e.to_string())?;
    let m = model.as_ref();
    let mut params = build::params(&spec, threads);
    params.integrator.linear_solver = solver;
    let mut c = Continuation::with_params(m, params);
    let mut sink = Collect(Vec::new());
    let t = Instant::now();
    let p0 = c.start(&mut sink).map_err(|e| e.to_string())?.ok_or("cancelled")?;
    println!("{elements} elements (n = {}), {threads} thread(s): first point in {:.0} ms", m.ndof(), 1e3 * t.elapsed().as_secs_f64());
    // the yardstick: one plain period of the first orbit (the whole period, best of 5)
    let options = IntegratorOptions { steps_per_period: spec.integration.steps_per_period, ..Default::default() };
    let mut plain = Shooter::new(m, &options);
    let zero = vec![0.0; m.ndof()];
    let mut plain_period = || -> Result<f64, String> {
        let t = Instant::now();
        plain.evaluate(&p0.checkpoint.q_base, &[], &zero, p0.period_s, None, &mut Silent).map_err(|e| e.to_string())?;
        Ok(t.elapsed().as_secs_f64())
    };
    let mut plain_s = f64::INFINITY;
    for _ in 0..5 {
        plain_s = plain_s.min(plain_period()?);
    }
    let mut interleaved_s = 0.0;
    let mut cp = p0.checkpoint.clone();
    let mut total_s = 0.0;
    for _ in 0..points {
        let t = Instant::now();
        match c.step_from(&cp, &mut sink).map_err(|e| e.to_string())? {
            Step::Point(p) => {
                let k = c.krylov_state();
                println!(
                    "seq {}: {:.0} ms, {} iterations, {:.6} Hz, {}, {} multipliers; so far {} renewed, {} replaced, {} fallbacks, {} tangent directions, {} Arnoldi perturbations, {} half-period maps",
                    p.seq,
                    1e3 * t.elapsed().as_secs_f64(),
                    p.iterations,
                    p.frequency_hz,
                    if p.stable { "stable" } else { "unstable" },
                    p.multipliers.len(),
                    k.renewed,
                    k.replaced,
                    k.fallbacks,
                    k.tangent_directions,
                    k.arnoldi_perturbations,
                    k.half_maps
                );
                cp = p.checkpoint;
                total_s += t.elapsed().as_secs_f64();
                interleaved_s += plain_period()?;
            }
            Step::Stop(s) => return Err(s.as_str().into()),
        }
    }
    let mean = total_s / points.max(1) as f64;
    println!(
        "mean {:.0} ms per point = {:.1} plain periods of {:.1} ms (best of 5 at the start) = {:.1} of those timed after each point (mean {:.1} ms)",
        1e3 * mean,
        mean / plain_s,
        1e3 * plain_s,
        total_s / interleaved_s,
        1e3 * interleaved_s / points.max(1) as f64
    );
    Ok(())
}
