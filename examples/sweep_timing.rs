//! The matrix-free recursion's cost: one sweep over a taped period of the clamped-clamped NNM1
//! orbit at one thickness (256 steps), for 1, 2, 8 and 24 perturbations, against the plain
//! period, on a given mesh; the printed digest of the outputs shows whether two builds do the
//! same arithmetic.
//!
//! ```sh
//! cargo run --release --example sweep_timing -- 240
//! ```

use lienm::integrate::Silent;
use lienm::job::{JobSpec, build};
use lienm::nnm::{IntegratorOptions, Shooter};
use std::time::Instant;

fn main() -> Result<(), String> {
    let elements: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).ok_or("usage: sweep_timing ELEMENTS")?;
    let mut spec = JobSpec::from_json(include_str!("../jobs/cc-nnm1-se2.json")).map_err(|e| e.to_string())?;
    spec.beam.elements = elements;
    let model = build::model(&spec).map_err(|e| e.to_string())?;
    let m = model.as_ref();
    let n = m.ndof();
    let modes = lienm::modal::linear_modes(m).map_err(|e| e.to_string())?;
    let scale = lienm::simulate::transverse_scale(m, &modes[0].shape, 0.01);
    let q0 = m.displaced(&modes[0].shape, scale);
    let period = std::f64::consts::TAU / modes[0].omega;
    let options = IntegratorOptions { steps_per_period: 256, ..Default::default() };
    let mut shooter = Shooter::new(m, &options);
    let zero = vec![0.0; n];
    let best = |f: &mut dyn FnMut()| {
        let mut t = f64::INFINITY;
        for _ in 0..5 {
            let s = Instant::now();
            f();
            t = t.min(s.elapsed().as_secs_f64());
        }
        t
    };
    let taped = best(&mut || {
        shooter.evaluate_taped(&q0, &zero, period, lienm::nnm::TapeSpan::Shooting, &mut Silent).unwrap();
    });
    println!("{elements} elements (n = {n}): taped period {:.2} ms", 1e3 * taped);
    let mut digest = 0u64;
    for cols in [1usize, 2, 8, 24] {
        let z: Vec<f64> = (0..2 * n * cols).map(|k| ((k * 7919) % 1009) as f64 / 1009.0 - 0.5).collect();
        let mut out = Vec::new();
        let t = best(&mut || out = shooter.monodromy_apply(&z, cols));
        for x in &out {
            digest = digest.rotate_left(5) ^ x.to_bits();
        }
        println!("{cols:>3} perturbations: {:.2} ms per sweep, {:.2} µs per step and column", 1e3 * t, 1e6 * t / 256.0 / cols as f64);
    }
    println!("digest {digest:016x}");
    Ok(())
}
