//! The stability labels of the two linear solvers along the clamped-clamped NNM1 branch: the
//! branch traced matrix-free (`integration.linear_solver = "krylov"`, half-period shooting, 64
//! steps per period, steps of 0.2), and each of its steps taken again by the direct solver from
//! the same checkpoint. Prints the unstable points and those whose labels differ, and the count
//! of points the matrix-free solver finished in full because Arnoldi left their stability
//! unresolved (fallbacks).
//!
//! With `own`, each matrix-free point is compared with the direct multipliers of its own orbit
//! (the full monodromy at its checkpoint) instead: on fine meshes a direct re-stepping costs
//! far more than the branch.
//!
//! ```sh
//! cargo run --example krylov_labels -- 40 250        # elements, points
//! cargo run --example krylov_labels -- 120 200 own   # against each orbit's own monodromy
//! ```

mod common;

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
    let (elements, points, own) = match &args[..] {
        [_, e, p] => (e, p, false),
        [_, e, p, o] if o == "own" => (e, p, true),
        _ => return Err("usage: krylov_labels ELEMENTS POINTS [own]".into()),
    };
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
        "{elements} elements (n = {}): {} points ({}) in {wall:.1} s matrix-free: {} finished matrix-free ({} by the half-period map), {} renewed, {} fallbacks",
        m.ndof(),
        branch.0.len(),
        stop.as_str(),
        k.finished,
        k.half_maps,
        k.renewed,
        k.fallbacks
    );
    if own {
        return against_own_monodromy(m, &branch.0);
    }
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

/// Each point's label against the direct multipliers of its own orbit: all 2n + 1 columns at
/// its checkpoint, the full monodromy and its eigenvalues, the direct solver's test
/// (`floquet::label`: the multipliers the time step resolves).
fn against_own_monodromy(m: &dyn lienm::model::Model, points: &[lienm::nnm::BranchPoint]) -> Result<(), String> {
    let p = params(points.len(), LinearSolver::Direct);
    let tolerance = p.continuation.stability_tolerance;
    let mut shooter = lienm::nnm::Shooter::new(m, &p.integrator);
    let modes = lienm::modal::linear_modes(m).map_err(|e| e.to_string())?;
    let top = |mu: &[(f64, f64)]| mu.iter().map(|z| z.0.hypot(z.1)).fold(0.0, f64::max);
    let (mut differ, mut unstable) = (0, 0);
    println!("\n| seq | f (Hz) | amplitude | krylov | direct | largest |μ| krylov | largest |μ| direct |");
    println!("|---|---|---|---|---|---|---|");
    for k in points {
        let (mu, stable) = common::own_label(&mut shooter, &modes, &k.checkpoint, tolerance).map_err(|e| format!("seq {}: {e}", k.seq))?;
        unstable += usize::from(!stable);
        differ += usize::from(stable != k.stable);
        if !stable || !k.stable {
            let km: Vec<(f64, f64)> = k.multipliers.iter().map(|z| (z[0], z[1])).collect();
            println!(
                "| {} | {:.3} | {:.3} | {} | {} | {:.6} | {:.6} |{}",
                k.seq,
                k.frequency_hz,
                k.probes[0][0],
                label(k.stable),
                label(stable),
                top(&km),
                top(&mu),
                if stable != k.stable { " differ" } else { "" }
            );
        }
    }
    println!("\n{} points compared: {unstable} unstable by the direct monodromy, {differ} labels differ", points.len());
    Ok(())
}
