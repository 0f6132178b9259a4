//! Which linear modes a stored orbit's instability lives in, and whether it survives a finer
//! time step. For each chosen point of a stored branch: the full monodromy at the spec's steps
//! per period, taken to the modal coordinates of the energy norm (`(φ_k/ω_k, 0)`, `(0, φ_k)`:
//! the linearised flow about the reference is a rotation per mode there), its multipliers
//! outside the unit circle and the modes that carry their eigenvectors (share of the
//! eigenvector's modal energy, largest first, with each mode's frequency ratio to the orbit's
//! and its time steps per own period). Then the orbit is converged again at each of the given
//! finer steps per period and its multipliers outside the circle printed.
//!
//! ```sh
//! cargo run --release --example unstable_modes -- DB JOB SEQ[,SEQ...] [STEPS ...]
//! ```

mod common;

use lienm::integrate::{Columns, Silent};
use lienm::job::build;
use lienm::nnm::{Collect, Continuation, Step};
use nalgebra::DMatrix;

fn main() -> Result<(), String> {
    common::init_tracing();
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: unstable_modes DB JOB SEQ[,SEQ...] [STEPS ...]";
    let (db, job, seqs) = match &args[..] {
        [_, db, job, seqs, ..] => (db, job, seqs),
        _ => return Err(usage.into()),
    };
    let finer: Vec<usize> = args[4..].iter().map(|s| s.parse().map_err(|_| usage.to_string())).collect::<Result<_, _>>()?;
    let branch = common::stored_branch(db, job)?;
    // "unstable": every point stored as unstable
    let seqs: Vec<usize> = if seqs == "unstable" {
        branch.points.iter().filter(|p| !p.stable).map(|p| p.seq as usize).collect()
    } else {
        seqs.split(',').map(|s| s.parse().map_err(|_| usage.to_string())).collect::<Result<_, _>>()?
    };
    let model = build::model(&branch.spec).map_err(|e| e.to_string())?;
    let m = model.as_ref();
    let n = m.ndof();
    let modes = lienm::modal::linear_modes(m).map_err(|e| e.to_string())?;
    let mass = m.mass();
    let mphi: Vec<Vec<f64>> = modes
        .iter()
        .map(|md| {
            let mut out = vec![0.0; n];
            mass.mul_t_vec_add(1.0, &md.shape, &mut out);
            out
        })
        .collect();
    // B: the modal basis (columns), and B⁻¹ = Bᵀ E (rows), E = blkdiag(K₀, M), K₀ φ = ω² M φ
    let basis = DMatrix::from_fn(2 * n, 2 * n, |i, j| {
        let md = &modes[j / 2];
        match (j % 2, i < n) {
            (0, true) => md.shape[i] / md.omega,
            (1, false) => md.shape[i - n],
            _ => 0.0,
        }
    });
    let inverse = DMatrix::from_fn(2 * n, 2 * n, |j, i| {
        let md = &modes[j / 2];
        match (j % 2, i < n) {
            (0, true) => md.omega * mphi[j / 2][i],
            (1, false) => mphi[j / 2][i - n],
            _ => 0.0,
        }
    });
    let steps = branch.spec.integration.steps_per_period;
    let mut shooter = build::shooter(&branch.spec, m, 1);
    for &seq in &seqs {
        let cp = branch.checkpoints.get(seq).ok_or(format!("no point {seq}"))?;
        let f = 1.0 / cp.period_s;
        let ev = shooter
            .evaluate(&cp.q_base, &cp.v_base, &vec![0.0; shooter.unknowns()], cp.period_s, Some(Columns::ALL), &mut Silent)
            .map_err(|e| e.to_string())?;
        let phi = shooter.monodromy(&ev).ok_or("no monodromy")?;
        let phi = DMatrix::from_column_slice(2 * n, 2 * n, &phi);
        let g = &inverse * phi * &basis;
        let (values, vectors) = lienm::linalg::dense::eigen(g.as_slice(), 2 * n).map_err(|e| e.to_string())?;
        println!("point {seq}: {f:.4} Hz, {steps} steps per period");
        let mut order: Vec<usize> = (0..2 * n).collect();
        order.sort_by(|&a, &b| values[b].0.hypot(values[b].1).total_cmp(&values[a].0.hypot(values[a].1)));
        for &i in order.iter().take_while(|&&i| values[i].0.hypot(values[i].1) > 1.0 + 1e-5).filter(|&&i| values[i].1 >= 0.0) {
            let (re, im) = values[i];
            let y = &vectors[i * 2 * n..(i + 1) * 2 * n];
            let mut share: Vec<(usize, f64)> =
                (0..n).map(|k| (k, y[2 * k].0.powi(2) + y[2 * k].1.powi(2) + y[2 * k + 1].0.powi(2) + y[2 * k + 1].1.powi(2))).collect();
            let total: f64 = share.iter().map(|s| s.1).sum();
            share.sort_by(|a, b| b.1.total_cmp(&a.1));
            let carriers: Vec<String> =
                share.iter().take(3).map(|&(k, s)| format!("NNM{} {:.0}% (ratio {:.1})", k + 1, 100.0 * s / total, modes[k].frequency_hz / f)).collect();
            // the share in modes the time step resolves (floquet::RESOLVED_STEPS per own period),
            // by this example's own modal decomposition
            let cutoff = steps as f64 / lienm::floquet::RESOLVED_STEPS;
            let resolved: f64 = share.iter().filter(|&&(k, _)| modes[k].frequency_hz / f <= cutoff).map(|s| s.1).sum::<f64>() / total;
            println!("  |μ| = {:.6} at arg {:.3} rad, {:.1}% in resolved modes: {}", re.hypot(im), im.atan2(re), 100.0 * resolved, carriers.join(", "));
        }
        for &s in &finer {
            let mut params = build::params(&branch.spec, 1);
            params.integrator.steps_per_period = s;
            params.integrator.linear_solver = lienm::nnm::LinearSolver::Direct;
            let mut c = Continuation::with_params(m, params);
            let mut again = cp.clone();
            again.step = 1e-9;
            again.preconditioner = None;
            let mut sink = Collect(Vec::new());
            match c.step_from(&again, &mut sink).map_err(|e| e.to_string())? {
                Step::Point(p) => {
                    let mut out: Vec<(f64, f64)> = p.multipliers.iter().map(|z| (z[0].hypot(z[1]), z[1].atan2(z[0]))).filter(|z| z.0 > 1.0 + 1e-5).collect();
                    out.sort_by(|a, b| b.0.total_cmp(&a.0));
                    let list: Vec<String> = out.iter().map(|(r, a)| format!("{r:.6} at {a:.3}")).collect();
                    println!("  {s} steps: {:.4} Hz, {}: {}", p.frequency_hz, if p.stable { "stable" } else { "unstable" }, list.join(", "));
                }
                Step::Stop(why) => println!("  {s} steps: {}", why.as_str()),
            }
        }
    }
    Ok(())
}
