//! The stability label of each point of a stored branch by the direct solver: the full monodromy
//! of the point's own orbit (all 2n + 1 columns, from its checkpoint), labelled by
//! `floquet::label` (the multipliers the time step resolves), beside the stored label and the
//! label every multiplier would give. For a branch traced matrix-free this checks its labels
//! against the direct ones of the same orbits. One line per point:
//! `seq frequency stored direct all-multipliers largest-|μ|`.
//!
//! ```sh
//! cargo run --release --example direct_labels -- DB JOB [FIRST LAST]
//! ```

mod common;

use lienm::floquet::stable;
use lienm::job::build;

fn main() -> Result<(), String> {
    common::init_tracing();
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: direct_labels DB JOB [FIRST LAST]";
    let (db, job) = match &args[..] {
        [_, db, job, ..] => (db, job),
        _ => return Err(usage.into()),
    };
    let bound = |i: usize, default: usize| args.get(i).map_or(Ok(default), |s| s.parse::<usize>().map_err(|_| usage.to_string()));
    let (first, last) = (bound(3, 0)?, bound(4, usize::MAX)?);
    let branch = common::stored_branch(db, job)?;
    let model = build::model(&branch.spec).map_err(|e| e.to_string())?;
    let m = model.as_ref();
    let mut shooter = build::shooter(&branch.spec, m, 1);
    if shooter.moving_start() {
        return Err("a branch from rest only (a moving start's trivial multipliers are not counted here)".into());
    }
    let modes = lienm::modal::linear_modes(m).map_err(|e| e.to_string())?;
    let tol = build::params(&branch.spec, 1).continuation.stability_tolerance;
    let name = |s: bool| if s { "stable" } else { "unstable" };
    for (p, cp) in branch.points.iter().zip(&branch.checkpoints).filter(|(p, _)| (first..=last).contains(&(p.seq as usize))) {
        let (mu, direct) = common::own_label(&mut shooter, &modes, cp, tol).map_err(|e| format!("point {}: {e}", p.seq))?;
        let top = mu.iter().map(|z| z.0.hypot(z.1)).fold(0.0, f64::max);
        println!("{} {:.6} {} {} {} {top:.6}", p.seq, p.frequency_hz, name(p.stable), name(direct), name(stable(&mu, 0, tol)));
    }
    Ok(())
}
