//! The stability labels of the two linear solvers along the clamped-clamped NNM1 branch: the
//! branch traced matrix-free (`integration.linear_solver = "krylov"`, half-period shooting, 64
//! steps per period, steps of 0.2), and each of its steps taken again by the direct solver from
//! the same checkpoint. Prints the unstable points and those whose labels differ, and the count
//! of points the matrix-free solver finished in full because Arnoldi left their stability
//! unresolved (fallbacks).
//!
//! ```sh
//! cargo run --example krylov_labels -- 40 250     # elements, points
//! ```

use lienm::job::{JobSpec, build};
use lienm::nnm::{Collect, Continuation, LinearSolver, Params, Step};
use std::time::Instant;

fn params(points: usize, solver: LinearSolver) -> Params {
    let mut p = Params::default();
    p.integrator.steps_per_period = 64;
    p.continuation.stops.max_points = points;
    p.continuation.initial_step = 0.2;
    p.continuation.max_step = 0.2;
    p.integrator.half_period = true;
    p.integrator.linear_solver = solver;
    p
}

fn label(stable: bool) -> &'static str {
    if stable { "stable" } else { "unstable" }
}

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    let [_, elements, points] = &args[..] else { return Err("usage: krylov_labels ELEMENTS POINTS".into()) };
    let (elements, points): (usize, usize) = (elements.parse().map_err(|_| "ELEMENTS: a number")?, points.parse().map_err(|_| "POINTS: a number")?);
    let mut spec = JobSpec::from_json(include_str!("../jobs/cc-nnm1-se2.json")).map_err(|e| e.to_string())?;
    spec.beam.elements = elements;
    let model = build::model(&spec).map_err(|e| e.to_string())?;
    let m = model.as_ref();
    let t = Instant::now();
    let mut krylov = Continuation::with_params(m, params(points, LinearSolver::Krylov));
    let mut branch = Collect(Vec::new());
    let stop = krylov.run(None, 0, &mut branch).map_err(|e| e.to_string())?;
    let wall = t.elapsed().as_secs_f64();
    let k = krylov.krylov_state();
    println!(
        "{elements} elements (n = {}): {} points ({}) in {wall:.1} s matrix-free: {} finished matrix-free, {} renewed, {} fallbacks",
        m.ndof(),
        branch.0.len(),
        stop.as_str(),
        k.finished,
        k.renewed,
        k.fallbacks
    );
    let mut direct = Continuation::with_params(m, params(points, LinearSolver::Direct));
    let mut scratch = Collect(Vec::new());
    let (mut differ, mut unstable) = (0, 0);
    let top = |mu: &[[f64; 2]]| mu.iter().map(|z| z[0].hypot(z[1])).fold(0.0, f64::max);
    println!("\n| seq | f (Hz) | amplitude | krylov | direct | largest |μ| krylov | largest |μ| direct | multipliers krylov |");
    println!("|---|---|---|---|---|---|---|---|");
    for pair in branch.0.windows(2) {
        let d = match direct.step_from(&pair[0].checkpoint, &mut scratch).map_err(|e| e.to_string())? {
            Step::Point(p) => p,
            Step::Stop(s) => return Err(format!("direct step from seq {}: {}", pair[0].seq, s.as_str())),
        };
        let k = &pair[1];
        unstable += usize::from(!d.stable);
        differ += usize::from(d.stable != k.stable);
        if !d.stable || !k.stable {
            println!(
                "| {} | {:.3} | {:.3} | {} | {} | {:.6} | {:.6} | {} |{}",
                k.seq,
                k.frequency_hz,
                k.probes[0][0],
                label(k.stable),
                label(d.stable),
                top(&k.multipliers),
                top(&d.multipliers),
                k.multipliers.len(),
                if d.stable != k.stable { " differ" } else { "" }
            );
        }
    }
    println!("\n{} steps compared: {unstable} unstable by the direct solver, {differ} labels differ", branch.0.len() - 1);
    Ok(())
}
