//! The wall time of each continuation step of the clamped-clamped NNM1 job
//! (`jobs/cc-nnm1-se2.json`: half periods, 256 steps) on a given mesh, with the matrix-free
//! solver's counts after it (renewed preconditioners, fallbacks, tangent directions, Arnoldi
//! perturbations, points whose multipliers came from the half-period map). One thread: pin it
//! to a core to compare with `lienm bench`'s plain period.
//!
//! ```sh
//! cargo run --release --example krylov_point -- 240 4           # elements, points (krylov)
//! cargo run --release --example krylov_point -- 240 4 direct    # the direct solver
//! ```

mod common;

use lienm::job::{JobSpec, build};
use lienm::nnm::{Collect, Continuation, LinearSolver, Step};
use std::time::Instant;

fn main() -> Result<(), String> {
    common::init_tracing();
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: krylov_point ELEMENTS POINTS [direct]";
    let elements: usize = args.get(1).and_then(|a| a.parse().ok()).ok_or(usage)?;
    let points: usize = args.get(2).and_then(|a| a.parse().ok()).ok_or(usage)?;
    let solver = if args.get(3).map(|s| s.as_str()) == Some("direct") { LinearSolver::Direct } else { LinearSolver::Krylov };
    let mut spec = JobSpec::from_json(include_str!("../jobs/cc-nnm1-se2.json")).map_err(|e| e.to_string())?;
    spec.beam.elements = elements;
    let model = build::model(&spec).map_err(|e| e.to_string())?;
    let m = model.as_ref();
    let mut params = build::params(&spec, 1);
    params.integrator.linear_solver = solver;
    let mut c = Continuation::with_params(m, params);
    let mut sink = Collect(Vec::new());
    let t = Instant::now();
    let p0 = c.start(&mut sink).map_err(|e| e.to_string())?.ok_or("cancelled")?;
    println!("{elements} elements (n = {}): first point in {:.0} ms", m.ndof(), 1e3 * t.elapsed().as_secs_f64());
    let mut cp = p0.checkpoint.clone();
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
            }
            Step::Stop(s) => return Err(s.as_str().into()),
        }
    }
    Ok(())
}
