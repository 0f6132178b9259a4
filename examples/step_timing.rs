//! Time per integrator step, with and without sensitivities, against the element count
//! (clamped-clamped beam, mode 1 at one thickness, 256 steps per period).
//!
//! ```sh
//! cargo run --release --example step_timing
//! ```

use lienm::integrate::{Columns, Silent, Stepper, integrate};
use lienm::job::{JobSpec, build};
use std::time::Instant;

fn main() {
    let base = include_str!("../jobs/cc-nnm1-se2.json");
    println!("| elements | n | plain µs/step | n+1 columns µs/step | n+1 columns, 2 threads | 2n+1 columns µs/step | Newton it/step |");
    println!("|---|---|---|---|---|---|---|");
    for ne in [15, 30, 60, 120] {
        let mut spec = JobSpec::from_json(base).unwrap();
        spec.beam.elements = ne;
        let model = build::model(&spec).unwrap();
        let m = model.as_ref();
        let n = m.ndof();
        let modes = lienm::modal::linear_modes(m).unwrap();
        let scale = lienm::simulate::transverse_scale(m, &modes[0].shape, 0.01);
        let q0 = m.displaced(&modes[0].shape, scale);
        let v0 = vec![0.0; n];
        let period = 2.0 * std::f64::consts::PI / modes[0].omega;
        let qbar = vec![0.0; n];
        let steps = 256;
        let time = |cols: Option<Columns>, threads: usize| {
            let reps = if ne <= 30 { 5 } else { 2 };
            let mut best = f64::INFINITY;
            let mut newton = 0;
            for _ in 0..reps {
                let mut st = Stepper::new(m, 1.0);
                st.threads = threads;
                let t0 = Instant::now();
                let o = integrate(&mut st, &q0, &v0, period, steps, cols.map(|c| (c, qbar.as_slice())), &mut Silent).unwrap();
                best = best.min(t0.elapsed().as_secs_f64());
                newton = o.newton_iterations;
            }
            (1e6 * best / steps as f64, newton as f64 / steps as f64)
        };
        let (plain, it) = time(None, 1);
        let (corr, _) = time(Some(Columns::CORRECTOR), 1);
        let (corr2, _) = time(Some(Columns::CORRECTOR), 2);
        let (all, _) = time(Some(Columns::ALL), 1);
        println!("| {ne} | {n} | {plain:.1} | {corr:.1} | {corr2:.1} | {all:.1} | {it:.2} |");
    }
}
