//! Reference geometry (straight beam, shallow circular arch) and the map from nodal
//! components to free dofs. Fixed components are removed from every vector and matrix, not
//! penalised (formulation.md §2.6-2.7).

use crate::lie::se2::Se2;
use serde::{Deserialize, Serialize};

/// Boundary condition of a beam end.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Support {
    /// position and rotation fixed: the node has no dof
    Clamped,
    /// position fixed, rotation free: one dof (the rotation)
    Pinned,
    /// nothing fixed
    Free,
}

/// Reference nodal frames of the mesh, node 0 at the start support.
#[derive(Clone, Debug)]
pub struct Geometry {
    pub nodes: Vec<Se2>,
    /// radius of the arch, `None` for a straight beam
    pub radius_m: Option<f64>,
}

impl Geometry {
    /// Straight beam along x: nodes `(iL/N, 0, 0)`.
    pub fn straight(length: f64, elements: usize) -> Self {
        let nodes = (0..=elements).map(|i| Se2::new(length * i as f64 / elements as f64, 0.0, 0.0)).collect();
        Geometry { nodes, radius_m: None }
    }

    /// Shallow circular arch through `(0, 0)` and `(span, 0)` with mid-span rise `rise`:
    /// radius `R = (span²/4 + rise²)/(2 rise)` (12.505 m for the paper's 1 m span and 10 mm rise;
    /// the paper rounds it to 12.5 m). Nodes are equally spaced in angle, frames tangent to the
    /// arc, so every element has `d0 = (l, 0, -l/R)` and the reference state is stress free.
    pub fn arch(span: f64, rise: f64, elements: usize) -> Self {
        let r = (0.25 * span * span + rise * rise) / (2.0 * rise);
        let half = (0.5 * span / r).asin();
        let nodes = (0..=elements)
            .map(|i| {
                let a = -half + 2.0 * half * i as f64 / elements as f64;
                Se2::new(0.5 * span + r * a.sin(), r * a.cos() - r * half.cos(), -a)
            })
            .collect();
        Geometry { nodes, radius_m: Some(r) }
    }

    /// Every node on the line through the first along its frame's axis 1, every frame alike
    /// (to 1e-12 of the length): the reference the half turn about that axis maps onto itself
    /// ([`crate::model::Model::half_turn`]).
    pub fn is_straight(&self) -> bool {
        let (first, last) = (&self.nodes[0], &self.nodes[self.nodes.len() - 1]);
        let scale = (last.translation() - first.translation()).norm().max(f64::MIN_POSITIVE);
        let axis = first.rotation().column(0).into_owned();
        self.nodes.iter().all(|h| {
            let off = h.translation() - first.translation();
            (h.rotation() - first.rotation()).abs().max() <= 1e-12 && (off - off.dot(&axis) * axis).norm() <= 1e-12 * scale
        })
    }

    pub fn elements(&self) -> usize {
        self.nodes.len() - 1
    }
}

/// Which nodal components are free, and their index among the free dofs. Nodes are numbered
/// along the beam and components `(u1, u2, φ)` within a node, so the dofs of neighbouring nodes
/// are neighbours: every matrix is banded.
#[derive(Clone, Debug, PartialEq)]
pub struct DofMap {
    pub node_dofs: Vec<[Option<usize>; 3]>,
    pub n: usize,
}

impl DofMap {
    /// Dof map of a chain of `nodes` nodes with the given end supports.
    pub fn chain(nodes: usize, start: Support, end: Support) -> Self {
        let mut node_dofs = Vec::with_capacity(nodes);
        let mut n = 0;
        for i in 0..nodes {
            let support = if i == 0 {
                Some(start)
            } else if i == nodes - 1 {
                Some(end)
            } else {
                None
            };
            let free = match support {
                Some(Support::Clamped) => [false, false, false],
                Some(Support::Pinned) => [false, false, true],
                Some(Support::Free) | None => [true, true, true],
            };
            let mut d = [None; 3];
            for c in 0..3 {
                if free[c] {
                    d[c] = Some(n);
                    n += 1;
                }
            }
            node_dofs.push(d);
        }
        DofMap { node_dofs, n }
    }

    /// The 6 dof indices of the element between nodes `a` and `b`.
    pub fn element(&self, a: usize, b: usize) -> [Option<usize>; 6] {
        let (da, db) = (self.node_dofs[a], self.node_dofs[b]);
        [da[0], da[1], da[2], db[0], db[1], db[2]]
    }

    /// Half-bandwidth (kl = ku) of any matrix assembled over elements `(i, i+1)`.
    pub fn bandwidth(&self) -> usize {
        let mut w = 0;
        for i in 0..self.node_dofs.len().saturating_sub(1) {
            let e = self.element(i, i + 1);
            let idx: Vec<usize> = e.iter().flatten().copied().collect();
            if let (Some(lo), Some(hi)) = (idx.iter().min(), idx.iter().max()) {
                w = w.max(hi - lo);
            }
        }
        w
    }

    /// Node and component of each free dof.
    pub fn owners(&self) -> Vec<(usize, usize)> {
        let mut o = vec![(0, 0); self.n];
        for (k, d) in self.node_dofs.iter().enumerate() {
            for (c, dof) in d.iter().enumerate() {
                if let Some(i) = *dof {
                    o[i] = (k, c);
                }
            }
        }
        o
    }
}

/// Adds a 6x6 element matrix (dofs `[A; B]`) into a free-dof band matrix; rows and columns of
/// fixed components (`None`) are dropped.
pub fn scatter_matrix(map: &[Option<usize>; 6], ke: &nalgebra::Matrix6<f64>, k: &mut crate::linalg::BandMatrix) {
    for (c, j) in map.iter().enumerate() {
        let Some(j) = j else { continue };
        for (r, i) in map.iter().enumerate() {
            if let Some(i) = i {
                k.add(*i, *j, ke[(r, c)]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arch_has_the_requested_rise_and_spans_the_supports() {
        let g = Geometry::arch(1.0, 0.01, 30);
        let last = g.nodes[30];
        assert!(g.nodes[0].x.abs() < 1e-15 && g.nodes[0].y.abs() < 1e-15);
        assert!((last.x - 1.0).abs() < 1e-14 && last.y.abs() < 1e-14);
        assert!((g.nodes[15].y - 0.01).abs() < 1e-14, "rise {}", g.nodes[15].y);
        assert!((g.radius_m.unwrap() - 12.505).abs() < 1e-12);
    }

    #[test]
    fn dof_counts_and_bandwidth() {
        let cc = DofMap::chain(31, Support::Clamped, Support::Clamped);
        assert_eq!(cc.n, 87);
        assert_eq!(cc.bandwidth(), 5);
        let cant = DofMap::chain(31, Support::Clamped, Support::Free);
        assert_eq!(cant.n, 90);
        let pp = DofMap::chain(31, Support::Pinned, Support::Pinned);
        assert_eq!(pp.n, 89);
    }
}
