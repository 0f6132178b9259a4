//! The assembled SE(3) beam: a chain of nodes on SE(3) (6 dofs each, `[translation; rotation]`
//! in the node's frame), fixed components removed, element forces, tangents and inertia
//! scattered into banded free-dof matrices. Implements [`Model`] with 6x6 nodal blocks.
//!
//! A frame of straight members meeting at rigid joints is the same chain: the node at a joint
//! keeps the frame of the member that ends there, and the first element of the next member
//! sees it through a constant offset (se3-pitfalls.md §6), so every element stays straight.
//!
//! A configuration is a flat array of 12 numbers per node: the node's motion from its reference
//! frame `H0`, `G = H0^{-1} H` ([`Motion`]), as its translation `R0ᵀ (x - x0)` and then its
//! rotation less the identity, `R0ᵀ R - I`, column by column. Increments are applied on the
//! right (`H ∘ exp(h)`, so `G ∘ exp(h)`), so rotations never pass through a parametrisation
//! (not even `log(H0^{-1} H)`, which breaks past π: se3-pitfalls.md §2) and a node may turn any
//! number of times.
//!
//! Why the motion and not `H`: an orbit is resolved to the round-off of what its forces are
//! computed from (docs/method.md, "Tiny amplitudes"). Absolute positions (of order the beam's
//! length) and rotations (entries of order 1 in any frame but the reference's) carry `ε L` and
//! `ε` of round-off into every element's strain; the motion of a resting node is exactly zero
//! and keeps the digits of a tiny one, and the element strain is formed from the motions
//! ([`Se3Beam::element_change`]). It is the SE(3) analogue of the SE(2) beam's translations from
//! the reference: there the rotation is one angle, whose round-off is relative already.

use super::geometry::Support;
use super::mass::MassKind;
use super::se3_element::{Mat12, Se3Element, Se3Inertia, Vec12, nodal_operator};
use super::section::{Material, Section, SectionInertia3, SectionStiffness3};
use crate::lie::LieGroup;
use crate::lie::se3::Mat6;
use crate::lie::se3::{Se3, Vec6, so3_expm1, so3_log, so3_rjac, so3_rjac_change, so3_rjac_inv, so3_rjac_inv_change};
use crate::linalg::BandMatrix;
use crate::linalg::dense::DenseError;
use crate::modal::inverted_eigen;
use crate::model::{DofRole, Model, NodalBlocks, NodalOp};
use crate::nnm::Translations;
use nalgebra::{Matrix3, Vector3};

/// Numbers per node in a configuration array.
pub const NODE_LEN: usize = 12;

/// Which nodal components are free and their index among the free dofs; nodes are numbered
/// along the chain, so every assembled matrix is banded (half-bandwidth 11).
#[derive(Clone, Debug, PartialEq)]
pub struct DofMap6 {
    pub node_dofs: Vec<[Option<usize>; 6]>,
    pub n: usize,
}

impl DofMap6 {
    /// End supports in 3D, as the fixed components of the end nodes (clamped fixes all six,
    /// pinned the three translations).
    pub fn chain(nodes: usize, start: Fixed6, end: Fixed6) -> Self {
        let mut node_dofs = Vec::with_capacity(nodes);
        let mut n = 0;
        for i in 0..nodes {
            let fixed = if i == 0 {
                start.0
            } else if i == nodes - 1 {
                end.0
            } else {
                [false; 6]
            };
            let mut d = [None; 6];
            for (slot, _) in d.iter_mut().zip(fixed).filter(|(_, f)| !f) {
                *slot = Some(n);
                n += 1;
            }
            node_dofs.push(d);
        }
        DofMap6 { node_dofs, n }
    }

    /// The 12 dof indices of the element between nodes `a` and `b`.
    pub fn element(&self, a: usize, b: usize) -> [Option<usize>; 12] {
        let mut m = [None; 12];
        m[..6].copy_from_slice(&self.node_dofs[a]);
        m[6..].copy_from_slice(&self.node_dofs[b]);
        m
    }

    /// Half-bandwidth of any matrix assembled over elements `(i, i+1)`.
    pub fn bandwidth(&self) -> usize {
        (0..self.node_dofs.len().saturating_sub(1))
            .filter_map(|i| {
                let e = self.element(i, i + 1);
                let lo = e.iter().flatten().min()?;
                let hi = e.iter().flatten().max()?;
                Some(hi - lo)
            })
            .max()
            .unwrap_or(0)
    }
}

/// Fixed components `[u1, u2, u3, ω1, ω2, ω3]` of a support node, in its reference frame.
/// Removing a component keeps the node on `H0 exp(free part)` only if the free components
/// span a Lie subalgebra of se(3) ([`Fixed6::is_subgroup`]); otherwise repeated increments
/// would drift into the fixed directions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Fixed6(pub [bool; 6]);

impl From<Support> for Fixed6 {
    fn from(s: Support) -> Self {
        match s {
            Support::Clamped => Fixed6([true; 6]),
            Support::Pinned => Fixed6([true, true, true, false, false, false]),
            Support::Free => Fixed6([false; 6]),
        }
    }
}

impl Fixed6 {
    /// Whether the free components span a subalgebra (`[a, b]` of free twists stays free):
    /// any translations alone; all rotations with all or no translations; one rotation about
    /// axis c with translations invariant under it (along c, and both or neither of the other
    /// two). Two free rotations without the third never close (`[ω_a, ω_b]` is the third).
    pub fn is_subgroup(&self) -> bool {
        let free: Vec<bool> = self.0.iter().map(|f| !f).collect();
        let rot = free[3..].iter().filter(|f| **f).count();
        let tr = free[..3].iter().filter(|f| **f).count();
        match rot {
            0 => true,
            3 => tr == 0 || tr == 3,
            1 => {
                let c = (0..3).find(|c| free[3 + c]).unwrap_or(0);
                free[(c + 1) % 3] == free[(c + 2) % 3]
            }
            _ => false,
        }
    }
}

/// One straight member of a frame: its direction, length, element count and the reference
/// vector whose part normal to the member is the section's axis 2.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Member {
    pub direction: Vector3<f64>,
    pub length: f64,
    pub elements: usize,
    pub reference: Vector3<f64>,
}

/// Reference node frames and element offsets of a polyline frame from `origin`: node frames
/// along each member as [`straight_frames`]; the joint node keeps the frame of the member that
/// ends there, and the first element of the next member gets the offset
/// `C = R_prevᵀ R_next` (a pure rotation, the joint's position is shared), so its end frames
/// are parallel and it is straight (se3-pitfalls.md §6). None if a member's reference vector
/// is parallel to it, or it has no elements.
pub fn polyline_frames(origin: Vector3<f64>, members: &[Member]) -> Option<(Vec<Se3>, Vec<Option<Se3>>)> {
    let mut nodes: Vec<Se3> = Vec::new();
    let mut offsets = Vec::new();
    let mut start = origin;
    for m in members {
        if m.elements == 0 {
            return None;
        }
        let frames = straight_frames(start, m.direction, m.reference, m.length, m.elements)?;
        match nodes.last() {
            None => {
                nodes.push(frames[0]);
                offsets.push(None);
            }
            Some(joint) => {
                let c = Se3 { r: joint.r.transpose() * frames[0].r, x: Vector3::zeros() };
                let identity = (c.r - Matrix3::identity()).abs().max() == 0.0;
                offsets.push((!identity).then_some(c));
            }
        }
        nodes.extend_from_slice(&frames[1..]);
        offsets.extend(std::iter::repeat_n(None, m.elements - 1));
        start = frames[m.elements].x;
    }
    Some((nodes, offsets))
}

/// Reference frames of a straight beam from `origin` along `direction`: axis 1 is the
/// direction, axis 2 the part of `reference` normal to it (the section's height direction),
/// axis 3 completes the right-handed frame. None if `reference` is parallel to `direction`.
pub fn straight_frames(origin: Vector3<f64>, direction: Vector3<f64>, reference: Vector3<f64>, length: f64, elements: usize) -> Option<Vec<Se3>> {
    let e1 = direction.try_normalize(1e-12)?;
    let e2 = (reference - reference.dot(&e1) * e1).try_normalize(1e-9 * reference.norm())?;
    let r = Matrix3::from_columns(&[e1, e2, e1.cross(&e2)]);
    Some((0..=elements).map(|i| Se3 { r, x: origin + e1 * (length * i as f64 / elements as f64) }).collect())
}

/// Physical description of a spatial beam.
#[derive(Clone, Debug)]
pub struct Se3BeamParams {
    /// reference frames of the nodes, in chain order
    pub nodes: Vec<Se3>,
    /// per element, the constant offset `C_A` of its start frame from its start node's,
    /// `H_e = H_A C_A` (frames; empty or None: the node's own frame)
    pub offsets: Vec<Option<Se3>>,
    pub start: Fixed6,
    pub end: Fixed6,
    pub section: Section,
    pub material: Material,
    pub mass: MassKind,
}

/// Dominant motion of a linear mode, from its kinetic energy per component.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModeKind3 {
    Axial,
    /// displacement along axis 2, rotation about axis 3
    BendingAbout3,
    /// displacement along axis 3, rotation about axis 2
    BendingAbout2,
    Torsion,
}

/// A linear mode: frequency and M-orthonormal shape over the free dofs.
#[derive(Clone, Debug)]
pub struct Mode3 {
    pub frequency_hz: f64,
    pub kind: ModeKind3,
    pub shape: Vec<f64>,
}

/// A geometrically exact spatial beam on SE(3).
#[derive(Clone, Debug)]
pub struct Se3Beam {
    pub dofs: DofMap6,
    pub elements: Vec<Se3Element>,
    pub stiffness: SectionStiffness3,
    pub section_inertia: SectionInertia3,
    /// per element, the start offset `C_A` and `Ad_{C_A^{-1}}` (`δh_e = Ad_{C^{-1}} δh_A`)
    pub(super) offsets: Vec<Option<(Se3, Mat6)>>,
    inertia: Vec<Se3Inertia>,
    mass: BandMatrix,
    /// all zeros: every node at rest in its reference frame
    reference: Vec<f64>,
    /// the reference node frames `H0_k`
    frames: Vec<Se3>,
    /// per element, its reference relative frame `E0 = (H0_A C_A)^{-1} H0_B = exp(d0)`
    relative0: Vec<Se3>,
}

/// A node's motion from its reference frame, `G = H0^{-1} H = (I + m, u)` (module doc): the
/// rotation is held as `m = R0ᵀ R - I`, so that a small one keeps its digits on the diagonal.
/// The group operations below keep the identity out of every sum.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Motion {
    /// translation, in the reference frame's axes
    pub u: Vector3<f64>,
    /// rotation less the identity
    pub m: Matrix3<f64>,
}

impl Motion {
    pub const REST: Motion = Motion { u: Vector3::new(0.0, 0.0, 0.0), m: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0) };

    /// Node k's motion in configuration q.
    pub fn of(q: &[f64], k: usize) -> Motion {
        let c = &q[NODE_LEN * k..NODE_LEN * (k + 1)];
        Motion { u: Vector3::new(c[0], c[1], c[2]), m: Matrix3::from_column_slice(&c[3..12]) }
    }

    pub fn write(&self, q: &mut [f64], k: usize) {
        let c = &mut q[NODE_LEN * k..NODE_LEN * (k + 1)];
        c[..3].copy_from_slice(self.u.as_slice());
        c[3..].copy_from_slice(self.m.as_slice());
    }

    /// The motion `H0^{-1} H` of a frame H from the reference frame `h0`. `R0ᵀ (R - R0)`: the
    /// difference of two close rotations is exact, so nothing is lost that `H` held.
    pub fn from_frame(h0: &Se3, h: &Se3) -> Motion {
        let rt = h0.r.transpose();
        Motion { u: rt * (h.x - h0.x), m: rt * (h.r - h0.r) }
    }

    /// The frame `H0 G` that this motion moves the reference frame `h0` to.
    pub fn frame(&self, h0: &Se3) -> Se3 {
        Se3 { r: h0.r + h0.r * self.m, x: h0.x + h0.r * self.u }
    }

    /// `G` as a group element (the identity formed: for what needs no small digits).
    pub fn to_se3(&self) -> Se3 {
        Se3 { r: Matrix3::identity() + self.m, x: self.u }
    }

    /// `G ∘ exp(h)`: `m' = m + e + m e` with `e = exp_SO3(Ω) - I`, `u' = u + t + m t`.
    pub fn rplus(&self, h: &Vec6) -> Motion {
        let w = h.fixed_rows::<3>(3).into_owned();
        let e = crate::lie::se3::so3_expm1(&w);
        let t = crate::lie::se3::so3_rjac(&w).transpose() * h.fixed_rows::<3>(0);
        Motion { u: self.u + t + self.m * t, m: self.m + e + self.m * e }
    }

    /// `G_a^{-1} G_b`, the relative frame of two motions of the same reference frame (its
    /// rotation `I + mₐᵀ + m_b + mₐᵀ m_b` summed before the identity is added).
    pub fn between(&self, o: &Motion) -> Se3 {
        let at = self.m.transpose();
        Se3 { r: Matrix3::identity() + (at + o.m + at * o.m), x: (o.u - self.u) + at * (o.u - self.u) }
    }

    /// `C^{-1} G C`: the same motion seen from the frame `H0 C` (an element's offset start).
    pub fn conjugated(&self, c: &Se3) -> Motion {
        let ct = c.r.transpose();
        Motion { u: ct * (self.u + self.m * c.x), m: ct * self.m * c.r }
    }
}

fn scatter_vector(map: &[Option<usize>; 12], ge: &Vec12, g: &mut [f64]) {
    for (r, i) in map.iter().enumerate() {
        if let Some(i) = i {
            g[*i] += ge[r];
        }
    }
}

fn scatter_matrix(map: &[Option<usize>; 12], ke: &Mat12, k: &mut BandMatrix) {
    for (c, j) in map.iter().enumerate() {
        let Some(j) = j else { continue };
        for (r, i) in map.iter().enumerate() {
            if let Some(i) = i {
                k.add(*i, *j, ke[(r, c)]);
            }
        }
    }
}

/// Element vector from the node components: `v_e,A = Ad_{C^{-1}} v_A` (offset start).
fn to_element_vec(offset: Option<&(Se3, Mat6)>, v: &mut Vec12) {
    if let Some((_, b)) = offset {
        let va = *b * v.fixed_rows::<6>(0);
        v.fixed_rows_mut::<6>(0).copy_from(&va);
    }
}

/// Element forces to node components: `g_A = Ad_{C^{-1}}ᵀ g_e,A` (virtual work).
fn to_node_vec(offset: Option<&(Se3, Mat6)>, g: &mut Vec12) {
    if let Some((_, b)) = offset {
        let ga = b.transpose() * g.fixed_rows::<6>(0);
        g.fixed_rows_mut::<6>(0).copy_from(&ga);
    }
}

/// Element matrix to node components: `Bᵀ K_e B` with `B = blkdiag(Ad_{C^{-1}}, I)`; C is
/// constant, so the transformation adds no geometric term.
fn to_node_matrix(offset: Option<&(Se3, Mat6)>, k: &mut Mat12) {
    if let Some((_, b)) = offset {
        let rows = b.transpose() * k.fixed_view::<6, 12>(0, 0);
        k.fixed_view_mut::<6, 12>(0, 0).copy_from(&rows);
        let cols = k.fixed_view::<12, 6>(0, 0) * *b;
        k.fixed_view_mut::<12, 6>(0, 0).copy_from(&cols);
    }
}

impl Se3Beam {
    pub fn new(p: Se3BeamParams) -> Self {
        let nn = p.nodes.len();
        let dofs = DofMap6::chain(nn, p.start, p.end);
        let offsets: Vec<Option<(Se3, Mat6)>> =
            (0..nn - 1).map(|i| p.offsets.get(i).copied().flatten().map(|c| (c, crate::lie::se3::adj(&c.inverse())))).collect();
        let starts: Vec<Se3> = (0..nn - 1).map(|i| offsets[i].map_or(p.nodes[i], |(c, _)| p.nodes[i].compose(&c))).collect();
        let elements: Vec<Se3Element> = (0..nn - 1).map(|i| Se3Element::new(i, i + 1, &starts[i], &p.nodes[i + 1])).collect();
        let relative0 = (0..nn - 1).map(|i| starts[i].between(&p.nodes[i + 1])).collect();
        let section_inertia = p.section.inertia(&p.material);
        let inertia: Vec<Se3Inertia> = elements.iter().map(|e| Se3Inertia::new(p.mass, e, &section_inertia)).collect();
        let w = dofs.bandwidth();
        let mut mass = BandMatrix::zeros(dofs.n, w, w);
        for (i, (e, m)) in elements.iter().zip(&inertia).enumerate() {
            let mut me = m.mass;
            to_node_matrix(offsets[i].as_ref(), &mut me);
            scatter_matrix(&dofs.element(e.a, e.b), &me, &mut mass);
        }
        let reference = vec![0.0; NODE_LEN * nn];
        Se3Beam { dofs, elements, stiffness: p.section.stiffness(&p.material), section_inertia, offsets, inertia, mass, reference, frames: p.nodes, relative0 }
    }

    /// Node k's reference frame `H0_k`.
    pub fn reference_frame(&self, k: usize) -> &Se3 {
        &self.frames[k]
    }

    /// Node k's frame in configuration q (absolute: `H0_k G_k`).
    pub fn node_frame(&self, q: &[f64], k: usize) -> Se3 {
        Motion::of(q, k).frame(&self.frames[k])
    }

    /// Places node k at the (absolute) frame h in configuration q.
    pub fn set_node_frame(&self, q: &mut [f64], k: usize, h: &Se3) {
        Motion::from_frame(&self.frames[k], h).write(q, k);
    }

    pub fn ndof(&self) -> usize {
        self.dofs.n
    }

    pub fn half_bandwidth(&self) -> usize {
        self.dofs.bandwidth()
    }

    pub fn reference(&self) -> &[f64] {
        &self.reference
    }

    pub fn config_len(&self) -> usize {
        self.reference.len()
    }

    pub fn nodes(&self) -> usize {
        self.dofs.node_dofs.len()
    }

    /// Nodal vector (6 components, zeros where fixed) of node k from a free-dof vector.
    pub fn node_vec(&self, x: &[f64], k: usize) -> Vec6 {
        let d = &self.dofs.node_dofs[k];
        Vec6::from_fn(|c, _| d[c].map_or(0.0, |i| x[i]))
    }

    /// Element vector (node components) of element `i`, before any offset.
    fn element_vec(&self, x: &[f64], e: &Se3Element) -> Vec12 {
        let mut v = Vec12::zeros();
        v.fixed_rows_mut::<6>(0).copy_from(&self.node_vec(x, e.a));
        v.fixed_rows_mut::<6>(6).copy_from(&self.node_vec(x, e.b));
        v
    }

    /// Element `i`'s start node's motion seen from its start frame `H0_A C_A`,
    /// `Ĝ_A = C_A^{-1} G_A C_A` (so that `H_A C_A = (H0_A C_A) Ĝ_A`), and its end node's.
    fn element_motions(&self, q: &[f64], i: usize) -> (Motion, Motion) {
        let e = &self.elements[i];
        let a = Motion::of(q, e.a);
        (self.offsets[i].map_or(a, |(c, _)| a.conjugated(&c)), Motion::of(q, e.b))
    }

    /// Element `i`'s reference start frame `H0_A C_A`.
    fn start_frame(&self, i: usize) -> Se3 {
        let h0 = &self.frames[self.elements[i].a];
        self.offsets[i].map_or(*h0, |(c, _)| h0.compose(&c))
    }

    /// Relative configuration `d = log((H_A C_A)^{-1} H_B)` of element `i` from the absolute
    /// end frames (the tests' check of [`Self::element_change`]).
    #[cfg(test)]
    fn element_relative(&self, q: &[f64], i: usize) -> Vec6 {
        let (a, _) = self.element_motions(q, i);
        super::se3_element::relative(&a.frame(&self.start_frame(i)), &self.node_frame(q, self.elements[i].b))
    }

    /// Element `i`'s relative configuration `d` and its change from the reference `d - d0`,
    /// formed from the nodes' motions so that a tiny motion's strain keeps its digits (in
    /// `d - d0` directly the round-off of the chord, `ε l`, would be the smallest strain seen;
    /// the SE(2) beam's `element_change` is the planar case). The relative frame is
    /// `D = Ĝ_A^{-1} E0 G_B` (`E0 = (R_E, p0) = exp(d0)`, [P] (26)); with `Ĝ_A = (I + a, û)`,
    /// `G_B = (I + b, u_B)`:
    /// - rotation `R_D = R_E (I + Δ)`, `Δ = Yᵀ + b + Yᵀ b`, `Y = R_Eᵀ a R_E`, and its rotation
    ///   vector `Ω = log(R_D)`, `δ = Ω - Ω0` (exact for a straight element, `Ω0 = 0`; `ε |Ω0|`
    ///   of round-off for a curved one, as the SE(2) arch's angles);
    /// - translation `p - p0 = (I + aᵀ)(R_E u_B - û) + aᵀ p0`;
    /// - `d = [T_SO3^{-T}(Ω) p; Ω]` (formulation.md §1.1), so
    ///   `d - d0 = [T^{-T}(Ω)(p - p0) + (T^{-T}(Ω) - T^{-T}(Ω0)) p0; δ]`, the change of
    ///   `T^{-1}` by [`so3_rjac_inv_change`].
    fn element_change(&self, q: &[f64], i: usize) -> (Vec6, Vec6) {
        let e = &self.elements[i];
        let e0 = &self.relative0[i];
        let (a, b) = self.element_motions(q, i);
        let at = a.m.transpose();
        let yt = e0.r.transpose() * at * e0.r;
        let delta = yt + b.m + yt * b.m;
        let w = so3_log(&(e0.r + e0.r * delta));
        let w0 = e.d0.fixed_rows::<3>(3).into_owned();
        let dw = w - w0;
        let chord = e0.r * b.u - a.u;
        let dp = chord + at * chord + at * e0.x;
        let du = so3_rjac_inv(&w).transpose() * dp + so3_rjac_inv_change(&w0, &dw).transpose() * e0.x;
        let dd = Vec6::new(du.x, du.y, du.z, dw.x, dw.y, dw.z);
        (e.d0 + dd, dd)
    }

    /// Whether some element starts through an offset (a frame with joints).
    pub fn has_joints(&self) -> bool {
        self.offsets.iter().any(Option::is_some)
    }

    /// `out = q ∘ exp(x)` nodewise.
    pub fn retract(&self, q: &[f64], x: &[f64], out: &mut [f64]) {
        for k in 0..self.nodes() {
            Motion::of(q, k).rplus(&self.node_vec(x, k)).write(out, k);
        }
    }

    /// `out = log(q_a^{-1} q_b)` nodewise over the free dofs (relative rotations below π).
    pub fn difference(&self, qa: &[f64], qb: &[f64], out: &mut [f64]) {
        for (k, d) in self.dofs.node_dofs.iter().enumerate() {
            if d.iter().all(Option::is_none) {
                continue;
            }
            let h = Motion::of(qa, k).between(&Motion::of(qb, k)).log();
            for (c, i) in d.iter().enumerate() {
                if let Some(i) = i {
                    out[*i] = h[c];
                }
            }
        }
    }

    /// Constant mass matrix (banded).
    pub fn mass(&self) -> &BandMatrix {
        &self.mass
    }

    /// Internal forces and optionally the tangent stiffness (right-trivialised perturbations).
    pub fn internal(&self, q: &[f64], g: &mut [f64], kt: Option<&mut BandMatrix>) {
        g.fill(0.0);
        let mut kt = kt;
        if let Some(k) = kt.as_deref_mut() {
            k.set_zero();
        }
        let mut ke = Mat12::zeros();
        for (i, e) in self.elements.iter().enumerate() {
            let (d, dd) = self.element_change(q, i);
            let map = self.dofs.element(e.a, e.b);
            let mut ge = e.forces_with_change(&self.stiffness, &d, &dd, kt.is_some().then_some(&mut ke));
            to_node_vec(self.offsets[i].as_ref(), &mut ge);
            scatter_vector(&map, &ge, g);
            if let Some(k) = kt.as_deref_mut() {
                to_node_matrix(self.offsets[i].as_ref(), &mut ke);
                scatter_matrix(&map, &ke, k);
            }
        }
    }

    /// Gyroscopic forces `g_gyr(v)` and optionally their velocity derivative `C_t`.
    pub fn gyroscopic(&self, v: &[f64], g: &mut [f64], ct: Option<&mut BandMatrix>) {
        g.fill(0.0);
        let mut ct = ct;
        if let Some(c) = ct.as_deref_mut() {
            c.set_zero();
        }
        let mut ce = Mat12::zeros();
        for (i, (e, m)) in self.elements.iter().zip(&self.inertia).enumerate() {
            let map = self.dofs.element(e.a, e.b);
            let offset = self.offsets[i].as_ref();
            let mut ve = self.element_vec(v, e);
            to_element_vec(offset, &mut ve);
            let mut ge = m.gyroscopic(&ve, ct.is_some().then_some(&mut ce));
            to_node_vec(offset, &mut ge);
            scatter_vector(&map, &ge, g);
            if let Some(c) = ct.as_deref_mut() {
                to_node_matrix(offset, &mut ce);
                scatter_matrix(&map, &ce, c);
            }
        }
    }

    pub fn strain_energy(&self, q: &[f64]) -> f64 {
        self.elements.iter().enumerate().map(|(i, e)| e.energy_of_change(&self.stiffness, &self.element_change(q, i).1)).sum()
    }

    /// `½ vᵀ M v`.
    pub fn kinetic_energy(&self, v: &[f64]) -> f64 {
        let mut mv = vec![0.0; v.len()];
        self.mass.mul_vec_add(1.0, v, &mut mv);
        0.5 * v.iter().zip(&mv).map(|(a, b)| a * b).sum::<f64>()
    }

    /// Global node positions.
    pub fn node_positions(&self, q: &[f64]) -> Vec<Vector3<f64>> {
        (0..self.nodes()).map(|k| self.node_frame(q, k).x).collect()
    }

    /// Normal of the plane holding the reference line: from the first two non-parallel
    /// elements, or axis 3 of the first node's frame for a straight beam (so a beam along x
    /// with axis 2 along y lies in the x-y plane); None if the reference line is not planar.
    pub fn plane_normal(&self) -> Option<Vector3<f64>> {
        let x = Se3Beam::node_positions(self, &self.reference);
        let total: f64 = self.elements.iter().map(|e| e.l).sum();
        let t0 = (x[1] - x[0]).normalize();
        let n = x.windows(2).find_map(|w| t0.cross(&(w[1] - w[0]).normalize()).try_normalize(1e-9)).unwrap_or_else(|| self.frames[0].r.column(2).into_owned());
        x.iter().all(|p| n.dot(&(p - x[0])).abs() <= 1e-9 * total).then_some(n)
    }

    /// Share of a mode's kinetic energy `½ φᵀ M φ` in motion out of the reference plane
    /// (translation along its normal n, rotation about in-plane axes): φ is split nodewise
    /// into `φ_out = [n nᵀ u; (I - n nᵀ) ω]` (local components of n) and the rest, and the
    /// share is `φ_outᵀ M φ_out / φᵀ M φ`, exact when M does not couple the two (a planar
    /// frame with axis 3 along n). None if the reference line is not planar.
    pub fn out_of_plane_share(&self, phi: &[f64]) -> Option<f64> {
        let n = self.plane_normal()?;
        let mut out = vec![0.0; phi.len()];
        for (k, d) in self.dofs.node_dofs.iter().enumerate() {
            let nl = self.frames[k].r.transpose() * n;
            let v = self.node_vec(phi, k);
            let u = nl * nl.dot(&v.fixed_rows::<3>(0));
            let w = v.fixed_rows::<3>(3) - nl * nl.dot(&v.fixed_rows::<3>(3));
            for (c, i) in d.iter().enumerate() {
                if let Some(i) = i {
                    out[*i] = if c < 3 { u[c] } else { w[c - 3] };
                }
            }
        }
        let quad = |x: &[f64]| {
            let mut mx = vec![0.0; x.len()];
            self.mass.mul_vec_add(1.0, x, &mut mx);
            x.iter().zip(&mx).map(|(a, b)| a * b).sum::<f64>()
        };
        let all = quad(phi);
        (all > 0.0).then(|| quad(&out) / all)
    }

    /// The element and the fraction of it at arc-length fraction `station`. A straight beam
    /// has a uniform mesh; a frame's members may not, so there the station is located by the
    /// reference element lengths.
    fn locate(&self, station: f64) -> (usize, f64) {
        let ne = self.elements.len();
        if self.has_joints() {
            let total: f64 = self.elements.iter().map(|e| e.l).sum();
            let mut s = station.clamp(0.0, 1.0) * total;
            let mut i = 0;
            while i + 1 < ne && s > self.elements[i].l {
                s -= self.elements[i].l;
                i += 1;
            }
            (i, (s / self.elements[i].l).clamp(0.0, 1.0))
        } else {
            let s = station.clamp(0.0, 1.0) * ne as f64;
            let i = (s.floor() as usize).min(ne - 1);
            (i, s - i as f64)
        }
    }

    /// Frame of the reference line at arc-length fraction `station`, by the element's own
    /// exponential interpolation ([P] (25)): `(H0_A C_A) Ĝ_A exp(ξ d)`.
    pub fn frame_at(&self, q: &[f64], station: f64) -> Se3 {
        let (i, xi) = self.locate(station);
        let (a, _) = self.element_motions(q, i);
        a.frame(&self.start_frame(i)).compose(&Se3::exp(&(xi * self.element_change(q, i).0)))
    }

    /// Global displacement of the reference-line point at `station` from its reference
    /// position, formed from the motions as the strains are: in the start frame `H0_A C_A`
    /// it is `û + t(ξd) - t(ξd0) + a t(ξd)` (`Ĝ_A = (I + a, û)`, `t(h)` the translation of
    /// `exp(h)`, `T_SO3(ξΩ)ᵀ ξU`), whose change `t(ξd) - t(ξd0)` is taken from `d - d0` by
    /// [`so3_rjac_change`].
    pub fn displacement_at(&self, q: &[f64], station: f64) -> Vector3<f64> {
        let (i, xi) = self.locate(station);
        let (a, _) = self.element_motions(q, i);
        let dd = self.element_change(q, i).1;
        let d0 = &self.elements[i].d0;
        let (w0, dw) = (xi * d0.fixed_rows::<3>(3), xi * dd.fixed_rows::<3>(3));
        let (u0, du) = (xi * d0.fixed_rows::<3>(0), xi * dd.fixed_rows::<3>(0));
        let t = so3_rjac(&(w0 + dw)).transpose() * (u0 + du);
        let dt = so3_rjac(&(w0 + dw)).transpose() * du + so3_rjac_change(&w0, &dw).transpose() * u0;
        self.start_frame(i).r * (a.u + dt + a.m * t)
    }

    /// Configuration reached from the reference by `amplitude * φ` (free dofs, local
    /// components), by the SE(2) beam's additive retraction (formulation.md §5.2): positions
    /// `x = x0 + R0 a φ_U`, rotations `R = R0 exp(a φ_Ω)`. It agrees with `q0 ∘ exp(a φ)` to
    /// first order; the two differ in their O(a²) strains (compared in the tests).
    pub fn displaced(&self, phi: &[f64], amplitude: f64) -> Vec<f64> {
        let mut q = self.reference.clone();
        for k in 0..self.nodes() {
            let h = amplitude * self.node_vec(phi, k);
            Motion { u: h.fixed_rows::<3>(0).into_owned(), m: so3_expm1(&h.fixed_rows::<3>(3).into_owned()) }.write(&mut q, k);
        }
        q
    }

    /// Linear modes about the reference state, `K_0 φ = ω² M φ`, ascending, M-orthonormal.
    ///
    /// Solved as the inverted problem of [`inverted_eigen`]: a dense symmetric solver resolves
    /// eigenvalues to about `n eps` of the largest, and the direct problem's largest, the shear
    /// modes against the thin direction's rotary inertia (4e12 s⁻² for a 5 mm section), left
    /// the first bending mode (700 s⁻²) with a Rayleigh quotient 3e-4 off its eigenvalue;
    /// inverted, the lowest modes are the largest and agree to 1e-10.
    pub fn linear_modes(&self) -> Result<Vec<Mode3>, DenseError> {
        let n = self.ndof();
        let w = self.half_bandwidth();
        let mut kt = BandMatrix::zeros(n, w, w);
        let mut g = vec![0.0; n];
        self.internal(&self.reference, &mut g, Some(&mut kt));
        let (omega2, shapes) = inverted_eigen(&kt.to_dense(), &self.mass.to_dense(), n)?;
        Ok(omega2
            .iter()
            .zip(shapes.chunks_exact(n.max(1)))
            .map(|(w2, shape)| Mode3 { frequency_hz: w2.max(0.0).sqrt() / (2.0 * std::f64::consts::PI), kind: self.classify(shape), shape: shape.to_vec() })
            .collect())
    }

    /// Largest share of the mode's kinetic energy `½ φᵀ M φ` among axial motion, the two
    /// bending planes and torsion (local components; a lumped or consistent M alike).
    fn classify(&self, shape: &[f64]) -> ModeKind3 {
        let n = self.ndof();
        let mut mphi = vec![0.0; n];
        self.mass.mul_vec_add(1.0, shape, &mut mphi);
        let mut share = [0.0; 4];
        for d in &self.dofs.node_dofs {
            for (c, i) in d.iter().enumerate() {
                let Some(i) = i else { continue };
                let slot = match c {
                    0 => 0,
                    1 | 5 => 1,
                    2 | 4 => 2,
                    _ => 3,
                };
                share[slot] += shape[*i] * mphi[*i];
            }
        }
        let best = (0..4).max_by(|a, b| share[*a].total_cmp(&share[*b])).unwrap_or(0);
        [ModeKind3::Axial, ModeKind3::BendingAbout3, ModeKind3::BendingAbout2, ModeKind3::Torsion][best]
    }
}

/// The engine's view: the inherent methods above, 6x6 nodal blocks, probes in the reference
/// frame of the station.
impl Model for Se3Beam {
    fn ndof(&self) -> usize {
        self.dofs.n
    }

    fn half_bandwidth(&self) -> usize {
        self.dofs.bandwidth()
    }

    fn config_len(&self) -> usize {
        self.reference.len()
    }

    fn reference(&self) -> &[f64] {
        &self.reference
    }

    /// The shortest element: the motions are added to reference chords of that size.
    fn resolution(&self) -> f64 {
        self.elements.iter().fold(f64::INFINITY, |m, e| m.min(e.l))
    }

    /// Checkpoints written before the motions from the reference (`LNC1` to `LNC5`) hold the
    /// absolute frames `H`.
    fn absolute_in(&self, layout: Translations) -> bool {
        layout != Translations::AsModel
    }

    fn absolute_to_model(&self, q: &mut [f64]) {
        for (k, h0) in self.frames.iter().enumerate() {
            let c = &q[NODE_LEN * k..NODE_LEN * (k + 1)];
            let h = Se3 { x: Vector3::new(c[0], c[1], c[2]), r: Matrix3::from_column_slice(&c[3..12]) };
            Motion::from_frame(h0, &h).write(q, k);
        }
    }

    fn is_vector_space(&self) -> bool {
        false
    }

    fn retract(&self, q: &[f64], x: &[f64], out: &mut [f64]) {
        Se3Beam::retract(self, q, x, out)
    }

    fn difference(&self, qa: &[f64], qb: &[f64], out: &mut [f64]) {
        Se3Beam::difference(self, qa, qb, out)
    }

    fn nodal(&self, x: &[f64], op: NodalOp, out: &mut NodalBlocks) {
        for k in 0..self.nodes() {
            out.block_mut(k).copy_from_slice(nodal_operator(&self.node_vec(x, k), op).as_slice());
        }
    }

    fn nodal_layout(&self) -> NodalBlocks {
        NodalBlocks::new(&self.dofs.node_dofs)
    }

    fn mass(&self) -> &BandMatrix {
        &self.mass
    }

    fn internal(&self, q: &[f64], g: &mut [f64], kt: Option<&mut BandMatrix>) {
        Se3Beam::internal(self, q, g, kt)
    }

    fn gyroscopic(&self, v: &[f64], g: &mut [f64], ct: Option<&mut BandMatrix>) -> bool {
        Se3Beam::gyroscopic(self, v, g, ct);
        true
    }

    fn strain_energy(&self, q: &[f64]) -> f64 {
        Se3Beam::strain_energy(self, q)
    }

    /// Local components `[u1, u2, u3, ω1, ω2, ω3]`: axial, in-plane and out-of-plane
    /// translation (the section's axes 2 and 3), twist, two bending rotations.
    fn half_turn(&self) -> Option<Vec<f64>> {
        self.is_straight().then(|| crate::model::half_turn_signs(&self.dof_roles()))
    }

    fn dof_roles(&self) -> Vec<DofRole> {
        const ROLES: [DofRole; 6] = [DofRole::Axial, DofRole::Transverse, DofRole::Lateral, DofRole::Twist, DofRole::Rotation, DofRole::Rotation];
        self.dofs.node_dofs.iter().flat_map(|d| d.iter().zip(ROLES).filter(|(i, _)| i.is_some()).map(|(_, r)| r)).collect()
    }

    fn displacement_at(&self, q: &[f64], station: f64) -> [f64; 2] {
        let [a, t2, t3] = self.displacement_local_at(q, station);
        [a, t2.hypot(t3)]
    }

    fn displacement_local_at(&self, q: &[f64], station: f64) -> [f64; 3] {
        let d = self.frame_at(&self.reference, station).r.transpose() * Se3Beam::displacement_at(self, q, station);
        [d.x, d.y, d.z]
    }

    fn node_positions(&self, q: &[f64]) -> Vec<[f64; 2]> {
        Se3Beam::node_positions(self, q).iter().map(|x| [x.x, x.y]).collect()
    }

    fn node_positions3(&self, q: &[f64]) -> Vec<[f64; 3]> {
        Se3Beam::node_positions(self, q).iter().map(|x| [x.x, x.y, x.z]).collect()
    }

    fn is_spatial(&self) -> bool {
        true
    }

    fn inverted_modal_problem(&self) -> bool {
        true
    }

    fn out_of_plane_share(&self, phi: &[f64]) -> Option<f64> {
        Se3Beam::out_of_plane_share(self, phi)
    }

    fn displaced(&self, phi: &[f64], amplitude: f64) -> Vec<f64> {
        Se3Beam::displaced(self, phi, amplitude)
    }

    /// The turn about the axis of a straight beam with a square (or any doubly symmetric
    /// equal-stiffness) section ([`super::se3_symmetry`]).
    fn symmetry_generators(&self, q: &[f64], v: &[f64]) -> Vec<Vec<f64>> {
        let g = self.axial_generator(q, v);
        if g.is_empty() { Vec::new() } else { vec![g] }
    }

    fn turn(&self, angle: f64, q: &[f64], q_out: &mut [f64]) -> bool {
        self.axial_turn(angle, q, q_out)
    }

    fn turn_tangent(&self, angle: f64, x: &[f64], out: &mut [f64]) {
        self.axial_turn_tangent(angle, x, out)
    }
}

#[cfg(test)]
mod tests;

#[cfg(test)]
mod frame_tests;
