//! The Floquet multipliers of a stored SE(3) branch of planar orbits, split by plane: a
//! straight beam whose section is symmetric about both of its axes maps onto itself under the
//! reflection through the orbit's plane, so the perturbations of a planar orbit split exactly
//! into those in its plane (axial, the bending translation and its rotation) and those out of
//! it (the other bending translation and rotation, and the twist), and the monodromy is block
//! diagonal in them. For every point (every `EVERY`-th) this prints the largest |μ| of the whole
//! monodromy, of its out-of-plane block, that block's multipliers nearest +1 and -1 (as turns,
//! `arg μ / 2π`), and the largest coupling entry between the blocks in the energy norm
//! (round-off when the orbit stays in its plane). docs/method.md, "The 1:2 ratio of a 10 mm x
//! 5 mm section".
//!
//! ```sh
//! cargo run --example plane_multipliers -- runs.db JOB [EVERY]
//! ```

mod common;

use lienm::integrate::{Columns, Silent};
use lienm::job::build;
use lienm::linalg::BandMatrix;
use lienm::linalg::dense::balanced_eigenvalues;
use lienm::model::DofRole;

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    let (db, job, every) = match &args[..] {
        [_, db, job] => (db, job, 1),
        [_, db, job, every] => (db, job, every.parse::<usize>().map_err(|_| "EVERY: a number")?.max(1)),
        _ => return Err("usage: plane_multipliers DB JOB [EVERY]".into()),
    };
    let common::StoredBranch { spec, points, checkpoints } = common::stored_branch(db, job)?;
    let model = build::model(&spec).map_err(|e| e.to_string())?;
    let m = model.as_ref();
    let n = m.ndof();
    // each free node's components in order u1 u2 u3 r1 r2 r3 (a cantilever's free nodes keep all six)
    let component: Vec<usize> = m
        .dof_roles()
        .iter()
        .scan(0usize, |rotations, r| {
            Some(match r {
                DofRole::Axial => 0,
                DofRole::Transverse => 1,
                DofRole::Lateral => 2,
                DofRole::Twist => 3,
                DofRole::Rotation => {
                    *rotations += 1;
                    3 + 2 - (*rotations % 2)
                }
            })
        })
        .collect();
    let mut k0 = BandMatrix::zeros(n, m.half_bandwidth(), m.half_bandwidth());
    m.internal(m.reference(), &mut vec![0.0; n], Some(&mut k0));
    let (k0, mass) = (k0.to_dense(), m.mass().to_dense());
    let mut shooter = build::shooter(&spec, m, 1);
    println!("seq frequency_hz tip max|mu| max|mu|_out nearest+1_out(turns) nearest-1_out(turns) coupling");
    let mut out_of_plane: Option<Vec<usize>> = None;
    for (p, cp) in points.iter().zip(&checkpoints).step_by(every) {
        let cp = cp.adopted(m).into_owned();
        if out_of_plane.is_none() {
            // the orbit's plane: that of its larger tip translation
            let x = m.node_positions3(&cp.q_base);
            let (y, z) = x.iter().fold((0.0f64, 0.0f64), |(y, z), x| (y.max(x[1].abs()), z.max(x[2].abs())));
            let other: [usize; 3] = if z > y { [1, 3, 5] } else { [2, 3, 4] };
            out_of_plane = Some((0..n).filter(|&i| other.contains(&component[i])).collect());
        }
        let s = out_of_plane.as_ref().unwrap();
        let ev = shooter
            .evaluate(&cp.q_base, &cp.v_base, &vec![0.0; shooter.unknowns()], cp.period_s, Some(Columns::ALL), &mut Silent)
            .map_err(|e| e.to_string())?;
        let phi = shooter.monodromy(&ev).ok_or("no monodromy")?;
        let mu = lienm::floquet::multipliers(m, &phi).map_err(|e| e.to_string())?;
        // the block on the out-of-plane rows and columns of z = [δq; δv]
        let (nn, ns) = (2 * n, s.len());
        let idx: Vec<usize> = s.iter().copied().chain(s.iter().map(|i| n + i)).collect();
        let sub: Vec<f64> = (0..2 * ns).flat_map(|c| idx.iter().map(|&r| phi[idx[c] * nn + r]).collect::<Vec<_>>()).collect();
        let pick = |a: &[f64]| (0..ns * ns).map(|e| a[s[e / ns] * n + s[e % ns]]).collect::<Vec<f64>>();
        let mu_out = balanced_eigenvalues(&sub, ns, &pick(&k0), &pick(&mass)).map_err(|e| e.to_string())?;
        // coupling in the energy norm: z's rows scaled by sqrt of the diagonal of K0 (δq) and M (δv)
        let w: Vec<f64> = (0..nn).map(|i| if i < n { k0[i * n + i].sqrt() } else { mass[(i - n) * n + i - n].sqrt() }).collect();
        let inside: Vec<bool> = (0..nn).map(|i| s.contains(&(i % n))).collect();
        let (mut coupling, mut norm) = (0.0f64, 0.0f64);
        for c in 0..nn {
            for r in 0..nn {
                let v = (phi[c * nn + r] * w[r] / w[c]).abs();
                norm = norm.max(v);
                if inside[r] != inside[c] {
                    coupling = coupling.max(v);
                }
            }
        }
        let modulus = |v: &[(f64, f64)]| v.iter().map(|(a, b)| a.hypot(*b)).fold(0.0f64, f64::max);
        let nearest = |target: f64| {
            let z = mu_out.iter().min_by(|a, b| (a.0 - target).hypot(a.1).total_cmp(&(b.0 - target).hypot(b.1))).unwrap();
            (z.1.atan2(z.0) / std::f64::consts::TAU, z.0.hypot(z.1))
        };
        let (plus, minus) = (nearest(1.0), nearest(-1.0));
        println!(
            "{} {:.6} {:.3} {:.8} {:.8} {:+.6}(|{:.8}|) {:+.6}(|{:.8}|) {:.1e}",
            p.seq,
            p.frequency_hz,
            p.probes.first().map(|v| v.transverse).unwrap_or(f64::NAN),
            modulus(&mu),
            modulus(&mu_out),
            plus.0,
            plus.1,
            minus.0,
            minus.1,
            coupling / norm
        );
    }
    Ok(())
}
