//! Steps per period each model needs for a given frequency accuracy: cantilever NNM1 (10
//! elements) traced to a tip amplitude of 5 thicknesses with N steps per period, frequency at
//! that amplitude interpolated, error against N = 2048 (from N = 4096 on, the SE(2) corrector no longer reaches the relative residual 1e-8: round-off over that many steps; docs/time-step.md).
//!
//! ```sh
//! cargo run --release --example steps_for_accuracy
//! ```

use lienm::job::{JobSpec, build};
use lienm::nnm::{BranchPoint, Continuation, Sink};

struct Collect(Vec<BranchPoint>);

impl Sink for Collect {
    fn accept(&mut self, p: &BranchPoint) -> Result<(), String> {
        self.0.push(p.clone());
        Ok(())
    }
}

fn frequency_at(spec_text: &str, steps: usize, amp: f64) -> Option<f64> {
    let mut spec = JobSpec::from_json(spec_text).unwrap();
    spec.beam.elements = 10;
    spec.integration.steps_per_period = steps;
    spec.continuation.max_step = 1.0;
    spec.continuation.max_points = 200;
    spec.continuation.max_probe_amplitude = Some(amp * 1.05);
    // a first orbit at 0.1 thickness: at 1 % the relative residual of a 4096-step orbit stalls
    // at its round-off floor above 1e-8
    spec.nnm.start_amplitude_m = Some(1e-3);
    let model = build::model(&spec).unwrap();
    let mut params = build::params(&spec, 1);
    params.problem.probes = vec![1.0];
    let mut sink = Collect(Vec::new());
    let stop = Continuation::with_params(model.as_ref(), params).run(None, 0, &mut sink);
    if !matches!(stop, Ok(lienm::nnm::StopReason::MaxProbeAmplitude)) {
        eprintln!("N = {steps}: {stop:?} after {} points, tip at {:.2} thicknesses", sink.0.len(), sink.0.last().map_or(0.0, |p| p.probes[0][0]));
    }
    sink.0.windows(2).find_map(|w| {
        let (a0, a1) = (w[0].probes[0][0], w[1].probes[0][0]);
        (a0 <= amp && amp <= a1).then(|| w[0].frequency_hz + (amp - a0) / (a1 - a0) * (w[1].frequency_hz - w[0].frequency_hz))
    })
}

fn main() {
    let amp = 5.0;
    println!("cantilever NNM1, 10 elements, frequency at a tip amplitude of {amp} thicknesses\n");
    println!("| model | reference f (N = 2048) | N = 16 | 32 | 64 | 128 | 256 | 512 | 1024 | N for 1e-4 |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for (name, text) in [("SE(2)", include_str!("../jobs/cantilever-nnm1-se2.json")), ("von Karman (reduced)", include_str!("../jobs/cantilever-nnm1-vk.json"))]
    {
        let Some(reference) = frequency_at(text, 2048, amp) else {
            println!("| {name} | reference branch failed (stderr) | | | | | | | | |");
            continue;
        };
        let mut row = format!("| {name} | {reference:.6} Hz |");
        let mut needed = None;
        for n in [16, 32, 64, 128, 256, 512, 1024] {
            match frequency_at(text, n, amp) {
                Some(f) => {
                    let err = ((f - reference) / reference).abs();
                    if err <= 1e-4 && needed.is_none() {
                        needed = Some(n);
                    }
                    row.push_str(&format!(" {err:.1e} |"));
                }
                None => row.push_str(" failed |"),
            }
        }
        row.push_str(&format!(" {} |", needed.map_or("> 1024".to_string(), |n| n.to_string())));
        println!("{row}");
    }
}
