//! Where a stored branch crosses the K:1 resonances with linear mode `MODE`, however narrow
//! their tongues: the orbit's Floquet multiplier that belongs to the mode, `e^{iθ}`, gives the
//! mode's frequency on the orbit as a multiple of the orbit's, `ρ = K + θ/2π`; a K:1 tongue
//! branches where `ρ` passes the integer K (the multiplier passes +1).
//!
//! The multiplier is the one nearest to the eigenvalue of the monodromy's 2 x 2 block on the
//! mode's plane (`lienm::floquet::mode_multiplier`), printed with its distance from it: a
//! doubtful pick shows (above about 1e-2 the mode on the orbit is no longer the linear one:
//! on the cantilever's NNM2, NNM11 from 10 thicknesses on). K is the integer that puts `ρ`
//! nearest the mode's discrete linear frequency ratio ([`discrete_frequency`]).
//!
//! ```sh
//! # the paper's 41:1 with NNM11 near 51 Hz on the cantilever's NNM2, every 20th point
//! cargo run --release --example floquet_ratio -- runs.db JOB 11 20
//! ```

use lienm::floquet;
use lienm::integrate::{Columns, Silent};
use lienm::job::{JobSpec, build};
use lienm::nnm::harmonics::discrete_frequency;
use lienm::nnm::shooting::Shooter;
use lienm::store::{Store, checkpoint};

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    let [_, db, job, mode, every] = &args[..] else {
        return Err("usage: floquet_ratio DB JOB MODE EVERY".into());
    };
    let mode: usize = mode.parse().map_err(|_| "MODE: a number")?;
    let every: usize = every.parse().map_err(|_| "EVERY: a number")?;
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().map_err(|e| e.to_string())?;
    let store = rt.block_on(Store::open(db)).map_err(|e| e.to_string())?;
    let row = rt.block_on(store.job(job)).map_err(|e| e.to_string())?;
    let spec = JobSpec::from_json(&row.spec).map_err(|e| e.to_string())?;
    let points = rt.block_on(store.points(job, -1, i64::MAX)).map_err(|e| e.to_string())?;
    let blobs = rt.block_on(store.checkpoints(job)).map_err(|e| e.to_string())?;
    let model = build::model(&spec).map_err(|e| e.to_string())?;
    let m = model.as_ref();
    let n = m.ndof();
    let modes = lienm::modal::linear_modes(m).map_err(|e| e.to_string())?;
    let md = modes.get(mode.wrapping_sub(1)).ok_or("no such mode")?;
    let steps = spec.integration.steps_per_period;
    let mut shooter = Shooter::new(m, steps, spec.integration.rho_inf);
    shooter.half_period = spec.integration.half_period;
    println!("# seq  f [Hz]  E [J]  ratio  |multiplier - block|  |multiplier|");
    for (p, blob) in points.iter().zip(&blobs).step_by(every.max(1)) {
        let cp = checkpoint::decode(blob)?;
        let ev = shooter.evaluate(&cp.q_base, &vec![0.0; n], cp.period_s, Some(Columns::ALL), &mut Silent).map_err(|e| e.to_string())?;
        let phi = shooter.monodromy(&ev).ok_or("no monodromy")?;
        let mu = floquet::multipliers(m, &phi).map_err(|e| e.to_string())?;
        let f = p.frequency_hz;
        let expected = discrete_frequency(md.frequency_hz, f, steps) / f;
        let r = floquet::mode_multiplier(&phi, &mu, &md.shape, m.mass(), md.omega, expected);
        println!("{} {:.4} {:.3e} {:.4} {:.1e} {:.6}", p.seq, f, p.energy_j, r.ratio, r.distance(), r.multiplier.0.hypot(r.multiplier.1));
    }
    Ok(())
}
