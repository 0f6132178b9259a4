//! Whether the numbers a spec leads to fit in f64 with room to spare (docs/spec.md, "Units").
//!
//! Every field can be legal on its own while their combination is not: a modulus of 2e-139 Pa
//! with steel's density gives a period of 1e73 s, and the time step's stiffness terms `β' K`
//! (β' = 1/(β h²)) come out near 1e-285, where the sensitivities' products underflow and
//! shooting converges onto orbits that do not move. The model is not scaled internally, so
//! such a spec is refused here, naming the input furthest from ordinary units, before any
//! model is built. The estimates are orders of magnitude (a beam of `elements` equal elements,
//! its `nnm.mode`-th bending frequency from the clamped-clamped formula); the bounds leave
//! about 1e100 of headroom for the amplitudes and sensitivities they multiply.

use super::spec::{JobSpec, SpecError};

/// The element stiffnesses and masses, and the time step's terms, must lie within
/// `10^±RANGE` (a factor 1e108 inside f64's normal range).
const RANGE: f64 = 200.0;

/// The stiffness and mass terms of one element, the bending frequency of the spec's mode and
/// the time step's `β' = 4/h²` (trapezoidal rule), as base-10 logarithms (so that an estimate
/// beyond f64's range is still a number): `(name, log10 value)`.
fn terms(spec: &JobSpec) -> Vec<(&'static str, f64)> {
    let b = &spec.beam;
    let lg = f64::log10;
    let (e, rho) = (lg(b.material.youngs_modulus_pa), lg(b.material.density_kg_m3));
    let g = lg(spec.shear_modulus_pa() * b.section.shear_factor);
    let (a, i) = (lg(b.section.area_m2), lg(b.section.second_moment_m4));
    let element = if b.members.is_empty() {
        lg(b.length_m) - lg(b.elements as f64)
    } else {
        b.members.iter().map(|m| lg(m.length_m) - lg(m.elements as f64)).fold(f64::INFINITY, f64::min)
    };
    let length = lg(b.length_m);
    let k = [("EA/h", e + a - element), ("k G A/h", g + a - element), ("EI/h", e + i - element), ("EI/h^3", e + i - 3.0 * element)];
    let m = [("rho A h", rho + a + element), ("rho I h", rho + i + element)];
    // ω ≈ ((n + 1/2) π / L)² sqrt(EI/ρA), n = nnm.mode
    let n = spec.nnm.mode.max(1) as f64;
    let omega = 2.0 * lg((n + 0.5) * std::f64::consts::PI) - 2.0 * length + 0.5 * (e + i - rho - a);
    // h = 2π/(ω N), β' = 1/(β h²) with β = 1/4
    let steps = lg(spec.integration.steps_per_period as f64);
    let beta_prime = lg(4.0) + 2.0 * (omega + steps - lg(std::f64::consts::TAU));
    let mut out: Vec<(&'static str, f64)> = k.iter().chain(&m).copied().collect();
    out.push(("the mode's circular frequency", omega));
    out.push(("beta' = 4/h^2 of the time step", beta_prime));
    out.extend(k.iter().map(|&(_, v)| ("beta' x stiffness", beta_prime + v)));
    out.extend(m.iter().map(|&(_, v)| ("beta' x mass", beta_prime + v)));
    out
}

/// Refuses a spec whose stiffness, mass or time-step terms leave `10^±200`.
pub fn check(spec: &JobSpec) -> Result<(), SpecError> {
    let Some((what, v)) = terms(spec).into_iter().find(|(_, v)| !(v.abs() <= RANGE)) else { return Ok(()) };
    let b = &spec.beam;
    // the input furthest from ordinary units (E 1e11 Pa, ρ 1e4 kg/m³, L 1 m) takes the blame
    let inputs = [
        ("beam.material.youngs_modulus_pa", (b.material.youngs_modulus_pa.log10() - 11.0).abs()),
        ("beam.material.density_kg_m3", (b.material.density_kg_m3.log10() - 4.0).abs()),
        ("beam.length_m", b.length_m.log10().abs()),
        ("beam.section.area_m2", (b.section.area_m2.log10() + 4.0).abs()),
        ("beam.section.second_moment_m4", (b.section.second_moment_m4.log10() + 9.0).abs()),
    ];
    let field = inputs.iter().max_by(|x, y| x.1.total_cmp(&y.1)).map_or("beam", |x| x.0);
    Err(SpecError::new(
        field,
        format!(
            "with E = {:e} Pa, rho = {:e} kg/m3, L = {:e} m, A = {:e} m2 and I = {:e} m4 the integration's {what} is about 1e{v:.0}, \
             beyond the 1e-{RANGE:.0}..1e{RANGE:.0} that f64 carries with its sensitivities: give the spec in other units \
             (e.g. mm, N, MPa and t/mm3), scaled so that these numbers come nearer 1",
            b.material.youngs_modulus_pa, b.material.density_kg_m3, b.length_m, b.section.area_m2, b.section.second_moment_m4
        ),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cc() -> JobSpec {
        JobSpec::from_json(include_str!("../../jobs/cc-nnm1-se2.json")).unwrap()
    }

    /// Every bundled job's terms lie within 1e±60, the paper's beam's within 1e±20.
    #[test]
    fn the_bundled_jobs_are_far_inside() {
        for entry in std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/jobs")).unwrap() {
            let path = entry.unwrap().path();
            let Ok(spec) = JobSpec::from_json(&std::fs::read_to_string(&path).unwrap()) else { continue };
            let worst = terms(&spec).iter().fold(0.0f64, |m, (_, v)| m.max(v.abs()));
            assert!(worst < 60.0, "{}: 1e{worst:.0}", path.display());
        }
        let worst = terms(&cc()).iter().fold(0.0f64, |m, (_, v)| m.max(v.abs()));
        assert!(worst < 20.0, "1e{worst:.0}");
    }

    /// The extremes: a modulus 1e150 times steel's either way is refused (its period is
    /// 1e73 s or 1e-77 s while the stiffness is not rescaled with it), naming the modulus; a
    /// density 1e150 times steel's either way is not (the same periods, but the mass terms
    /// carry the time step's scale); nor are lengths scaled by 1e-6 or 1e6; the largest f64
    /// modulus and a length of 1e-300 m are refused.
    #[test]
    fn the_extremes_are_refused_or_not_by_their_products() {
        let refused = |edit: &dyn Fn(&mut JobSpec)| {
            let mut s = cc();
            edit(&mut s);
            check(&s).err()
        };
        for factor in [1e150, 1e-150] {
            let e = refused(&|s| s.beam.material.youngs_modulus_pa *= factor).expect("refused");
            assert_eq!(e.field, "beam.material.youngs_modulus_pa", "{e}");
            assert!(e.message.contains("other units"), "{e}");
            assert!(refused(&|s| s.beam.material.density_kg_m3 *= factor).is_none());
        }
        for scale in [1e-6, 1e6] {
            let e = refused(&|s| {
                let b = &mut s.beam;
                b.length_m *= scale;
                b.section.area_m2 *= scale * scale;
                b.section.second_moment_m4 *= scale.powi(4);
                b.section.thickness_m *= scale;
            });
            assert!(e.is_none(), "{e:?}");
        }
        assert_eq!(refused(&|s| s.beam.material.youngs_modulus_pa = f64::MAX).unwrap().field, "beam.material.youngs_modulus_pa");
        assert_eq!(refused(&|s| s.beam.length_m = 1e-300).unwrap().field, "beam.length_m");
    }
}
