//! The semi-discrete mechanical system the engine integrates, on its configuration group:
//! `M v̇ + g_gyr(v) + g_int(q) = 0`, `q̇ = q tilde(v)` nodewise (formulation.md §2.5).
//!
//! The integrator, shooting and continuation see only this trait, so the SE(2) beam (nodes on
//! SE(2)) and the von Karman beam (R^n, the trivial group: exp = +, T = Ad = I) run through the
//! same code. Configurations are flat `f64` arrays in the model's own layout (3 numbers per
//! node for both planar models), which is also what a checkpoint stores.

use crate::linalg::BandMatrix;

/// Role of a free dof, for labelling modes and reading probes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DofRole {
    /// translation along the reference tangent
    Axial,
    /// translation normal to the reference tangent, in the reference plane (the only normal
    /// direction of a planar model; the section's axis 2 on SE(3))
    Transverse,
    /// translation normal to the reference plane (the section's axis 3; SE(3) only)
    Lateral,
    /// rotation about the reference tangent (SE(3) only)
    Twist,
    /// rotation about a normal to the reference tangent
    Rotation,
}

impl DofRole {
    /// A translation normal to the reference tangent, in or out of the reference plane.
    pub fn is_transverse(self) -> bool {
        matches!(self, DofRole::Transverse | DofRole::Lateral)
    }

    pub fn is_translation(self) -> bool {
        matches!(self, DofRole::Axial | DofRole::Transverse | DofRole::Lateral)
    }
}

/// Block-diagonal nodewise operator over the free dofs (`T(x)`, `T^{-1}(x)` or
/// `Ad_{exp(-x)}`), one b x b block per node (b = 3 on SE(2) and R^n, 6 on SE(3)) of which only
/// the free rows and columns are used.
///
/// Blocks are stored flat and column-major, b² numbers per node; every product runs the same
/// loops for any b, so the 3x3 results are those of a `Matrix3` block bit for bit (same
/// products, summed in the same order).
#[derive(Clone, Debug)]
pub struct NodalBlocks {
    /// per node: first free dof, number of free components, their component indices
    layout: Vec<(usize, usize, [usize; 6])>,
    block: usize,
    data: Vec<f64>,
}

impl NodalBlocks {
    /// Layout from `node_dofs[k][c] = Some(free index)` with b = N components per node;
    /// components of a node are contiguous. Blocks start as identities.
    pub fn new<const N: usize>(node_dofs: &[[Option<usize>; N]]) -> Self {
        const { assert!(N <= 6, "nodal blocks hold at most 6 components") };
        let layout = node_dofs
            .iter()
            .map(|d| {
                let mut comps = [0; 6];
                let mut k = 0;
                let mut start = usize::MAX;
                for (c, dof) in d.iter().enumerate() {
                    if let Some(i) = *dof {
                        start = start.min(i);
                        comps[k] = c;
                        k += 1;
                    }
                }
                (if k == 0 { 0 } else { start }, k, comps)
            })
            .collect::<Vec<_>>();
        let mut data = vec![0.0; N * N * layout.len()];
        for b in data.chunks_exact_mut(N * N) {
            for c in 0..N {
                b[c * N + c] = 1.0;
            }
        }
        NodalBlocks { layout, block: N, data }
    }

    pub fn nodes(&self) -> usize {
        self.layout.len()
    }

    /// Components per node, b.
    pub fn block_size(&self) -> usize {
        self.block
    }

    /// Entries the blocks apply (free components squared, summed over nodes).
    pub fn nonzeros(&self) -> usize {
        self.layout.iter().map(|(_, k, _)| k * k).sum()
    }

    /// Block of node k, b² numbers column-major, to be written by the model.
    pub fn block_mut(&mut self, k: usize) -> &mut [f64] {
        let bb = self.block * self.block;
        &mut self.data[k * bb..(k + 1) * bb]
    }

    /// Copies the blocks of `other`, which has the same layout.
    #[track_caller]
    pub fn copy_from(&mut self, other: &NodalBlocks) {
        assert_eq!(self.block, other.block, "nodal blocks of different sizes");
        self.data.copy_from_slice(&other.data);
    }

    /// Per node: (first free dof, free components, their indices) and its block.
    #[inline(always)]
    fn nodes_iter(&self) -> impl Iterator<Item = (&(usize, usize, [usize; 6]), &[f64])> {
        self.layout.iter().zip(self.data.chunks_exact(self.block * self.block))
    }

    /// `y = B x` for one vector of free dofs.
    pub fn apply(&self, x: &[f64], y: &mut [f64]) {
        let nb = self.block;
        for ((start, k, comps), b) in self.nodes_iter() {
            for r in 0..*k {
                let mut s = 0.0;
                for c in 0..*k {
                    s += b[comps[r] + nb * comps[c]] * x[start + c];
                }
                y[start + r] = s;
            }
        }
    }

    /// `y += B x`.
    pub fn apply_add(&self, x: &[f64], y: &mut [f64]) {
        let nb = self.block;
        for ((start, k, comps), b) in self.nodes_iter() {
            for r in 0..*k {
                let mut s = 0.0;
                for c in 0..*k {
                    s += b[comps[r] + nb * comps[c]] * x[start + c];
                }
                y[start + r] += s;
            }
        }
    }

    /// `y = B x` (`add`: `y += B x`) for one chunk of `L` columns
    /// ([`crate::linalg::band::LANES`], or 1 for a single direction).
    #[inline(always)]
    pub fn apply_lanes<const L: usize>(&self, x: &[[f64; L]], y: &mut [[f64; L]], add: bool) {
        match self.block {
            3 => self.apply_lanes_of::<3, L>(x, y, add),
            6 => self.apply_lanes_of::<6, L>(x, y, add),
            _ => self.apply_lanes_of::<0, L>(x, y, add),
        }
    }

    /// [`Self::apply_lanes`] for blocks of `NB` components (0: any): a node whose components
    /// are all free (all but the supports') takes loops of fixed length over a fixed window,
    /// the same sums in the same order as the general loop.
    #[inline(always)]
    fn apply_lanes_of<const NB: usize, const L: usize>(&self, x: &[[f64; L]], y: &mut [[f64; L]], add: bool) {
        let nb = self.block;
        for ((start, k, comps), b) in self.nodes_iter() {
            if NB > 0 && *k == NB {
                let (xs, ys, b) = (&x[*start..*start + NB], &mut y[*start..*start + NB], &b[..NB * NB]);
                for (r, yr) in ys.iter_mut().enumerate() {
                    let mut acc = if add { *yr } else { [0.0; L] };
                    for (c, xc) in xs.iter().enumerate() {
                        let f = b[r + NB * c];
                        for l in 0..L {
                            acc[l] += f * xc[l];
                        }
                    }
                    *yr = acc;
                }
                continue;
            }
            for r in 0..*k {
                let mut acc = if add { y[start + r] } else { [0.0; L] };
                for c in 0..*k {
                    let f = b[comps[r] + nb * comps[c]];
                    let xc = &x[start + c];
                    for l in 0..L {
                        acc[l] += f * xc[l];
                    }
                }
                y[start + r] = acc;
            }
        }
    }

    /// `out = A B` for a band matrix A whose band holds the product (true for any matrix
    /// assembled over elements: B only mixes the dofs of one node).
    ///
    /// Column j = start + c of the product is `Σ_r A[:, start + r] B[r, c]`, summed over r in
    /// order from +0 (a term with a zero factor of A leaves such a sum's bits as they are). It
    /// works on the band storage, column by column: the matrix the integrator forms at every
    /// step of a taped or sensitivity integration.
    pub fn band_times(&self, a: &BandMatrix, out: &mut BandMatrix) {
        assert!(out.n() == a.n() && out.kl() == a.kl() && out.ku() == a.ku(), "band shape mismatch");
        out.set_zero();
        let n = a.n();
        let (kl, ku) = (a.kl(), a.ku());
        let nb = self.block;
        let (src, ld) = a.storage();
        let dst = out.storage_mut();
        for ((start, k, comps), b) in self.nodes_iter() {
            for c in 0..*k {
                let j = start + c;
                let col = &mut dst[j * ld..(j + 1) * ld];
                for r in 0..*k {
                    let brc = b[comps[r] + nb * comps[c]];
                    if brc == 0.0 {
                        continue;
                    }
                    // the rows i0..=i1 both bands hold, of column jj of A into column j:
                    // `A(i, jj)` is at offset ku + i - jj of its column, `out(i, j)` at ku + i - j
                    let jj = start + r;
                    let (i0, i1) = (jj.max(j).saturating_sub(ku), (jj.min(j) + kl).min(n - 1));
                    let a_col = &src[jj * ld..(jj + 1) * ld];
                    let (lo, hi) = (ku + jj.saturating_sub(ku) - jj, ku + (jj + kl).min(n - 1) - jj);
                    let (from_lo, from_hi) = (ku + i0 - jj, ku + i1 - jj);
                    assert!(
                        a_col[lo..from_lo].iter().chain(&a_col[from_hi + 1..=hi]).all(|v| *v == 0.0),
                        "the product of node {start}'s block leaves the band"
                    );
                    let from = &a_col[from_lo..=from_hi];
                    let to = &mut col[ku + i0 - j..=ku + i1 - j];
                    for (o, v) in to.iter_mut().zip(from) {
                        *o += v * brc;
                    }
                }
            }
        }
    }
}

/// A conservative mechanical model on a configuration group.
pub trait Model: Send + Sync {
    /// Number of free dofs n.
    fn ndof(&self) -> usize;

    /// Half-bandwidth of every assembled matrix.
    fn half_bandwidth(&self) -> usize;

    /// Length of a configuration array.
    fn config_len(&self) -> usize;

    /// Reference (undeformed, stress-free) configuration.
    fn reference(&self) -> &[f64];

    /// The coordinate size at which the round-off of a configuration is judged (m): a Newton
    /// correction below 16 ulp of `max(|q|∞, resolution)` is at the floor of what the forces can
    /// tell apart. A model whose configurations hold absolute coordinates has the size of its
    /// coordinates here; one that holds displacements from the reference (the SE(2) beam, the
    /// von Karman beam) has its shortest element, the scale of the reference chords its forces
    /// add the displacements to.
    fn resolution(&self) -> f64 {
        1.0
    }

    /// Converts in place a configuration whose translations are absolute (checkpoints written
    /// before this model held them from the reference: [`Self::absolute_in`]) to this model's
    /// layout. Models that never held absolute translations in another layout leave it.
    fn absolute_to_model(&self, _q: &mut [f64]) {}

    /// Whether a checkpoint written in `layout` holds this model's configuration absolute (to
    /// be converted by [`Self::absolute_to_model`]): the SE(2) beam held absolute translations
    /// until `LNC3`, the SE(3) beam absolute frames until `LNC5`.
    fn absolute_in(&self, layout: crate::nnm::Translations) -> bool {
        layout == crate::nnm::Translations::Absolute
    }

    /// True when the configuration space is R^n (then T = Ad = I and [`Self::nodal`] is unused).
    fn is_vector_space(&self) -> bool;

    /// `out = q ∘ exp(x)` nodewise (x over the free dofs).
    fn retract(&self, q: &[f64], x: &[f64], out: &mut [f64]);

    /// `out = log(q_a^{-1} q_b)` nodewise over the free dofs.
    fn difference(&self, qa: &[f64], qb: &[f64], out: &mut [f64]);

    /// Nodewise operator of `x`: which one is chosen by `op`.
    fn nodal(&self, x: &[f64], op: NodalOp, out: &mut NodalBlocks);

    /// A fresh [`NodalBlocks`] of this model's layout.
    fn nodal_layout(&self) -> NodalBlocks;

    /// Constant mass matrix (banded).
    fn mass(&self) -> &BandMatrix;

    /// Internal forces `g_int(q)` and optionally the stiffness matrix `K_t = ∂g_int/∂q` w.r.t.
    /// right-trivialised perturbations (formulation.md §0, §2.4).
    fn internal(&self, q: &[f64], g: &mut [f64], kt: Option<&mut BandMatrix>);

    /// Gyroscopic forces `g_gyr(v)` and optionally their derivative `C_t`. Returns false (and
    /// writes zeros) for models without them.
    fn gyroscopic(&self, v: &[f64], g: &mut [f64], ct: Option<&mut BandMatrix>) -> bool;

    /// Strain energy of a configuration.
    fn strain_energy(&self, q: &[f64]) -> f64;

    /// Kinetic energy `½ vᵀ M v`.
    fn kinetic_energy(&self, v: &[f64]) -> f64 {
        let mut mv = vec![0.0; v.len()];
        self.mass().mul_vec_add(1.0, v, &mut mv);
        0.5 * v.iter().zip(&mv).map(|(a, b)| a * b).sum::<f64>()
    }

    /// Role of each free dof in the reference configuration.
    fn dof_roles(&self) -> Vec<DofRole>;

    /// Displacement `(axial, transverse)` of the reference-line point at `station = x/L`
    /// (arc length fraction) from its reference position: global `(dx, dy)` for the planar
    /// models; on SE(3) the component along the reference tangent there and the magnitude of
    /// the part normal to it (a spatial probe has no sign of its own).
    fn displacement_at(&self, q: &[f64], station: f64) -> [f64; 2];

    /// Displacement of the reference-line point at `station` in the reference frame there:
    /// along the tangent, the in-plane normal, and the out-of-plane normal (zero for the
    /// planar models).
    fn displacement_local_at(&self, q: &[f64], station: f64) -> [f64; 3] {
        let [dx, dy] = self.displacement_at(q, station);
        [dx, dy, 0.0]
    }

    /// Global positions of the nodes (for shapes), projected on the x-y plane for SE(3).
    fn node_positions(&self, q: &[f64]) -> Vec<[f64; 2]>;

    /// Global positions of the nodes in 3D (z = 0 for the planar models).
    fn node_positions3(&self, q: &[f64]) -> Vec<[f64; 3]> {
        self.node_positions(q).iter().map(|p| [p[0], p[1], 0.0]).collect()
    }

    /// The length that turns a rotation into a displacement in the shooting system's scales
    /// ([`crate::nnm::Shooter::dof_weight`]): a rotation weighs as its angle times this length.
    /// The reference's arc length (the sum of its node-to-node distances), rounded to a power of
    /// two: a beam about 1 m long weighs radians as metres, and a beam of 1 µm its rotations
    /// as µm, instead of a million times its translations (whose residual then goes unmeasured).
    fn rotation_length(&self) -> f64 {
        let p = self.node_positions3(self.reference());
        let arc: f64 = p.windows(2).map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2) + (w[1][2] - w[0][2]).powi(2)).sqrt()).sum();
        if arc.is_normal() { arc.log2().round().exp2() } else { 1.0 }
    }

    /// Whether the model moves in 3D (its shapes have a z and its probes an out-of-plane part).
    fn is_spatial(&self) -> bool {
        false
    }

    /// True when the linear modes must come from the inverted problem
    /// ([`crate::modal::inverted_eigen`]): the direct dense solve resolves eigenvalues only
    /// to about `n ε` of the largest, too coarse for the low modes of a spectrum as wide as
    /// the SE(3) beam's (thin-direction shear modes against rotary inertia).
    fn inverted_modal_problem(&self) -> bool {
        false
    }

    /// Share of a mode's kinetic energy in motion out of the plane of the reference line, for
    /// a spatial model whose reference line is planar; None for the planar models (all their
    /// motion is in the plane) and for a non-planar reference.
    fn out_of_plane_share(&self, _phi: &[f64]) -> Option<f64> {
        None
    }

    /// Generators of the model's continuous symmetries at the state `(q, v)`: each a 2n vector
    /// `[δq; δv]` (right-trivialised increment, velocity change) along which a symmetry moves
    /// the state. Periodic orbits then come in continuous families and shooting needs a
    /// condition against each ([`crate::nnm::PhaseCondition::Poincare`]). None by default.
    fn symmetry_generators(&self, _q: &[f64], _v: &[f64]) -> Vec<Vec<f64>> {
        Vec::new()
    }

    /// The model's state turned by `angle` about its symmetry axis (the symmetry of the first
    /// of [`Self::symmetry_generators`]): `q_out = S q`; false, with `q_out` untouched, for a
    /// model without one.
    fn turn(&self, _angle: f64, _q: &[f64], _q_out: &mut [f64]) -> bool {
        false
    }

    /// The turn's action on a tangent vector over the free dofs: `S(q ∘ exp(x)) = S(q) ∘
    /// exp(out)`, and the body velocities turn alike. The identity for a model without one.
    fn turn_tangent(&self, _angle: f64, x: &[f64], out: &mut [f64]) {
        out.copy_from_slice(x);
    }

    /// The half turn about the axis of a straight reference, when it maps the model onto itself:
    /// as signs on the free dofs, `S(q_ref ∘ exp(d)) = q_ref ∘ exp(s ⊙ d)`, `s` = +1 along the
    /// axis (axial translation, twist) and -1 across it ([`half_turn_signs`]); body velocities
    /// and increments turn alike. On a planar model it is the reflection across the axis. It
    /// fixes the straight reference, turns every strain and body velocity by `Ad` of the half
    /// turn, which a section's principal stiffness and inertia do not see, and maps every support
    /// onto itself (each fixes components, which only change sign). An orbit that is its own
    /// half turn half a period on (an NNM of a straight beam) has the monodromy `(S Φ_{T/2})²`
    /// ([`crate::nnm::Shooter::half_map_apply`]). `None` by default (a curved reference).
    fn half_turn(&self) -> Option<Vec<f64>> {
        None
    }

    /// Configuration reached from the reference by a small displacement `amplitude * φ` of a
    /// mode shape φ (free dofs, local components), by an additive retraction on positions and
    /// angles: applying `exp(aφ)` nodewise would create spurious O(a²) axial strains
    /// (formulation.md §5.2).
    fn displaced(&self, phi: &[f64], amplitude: f64) -> Vec<f64>;
}

/// The signs of the half turn about a straight reference's axis ([`Model::half_turn`]) on dofs
/// of these roles: +1 for the axial translation and the twist, -1 for the translations and
/// rotations across the axis.
pub fn half_turn_signs(roles: &[DofRole]) -> Vec<f64> {
    roles.iter().map(|r| if matches!(r, DofRole::Axial | DofRole::Twist) { 1.0 } else { -1.0 }).collect()
}

/// `S q = q_ref ∘ exp(s ⊙ log(q_ref⁻¹ q))` of the model's half turn ([`Model::half_turn`]);
/// `None` without one.
pub fn half_turned(model: &dyn Model, q: &[f64]) -> Option<Vec<f64>> {
    let s = model.half_turn()?;
    let mut d = vec![0.0; model.ndof()];
    model.difference(model.reference(), q, &mut d);
    d.iter_mut().zip(&s).for_each(|(x, s)| *x *= s);
    let mut out = vec![0.0; model.config_len()];
    model.retract(model.reference(), &d, &mut out);
    Some(out)
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NodalOp {
    /// `T(x)`, the right Jacobian of exp (`LieGroup::rjac`)
    Rjac,
    /// `T(x)^{-1}` (`LieGroup::rjac_inv`)
    RjacInv,
    /// `Ad_{exp(-x)}`
    AdjExpNeg,
}

#[cfg(test)]
mod tests {
    use super::NodalBlocks;
    use crate::linalg::BandMatrix;

    /// `band_times` is the product `A B` entry for entry, each summed over the node's
    /// components in order (the bits of the plain formula), on a block tridiagonal `A` of 3-dof
    /// nodes whose first node is clamped but for its rotation and last node pinned.
    #[test]
    fn band_times_is_the_product_with_the_nodal_blocks() {
        let nodes = 5;
        let mut dofs = Vec::new();
        let mut next = 0;
        for k in 0..nodes {
            let free = match k {
                0 => [false, false, true],
                k if k == nodes - 1 => [false, true, true],
                _ => [true, true, true],
            };
            dofs.push(free.map(|f| {
                f.then(|| {
                    next += 1;
                    next - 1
                })
            }));
        }
        let n = next;
        let node_of: Vec<usize> = (0..n).map(|i| dofs.iter().position(|d| d.contains(&Some(i))).unwrap()).collect();
        let mut seed = 5u64;
        let mut rand = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let mut a = BandMatrix::zeros(n, 5, 5);
        for j in 0..n {
            for i in j.saturating_sub(5)..=(j + 5).min(n - 1) {
                if node_of[i].abs_diff(node_of[j]) <= 1 {
                    a.add(i, j, rand());
                }
            }
        }
        let mut b = NodalBlocks::new(&dofs);
        for k in 0..nodes {
            b.block_mut(k).iter_mut().for_each(|v| *v = rand());
        }
        let mut out = BandMatrix::zeros(n, 5, 5);
        b.band_times(&a, &mut out);
        for i in 0..n {
            for (j, &node) in node_of.iter().enumerate() {
                let comps: Vec<(usize, usize)> = dofs[node].iter().enumerate().filter_map(|(c, d)| d.map(|d| (c, d))).collect();
                let col = comps.iter().position(|(_, d)| *d == j).unwrap();
                let want = comps.iter().fold(0.0, |s, (c, d)| s + a.get(i, *d) * b.block_mut(node)[c + 3 * comps[col].0]);
                assert_eq!(out.get(i, j).to_bits(), want.to_bits(), "({i}, {j})");
            }
        }
    }
}
