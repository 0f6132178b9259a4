//! Cross-section and material of the spatial (SE(3)) beam: geometric section constants, the
//! section stiffness `K_c` and inertia `M_c` per unit length in the local frame
//! (formulation.md §2.2, [P] (14), (16)), ordered `[translation; rotation]`.
//!
//! Local axes: 1 is the beam tangent, 2 and 3 are principal axes of the section through its
//! centroid (so the first-moment block of [P] (16) vanishes). A rectangle has its `height_m`
//! along axis 2 and its `width_m` along axis 3: a beam drawn in the (1, 2) plane bends in that
//! plane about axis 3 with `I3 = width height³/12`, which is the planar (SE(2)) beam's
//! `I = b h³/12` with thickness h.

use crate::lie::se3::Vec6;

/// Shear factor of a rectangle in both directions (formulation.md §7: 5/6, the
/// energy-equivalent value for a solid rectangle).
pub const RECTANGLE_SHEAR_FACTOR: f64 = 5.0 / 6.0;

/// Isotropic linear elastic material.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    pub youngs_modulus_pa: f64,
    pub density_kg_m3: f64,
    pub poisson_ratio: f64,
}

impl Material {
    /// `G = E / (2 (1 + ν))`.
    pub fn shear_modulus_pa(&self) -> f64 {
        self.youngs_modulus_pa / (2.0 * (1.0 + self.poisson_ratio))
    }
}

/// Section constants in the local principal axes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Section {
    pub area_m2: f64,
    /// `I2 = ∫ x3² dA` (bending about axis 2)
    pub i2_m4: f64,
    /// `I3 = ∫ x2² dA` (bending about axis 3)
    pub i3_m4: f64,
    /// Saint-Venant torsion constant (free warping)
    pub torsion_m4: f64,
    /// shear factors for shear along axes 2 and 3
    pub shear_factor_2: f64,
    pub shear_factor_3: f64,
}

impl Section {
    /// Solid rectangle, `height_m` along axis 2, `width_m` along axis 3, shear factors 5/6.
    pub fn rectangle(width_m: f64, height_m: f64) -> Self {
        let area = width_m * height_m;
        Section {
            area_m2: area,
            i2_m4: height_m * width_m.powi(3) / 12.0,
            i3_m4: width_m * height_m.powi(3) / 12.0,
            torsion_m4: rectangle_torsion_constant(width_m, height_m),
            shear_factor_2: RECTANGLE_SHEAR_FACTOR,
            shear_factor_3: RECTANGLE_SHEAR_FACTOR,
        }
    }

    /// Section given by its constants (any shape with principal centroidal axes 2, 3).
    pub fn explicit(area_m2: f64, i2_m4: f64, i3_m4: f64, torsion_m4: f64, shear_factor_2: f64, shear_factor_3: f64) -> Self {
        Section { area_m2, i2_m4, i3_m4, torsion_m4, shear_factor_2, shear_factor_3 }
    }

    /// Polar moment `I2 + I3` (the torsional inertia per unit ρ; warping inertia neglected).
    pub fn polar_m4(&self) -> f64 {
        self.i2_m4 + self.i3_m4
    }

    pub fn stiffness(&self, m: &Material) -> SectionStiffness3 {
        let (e, g, a) = (m.youngs_modulus_pa, m.shear_modulus_pa(), self.area_m2);
        SectionStiffness3 {
            ea: e * a,
            ga2: self.shear_factor_2 * g * a,
            ga3: self.shear_factor_3 * g * a,
            gj: g * self.torsion_m4,
            ei2: e * self.i2_m4,
            ei3: e * self.i3_m4,
        }
    }

    pub fn inertia(&self, m: &Material) -> SectionInertia3 {
        let rho = m.density_kg_m3;
        SectionInertia3 { rho_a: rho * self.area_m2, rho_i2: rho * self.i2_m4, rho_i3: rho * self.i3_m4 }
    }
}

/// Saint-Venant torsion constant of a solid `a x b` rectangle, by the series of the Prandtl
/// stress function (Timoshenko & Goodier, *Theory of Elasticity*, 3rd ed., ch. 10, torsion of
/// rectangular bars), with `a ≥ b`:
/// `J = (a b³/3) [1 - (192/π⁵)(b/a) Σ_{n odd} tanh(nπa/(2b))/n⁵]`.
/// Truncated after n = 601: with `tanh ≤ 1` the tail is below `Σ_{n>601} n⁻⁵ < 1/(8·601⁴) ≈ 1e-12`
/// of a sum close to 1, so J is exact to round-off.
pub fn rectangle_torsion_constant(width_m: f64, height_m: f64) -> f64 {
    let (a, b) = if width_m >= height_m { (width_m, height_m) } else { (height_m, width_m) };
    let mut sum = 0.0;
    let mut n = 1;
    while n <= 601 {
        let nf = n as f64;
        sum += (nf * std::f64::consts::PI * a / (2.0 * b)).tanh() / nf.powi(5);
        n += 2;
    }
    a * b.powi(3) / 3.0 * (1.0 - 192.0 / std::f64::consts::PI.powi(5) * (b / a) * sum)
}

/// Section stiffness `K_c = diag(EA, k2 GA, k3 GA, GJ, EI2, EI3)` (formulation.md §2.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SectionStiffness3 {
    pub ea: f64,
    pub ga2: f64,
    pub ga3: f64,
    pub gj: f64,
    pub ei2: f64,
    pub ei3: f64,
}

impl SectionStiffness3 {
    pub fn diag(&self) -> Vec6 {
        Vec6::new(self.ea, self.ga2, self.ga3, self.gj, self.ei2, self.ei3)
    }
}

/// Section inertia per unit length `M_c = diag(ρA, ρA, ρA, ρ(I2+I3), ρI2, ρI3)` (formulation.md
/// §2.2): translational mass, then the rotational inertia about the axes 1 (polar), 2, 3.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SectionInertia3 {
    pub rho_a: f64,
    pub rho_i2: f64,
    pub rho_i3: f64,
}

impl SectionInertia3 {
    pub fn diag(&self) -> Vec6 {
        Vec6::new(self.rho_a, self.rho_a, self.rho_a, self.rho_i2 + self.rho_i3, self.rho_i2, self.rho_i3)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn steel() -> Material {
        Material { youngs_modulus_pa: 2.1e11, density_kg_m3: 7850.0, poisson_ratio: 0.3 }
    }

    /// `β = J/(a b³)` against the tabulated values (Timoshenko & Goodier's table for the
    /// torsion of rectangular bars; Roark gives 2.25 a⁴ for a square of side 2a, i.e. 0.1406).
    #[test]
    fn torsion_constant_of_square_and_two_to_one_rectangle() {
        let b = 0.01;
        let square = rectangle_torsion_constant(b, b) / b.powi(4);
        assert!((square - 0.1406).abs() < 5e-5, "square β = {square}");
        let two = rectangle_torsion_constant(2.0 * b, b) / (2.0 * b * b.powi(3));
        assert!((two - 0.2287).abs() < 5e-5, "2:1 β = {two}");
        // argument order does not matter
        assert_eq!(rectangle_torsion_constant(b, 2.0 * b), rectangle_torsion_constant(2.0 * b, b));
    }

    /// Thin strip: `J → (b t³/3)(1 - 0.630249 t/b)`; the neglected terms are O(e^{-π b/t}).
    #[test]
    fn torsion_constant_thin_strip_limit() {
        let t = 1e-3;
        for ratio in [10.0, 100.0, 1000.0] {
            let b = ratio * t;
            let j = rectangle_torsion_constant(b, t);
            let strip = b * t.powi(3) / 3.0;
            let asymptotic = strip * (1.0 - 0.630_248_876 / ratio);
            assert!(((j - asymptotic) / strip).abs() < 1e-9, "b/t = {ratio}: {j} vs {asymptotic}");
            assert!((j / strip - 1.0).abs() < 0.64 / ratio);
        }
    }

    #[test]
    fn rectangle_constants_and_orientation() {
        let s = Section::rectangle(0.005, 0.010);
        assert!((s.area_m2 - 5e-5).abs() < 1e-18);
        // height (10 mm) along axis 2: the strong axis is 3
        assert!((s.i3_m4 - 0.005 * 0.01f64.powi(3) / 12.0).abs() < 1e-22);
        assert!((s.i2_m4 - 0.01 * 0.005f64.powi(3) / 12.0).abs() < 1e-22);
        assert!((s.i3_m4 / s.i2_m4 - 4.0).abs() < 1e-12);
    }

    #[test]
    fn stiffness_and_inertia_diagonals() {
        let m = steel();
        assert!((m.shear_modulus_pa() - 2.1e11 / 2.6).abs() < 1e-3);
        let s = Section::explicit(1e-4, 2e-9, 3e-9, 4e-9, 0.8, 0.9);
        let k = s.stiffness(&m).diag();
        let g = m.shear_modulus_pa();
        let want = Vec6::new(2.1e11 * 1e-4, 0.8 * g * 1e-4, 0.9 * g * 1e-4, g * 4e-9, 2.1e11 * 2e-9, 2.1e11 * 3e-9);
        assert!((k - want).norm() < 1e-9 * want.norm());
        let i = s.inertia(&m).diag();
        let want = 7850.0 * Vec6::new(1e-4, 1e-4, 1e-4, 5e-9, 2e-9, 3e-9);
        assert!((i - want).norm() < 1e-15 * want.norm());
    }
}
