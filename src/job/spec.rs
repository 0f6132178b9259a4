//! The job spec (interface.md): parsed strictly (unknown fields are errors, so a typo is never
//! silently ignored), then validated field by field. Every error names the offending field by
//! its JSON path.

use crate::beam::{MassKind, Support};
use crate::nnm::{ContinuationParams, IntegratorOptions, TonguePolicy};
use serde::{Deserialize, Serialize};

/// Upper limits that keep one job within what this service can run.
pub mod caps {
    pub use crate::nnm::params::{MAX_MODE, MAX_POINTS, MAX_STEPS_PER_PERIOD, MIN_STEPS_PER_PERIOD};
    pub const MAX_ELEMENTS: usize = 1000;
    pub const MAX_PROBES: usize = 16;
    pub const MAX_LOAD_STEPS: usize = 10_000;
}

/// A spec that failed to parse or validate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct SpecError {
    /// JSON path of the field, e.g. `beam.section.area_m2` (`.` for the document itself)
    pub field: String,
    pub message: String,
    /// the document is not JSON at all (HTTP 400), rather than a JSON spec with a bad field (422)
    pub syntax: bool,
}

impl SpecError {
    pub fn new(field: &str, message: impl Into<String>) -> Self {
        SpecError { field: field.to_string(), message: message.into(), syntax: false }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct JobSpec {
    #[serde(default)]
    pub name: String,
    pub beam: BeamSpec,
    #[serde(default)]
    pub model: ModelSpec,
    #[serde(default)]
    pub nnm: NnmSpec,
    #[serde(default)]
    pub integration: IntegrationSpec,
    #[serde(default)]
    pub continuation: ContinuationSpec,
    #[serde(default)]
    pub probes: Vec<ProbeSpec>,
    /// end loads for `lienm static`
    #[serde(default)]
    pub loads: Vec<LoadSpec>,
    /// number of equal load increments for `lienm static`
    #[serde(default = "default_load_steps")]
    pub load_steps: usize,
}

fn default_load_steps() -> usize {
    20
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct BeamSpec {
    pub length_m: f64,
    #[serde(default)]
    pub rise_m: f64,
    pub elements: usize,
    pub section: SectionSpec,
    pub material: MaterialSpec,
    pub supports: SupportsSpec,
    /// se3 only: a frame of straight members meeting at rigid joints, in chain order from the
    /// start support at the origin; `length_m` and `elements` must be their sums
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub members: Vec<MemberSpec>,
}

/// One straight member of a frame (se3): it starts where the previous one ends.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MemberSpec {
    /// direction of the member (any length)
    pub direction: [f64; 3],
    pub length_m: f64,
    pub elements: usize,
    /// the section's axis 2 (along `height_m`, bending with `second_moment_m4` in the plane of
    /// axes 1-2) is the part of this vector normal to the member; default: axis 3 along the
    /// frame's plane normal (docs/interface.md)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_vector: Option<[f64; 3]>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SectionSpec {
    pub area_m2: f64,
    pub second_moment_m4: f64,
    pub thickness_m: f64,
    /// Timoshenko shear correction factor k_s (5/6 for a rectangle); se3: both directions
    #[serde(default = "default_shear_factor")]
    pub shear_factor: f64,
    /// se3 only: a rectangle, `height_m` in the beam's plane (x-y), `width_m` out of it (z);
    /// gives the out-of-plane second moment and the torsion constant
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub width_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height_m: Option<f64>,
    /// se3 only, instead of a rectangle: second moment for out-of-plane bending (about the
    /// in-plane normal y), m⁴
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub second_moment_out_m4: Option<f64>,
    /// se3 only, instead of a rectangle: Saint-Venant torsion constant J, m⁴
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub torsion_constant_m4: Option<f64>,
}

impl SectionSpec {
    /// Whether the section has out-of-plane data (a rectangle or the explicit pair), the
    /// SE(3)-only fields.
    pub fn is_spatial(&self) -> bool {
        self.width_m.is_some() || self.height_m.is_some() || self.second_moment_out_m4.is_some() || self.torsion_constant_m4.is_some()
    }
}

fn default_shear_factor() -> f64 {
    5.0 / 6.0
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MaterialSpec {
    pub youngs_modulus_pa: f64,
    pub density_kg_m3: f64,
    #[serde(default = "default_poisson")]
    pub poisson_ratio: f64,
}

fn default_poisson() -> f64 {
    0.3
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SupportsSpec {
    pub start: SupportSpec,
    pub end: SupportSpec,
}

/// A support: a kind, or (se3) the list of the end node's fixed components.
#[derive(Clone, Debug, PartialEq, Serialize, utoipa::ToSchema)]
#[serde(untagged)]
pub enum SupportSpec {
    Kind(Support),
    /// fixed components in the end node's reference frame; the free ones must span a subgroup
    Fixed(Vec<Component>),
}

/// A nodal component of an SE(3) node in its reference frame: translations along and
/// rotations about axis 1 (the member), 2 and 3 (the section's axes).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Component {
    U1,
    U2,
    U3,
    R1,
    R2,
    R3,
}

impl<'de> Deserialize<'de> for SupportSpec {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Kind(Support),
            Fixed(Vec<Component>),
        }
        match Raw::deserialize(d) {
            Ok(Raw::Kind(k)) => Ok(SupportSpec::Kind(k)),
            Ok(Raw::Fixed(f)) => Ok(SupportSpec::Fixed(f)),
            Err(_) => Err(serde::de::Error::custom(
                "expected \"clamped\", \"pinned\", \"free\" or a list of fixed components among \"u1\", \"u2\", \"u3\", \"r1\", \"r2\", \"r3\"",
            )),
        }
    }
}

impl From<Support> for SupportSpec {
    fn from(s: Support) -> Self {
        SupportSpec::Kind(s)
    }
}

impl SupportSpec {
    /// The kind of a planar support; a list of components (se3 only, refused elsewhere by
    /// validation) reads as clamped.
    pub fn kind(&self) -> Support {
        match self {
            SupportSpec::Kind(k) => *k,
            SupportSpec::Fixed(_) => Support::Clamped,
        }
    }

    /// Fixed components `[u1, u2, u3, r1, r2, r3]` of the SE(3) end node.
    pub fn fixed(&self) -> crate::beam::se3_beam::Fixed6 {
        match self {
            SupportSpec::Kind(k) => (*k).into(),
            SupportSpec::Fixed(list) => {
                let mut f = [false; 6];
                for c in list {
                    f[*c as usize] = true;
                }
                crate::beam::se3_beam::Fixed6(f)
            }
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    /// SE(2) when the scene is planar, SE(3) otherwise ([`super::build::resolve`]; docs/spec.md)
    #[default]
    Auto,
    /// planar geometrically exact beam on SE(2), 3 dofs per node
    Se2,
    /// spatial beam on SE(3), 6 dofs per node (straight beams along x)
    Se3,
    /// von Karman Euler-Bernoulli reference beam on R^n
    VonKarman,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum MembraneQuadrature {
    #[default]
    Reduced,
    Full,
}

/// Model options that change the physics; defaults documented in docs/spec.md.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ModelSpec {
    #[serde(default)]
    pub kind: ModelKind,
    /// mass discretisation of the SE(2) element (default `lumped`)
    #[serde(default)]
    pub mass: MassKind,
    /// include the rotary inertia ρI of the cross-sections (default: true for se2, false for
    /// von_karman, the classical Euler-Bernoulli model)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotary_inertia: Option<bool>,
    /// von Karman only: membrane integration rule
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub membrane_quadrature: Option<MembraneQuadrature>,
}

impl Default for ModelSpec {
    fn default() -> Self {
        ModelSpec { kind: ModelKind::Auto, mass: MassKind::Lumped, rotary_inertia: None, membrane_quadrature: None }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NnmSpec {
    /// linear mode the branch starts from (1-based)
    #[serde(default = "one")]
    pub mode: usize,
    /// largest transverse displacement of the first orbit, m (default 1% of the thickness)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_amplitude_m: Option<f64>,
    /// start instead by branch switching from a point of another stored job (docs/tongues.md): `mode` replaces the linear start
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub switch: Option<SwitchSpec>,
    /// a second linear mode a quarter period behind `mode`: the start of a whirling orbit from a
    /// degenerate pair (needs `integration.phase_condition = "poincare"`; docs/method.md)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub partner_mode: Option<usize>,
}

/// Branch switching from point `seq` of job `job` (same beam, model and integration) onto the
/// tongue of linear mode `mode`: its first orbit has that mode's modal coordinate
/// `amplitude_m` above the stored orbit's ([`crate::nnm::Continuation::switch_branch`]). With
/// `onto = "whirl"`, from a planar orbit of a job from rest (same beam and model) onto the
/// whirl, `mode` the planar mode's degenerate twin ([`crate::nnm::Continuation::switch_to_whirl`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SwitchSpec {
    pub job: String,
    pub seq: u64,
    pub mode: usize,
    #[serde(default = "default_switch_amplitude")]
    pub amplitude_m: f64,
    /// which family the switch enters (absent: a tongue)
    #[serde(default, skip_serializing_if = "SwitchOnto::is_tongue")]
    pub onto: SwitchOnto,
}

/// The family a branch switch enters ([`SwitchSpec::onto`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SwitchOnto {
    /// the tongue of `mode` at a Floquet crossing (docs/tongues.md)
    #[default]
    Tongue,
    /// the whirl, from a planar NNM of an axially symmetric beam (docs/method.md)
    Whirl,
}

impl SwitchOnto {
    fn is_tongue(&self) -> bool {
        *self == SwitchOnto::Tongue
    }
}

fn default_switch_amplitude() -> f64 {
    1e-5
}

fn one() -> usize {
    1
}

impl Default for NnmSpec {
    fn default() -> Self {
        NnmSpec { mode: 1, start_amplitude_m: None, switch: None, partner_mode: None }
    }
}

/// Integration fields; a missing one takes the engine's default ([`IntegratorOptions`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields, default)]
pub struct IntegrationSpec {
    pub steps_per_period: usize,
    /// spectral radius at infinite frequency; 1 = no numerical dissipation (needed for NNMs)
    pub rho_inf: f64,
    /// shoot over half the period: the orbits are at rest again at T/2 because the ρ∞ = 1 step
    /// is time-reversible, so every integration is half as long (docs/method.md); needs ρ∞ = 1
    /// and an even `steps_per_period`
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub half_period: bool,
    /// the instant the shooting starts from: `rest` (v(0) = 0, the paper's) or `poincare`
    /// (v(0) free, for orbits never at rest; twice the unknowns; docs/method.md)
    #[serde(skip_serializing_if = "PhaseConditionSpec::is_rest")]
    pub phase_condition: PhaseConditionSpec,
    /// the orbit is a whirl about the beam's axis (a square or round section on SE(3)): shot
    /// over a quarter period to its start turned a quarter turn (docs/method.md); needs
    /// `phase_condition = "poincare"` and `steps_per_period` divisible by 4
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub whirl: bool,
    /// how the corrector solves its linear systems: `direct` (the default: n + 1 sensitivity
    /// columns per Newton iteration), `krylov` (matrix-free GMRES on directional derivatives,
    /// for fine meshes; shooting from rest only) or `auto` (krylov from
    /// [`crate::nnm::params::KRYLOV_FROM_DOFS`] degrees of freedom); docs/method.md
    #[serde(skip_serializing_if = "LinearSolverSpec::is_direct")]
    pub linear_solver: LinearSolverSpec,
}

/// `integration.linear_solver` ([`crate::nnm::LinearSolver`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum LinearSolverSpec {
    #[default]
    Direct,
    Krylov,
    Auto,
}

impl LinearSolverSpec {
    fn is_direct(&self) -> bool {
        *self == LinearSolverSpec::Direct
    }
}

/// `integration.phase_condition` ([`crate::nnm::PhaseCondition`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum PhaseConditionSpec {
    #[default]
    Rest,
    Poincare,
}

impl PhaseConditionSpec {
    fn is_rest(&self) -> bool {
        *self == PhaseConditionSpec::Rest
    }
}

impl Default for IntegrationSpec {
    fn default() -> Self {
        let o = IntegratorOptions::default();
        IntegrationSpec {
            steps_per_period: o.steps_per_period,
            rho_inf: o.rho_inf,
            half_period: o.half_period,
            phase_condition: PhaseConditionSpec::Rest,
            whirl: o.whirl,
            linear_solver: LinearSolverSpec::Direct,
        }
    }
}

/// Continuation fields; a missing one takes the engine's default ([`ContinuationParams`],
/// [`Stops`], [`TonguePolicy`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ContinuationSpec {
    pub max_points: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_energy_j: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_frequency_hz: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_frequency_hz: Option<f64>,
    /// stop once the first probe's transverse amplitude reaches this many thicknesses
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_probe_amplitude: Option<f64>,
    /// first pseudo-arclength step, in scaled unknowns (q̄ / thickness, T / T_linear)
    pub initial_step: f64,
    pub min_step: f64,
    pub max_step: f64,
    /// corrector iterations the step control aims at
    pub target_iterations: usize,
    /// corrector iterations before the step is halved
    pub max_iterations: usize,
    /// relative shooting residual at convergence (formulation.md §5.4)
    pub tolerance: f64,
    /// jump over internal-resonance tongues at this harmonic or above (e.g. 7: the 5:1 tongue
    /// is traced, a 7:1 one skipped); absent: every tongue is followed
    #[serde(skip_serializing_if = "Option::is_none")]
    pub skip_tongues_from_harmonic: Option<usize>,
    /// share of the orbit's modal energy a secondary mode's harmonic must hold for the orbit to
    /// count as inside that interaction's tongue (fold labels, tongue skipping)
    pub tongue_share: f64,
    /// also jump over tongues whose content lies at harmonics the time step does not resolve
    /// (fewer than 16 steps per cycle); false follows them
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub skip_unresolved_tongues: bool,
}

impl Default for ContinuationSpec {
    fn default() -> Self {
        let (c, t) = (ContinuationParams::default(), TonguePolicy::default());
        ContinuationSpec {
            max_points: c.stops.max_points,
            max_energy_j: c.stops.max_energy_j,
            min_frequency_hz: c.stops.min_frequency_hz,
            max_frequency_hz: c.stops.max_frequency_hz,
            max_probe_amplitude: c.stops.max_probe_amplitude,
            initial_step: c.initial_step,
            min_step: c.min_step,
            max_step: c.max_step,
            target_iterations: c.target_iterations,
            max_iterations: c.max_iterations,
            tolerance: c.tolerance,
            skip_tongues_from_harmonic: t.skip_from_harmonic,
            tongue_share: t.share,
            skip_unresolved_tongues: t.skip_unresolved,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ProbeSpec {
    /// station along the beam as a fraction of its length, in [0, 1]
    pub x_over_length: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum LoadPoint {
    /// the end node (node N)
    End,
}

/// A dead end load: global force and moment, applied in `load_steps` equal increments.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct LoadSpec {
    pub at: LoadPoint,
    /// `[fx, fy]`, or (an SE(3) spec) `[fx, fy, fz]`, N
    #[serde(default = "planar_zero")]
    pub force_n: Vec<f64>,
    /// a planar couple (about z), or (an SE(3) spec) `[mx, my, mz]`, N·m
    #[serde(default)]
    pub moment_nm: MomentSpec,
}

fn planar_zero() -> Vec<f64> {
    vec![0.0, 0.0]
}

/// `loads[i].moment_nm`: a scalar couple about z, or a 3-vector.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(untagged)]
pub enum MomentSpec {
    Planar(f64),
    Spatial([f64; 3]),
}

impl Default for MomentSpec {
    fn default() -> Self {
        MomentSpec::Planar(0.0)
    }
}

impl LoadSpec {
    /// The force as a 3-vector (a planar one has fz = 0).
    pub fn force3(&self) -> [f64; 3] {
        [self.force_n.first().copied().unwrap_or(0.0), self.force_n.get(1).copied().unwrap_or(0.0), self.force_n.get(2).copied().unwrap_or(0.0)]
    }

    /// The moment as a 3-vector (a planar couple is about z).
    pub fn moment3(&self) -> [f64; 3] {
        match self.moment_nm {
            MomentSpec::Planar(m) => [0.0, 0.0, m],
            MomentSpec::Spatial(m) => m,
        }
    }

    /// In the x-y plane: no force along z, no moment about x or y.
    pub fn is_planar(&self) -> bool {
        let (f, m) = (self.force3(), self.moment3());
        f[2] == 0.0 && m[0] == 0.0 && m[1] == 0.0
    }
}

impl JobSpec {
    /// Parses and validates a JSON document.
    pub fn from_json(text: &str) -> Result<JobSpec, SpecError> {
        let de = &mut serde_json::Deserializer::from_str(text);
        let spec: JobSpec = serde_path_to_error::deserialize(&mut *de).map_err(|e| {
            let path = e.path().to_string();
            let inner = e.into_inner();
            let syntax = matches!(inner.classify(), serde_json::error::Category::Syntax | serde_json::error::Category::Eof | serde_json::error::Category::Io);
            let field = if path.is_empty() { ".".to_string() } else { path };
            SpecError { field, message: inner.to_string(), syntax }
        })?;
        // one document: anything after it but whitespace is an error, not ignored
        de.end().map_err(|e| SpecError { field: ".".into(), message: format!("trailing characters after the JSON document: {e}"), syntax: true })?;
        spec.validate()?;
        Ok(spec)
    }

    /// Checks every number: finite, positive where it must be, within [`caps`]. The engine's
    /// parameters are checked by their own `validate` ([`super::build::validate`]), named
    /// here by their JSON path.
    pub fn validate(&self) -> Result<(), SpecError> {
        self.validate_beam()?;
        self.validate_model()?;
        super::scales::check(self)?;
        self.validate_switch()?;
        if self.probes.len() > caps::MAX_PROBES {
            return Err(SpecError::new("probes", format!("at most {} probes, got {}", caps::MAX_PROBES, self.probes.len())));
        }
        if let Some(a) = self.nnm.start_amplitude_m {
            positive("nnm.start_amplitude_m", a)?;
        }
        super::build::validate(&super::build::params_as_given(self, 1))?;
        self.validate_loads()
    }

    fn validate_beam(&self) -> Result<(), SpecError> {
        let b = &self.beam;
        positive("beam.length_m", b.length_m)?;
        finite("beam.rise_m", b.rise_m)?;
        if b.rise_m < 0.0 || b.rise_m > 0.5 * b.length_m {
            return Err(SpecError::new("beam.rise_m", format!("must be in [0, length_m/2], got {}", b.rise_m)));
        }
        within("beam.elements", b.elements, 1, caps::MAX_ELEMENTS)?;
        positive("beam.section.area_m2", b.section.area_m2)?;
        positive("beam.section.second_moment_m4", b.section.second_moment_m4)?;
        positive("beam.section.thickness_m", b.section.thickness_m)?;
        positive("beam.section.shear_factor", b.section.shear_factor)?;
        positive("beam.material.youngs_modulus_pa", b.material.youngs_modulus_pa)?;
        positive("beam.material.density_kg_m3", b.material.density_kg_m3)?;
        let nu = b.material.poisson_ratio;
        if !(nu.is_finite() && nu > -1.0 && nu < 0.5) {
            return Err(SpecError::new("beam.material.poisson_ratio", format!("must be in (-1, 0.5), got {nu}")));
        }
        if b.supports.start.fixed().0 == [false; 6] && b.supports.end.fixed().0 == [false; 6] {
            return Err(SpecError::new("beam.supports", "a free-free beam has rigid-body modes; support at least one end"));
        }
        Ok(())
    }

    /// The kind a spec is validated as: its own, or for `auto` the one whose fields it can
    /// have: `se3` when the section has out-of-plane data (so the SE(3) model exists), `se2`
    /// otherwise. `auto` may still run a spec validated as `se3` on SE(2)
    /// ([`super::build::resolve`]).
    pub fn validated_kind(&self) -> ModelKind {
        match self.model.kind {
            ModelKind::Auto if self.beam.section.is_spatial() => ModelKind::Se3,
            ModelKind::Auto => ModelKind::Se2,
            k => k,
        }
    }

    /// The refusal of an SE(3)-only field on a spec validated as another kind.
    fn se3_only(&self, field: &str, what: &str) -> SpecError {
        if self.model.kind == ModelKind::Auto {
            SpecError::new(
                field,
                format!(
                    "{what} needs the SE(3) model, and model.kind = \"auto\" chooses it only with a section that has out-of-plane data \
                     (beam.section.width_m and height_m, or second_moment_out_m4 and torsion_constant_m4)"
                ),
            )
        } else {
            SpecError::new(field, format!("{what} applies to model.kind = \"se3\" only"))
        }
    }

    /// Model options that the chosen kind does not have are refused, not ignored.
    fn validate_model(&self) -> Result<(), SpecError> {
        let kind = self.validated_kind();
        if kind != ModelKind::Se3 {
            if !self.beam.members.is_empty() {
                return Err(self.se3_only("beam.members", "a frame of members"));
            }
            for (field, s) in [("start", &self.beam.supports.start), ("end", &self.beam.supports.end)] {
                if matches!(s, SupportSpec::Fixed(_)) {
                    return Err(self.se3_only(&format!("beam.supports.{field}"), "a list of fixed components"));
                }
            }
            let c = &self.beam.section;
            for (field, given) in [
                ("width_m", c.width_m),
                ("height_m", c.height_m),
                ("second_moment_out_m4", c.second_moment_out_m4),
                ("torsion_constant_m4", c.torsion_constant_m4),
            ] {
                if given.is_some() {
                    return Err(SpecError::new(&format!("beam.section.{field}"), "applies to model.kind = \"se3\" only"));
                }
            }
        }
        match kind {
            // (validated_kind never gives auto)
            ModelKind::Se2 | ModelKind::Auto => {
                if self.model.membrane_quadrature.is_some() {
                    return Err(SpecError::new("model.membrane_quadrature", "applies to model.kind = \"von_karman\" only"));
                }
                if self.model.rotary_inertia == Some(false) {
                    return Err(SpecError::new(
                        "model.rotary_inertia",
                        "false makes the SE(2) mass matrix singular (massless rotations); only the von Karman model can drop it",
                    ));
                }
            }
            ModelKind::Se3 => {
                if self.model.membrane_quadrature.is_some() {
                    return Err(SpecError::new("model.membrane_quadrature", "applies to model.kind = \"von_karman\" only"));
                }
                if self.model.rotary_inertia == Some(false) {
                    return Err(SpecError::new("model.rotary_inertia", "false makes the SE(3) mass matrix singular (massless rotations)"));
                }
                if self.beam.rise_m > 0.0 && !self.beam.members.is_empty() {
                    return Err(SpecError::new(
                        "beam.rise_m",
                        "an arch is one curved member in the x-y plane: a frame of beam.members has straight members only",
                    ));
                }
                for (field, s) in [("start", &self.beam.supports.start), ("end", &self.beam.supports.end)] {
                    if !s.fixed().is_subgroup() {
                        return Err(SpecError::new(
                            &format!("beam.supports.{field}"),
                            "the free components must span a subgroup: translations alone, all rotations with all or no translations, \
                             or one rotation with the translations along its axis and/or both normal to it",
                        ));
                    }
                }
                self.validate_members()?;
                return self.validate_se3_section();
            }
            ModelKind::VonKarman => {
                if self.model.mass != MassKind::Lumped {
                    return Err(SpecError::new("model.mass", "applies to model.kind = \"se2\" only (von Karman uses the consistent Hermite mass)"));
                }
            }
        }
        Ok(())
    }

    /// A frame's members: finite nonzero directions, positive lengths, element counts within
    /// the cap, summing to `length_m` and `elements`; a reference vector not parallel to its
    /// member (or a default that exists, [`super::build::member_references`]).
    fn validate_members(&self) -> Result<(), SpecError> {
        let b = &self.beam;
        if b.members.is_empty() {
            return Ok(());
        }
        for (i, m) in b.members.iter().enumerate() {
            let f = |name: &str| format!("beam.members[{i}].{name}");
            for (c, v) in m.direction.iter().enumerate() {
                finite(&format!("{}[{c}]", f("direction")), *v)?;
            }
            if m.direction.iter().all(|v| *v == 0.0) {
                return Err(SpecError::new(&f("direction"), "must not be the zero vector"));
            }
            positive(&f("length_m"), m.length_m)?;
            within(&f("elements"), m.elements, 1, caps::MAX_ELEMENTS)?;
            if let Some(r) = m.reference_vector {
                for (c, v) in r.iter().enumerate() {
                    finite(&format!("{}[{c}]", f("reference_vector")), *v)?;
                }
            }
        }
        let elements: usize = b.members.iter().map(|m| m.elements).sum();
        if elements != b.elements {
            return Err(SpecError::new("beam.elements", format!("{} differs from the members' elements summed, {elements}", b.elements)));
        }
        let length: f64 = b.members.iter().map(|m| m.length_m).sum();
        if (length - b.length_m).abs() > 1e-9 * length {
            return Err(SpecError::new("beam.length_m", format!("{} differs from the members' lengths summed, {length}", b.length_m)));
        }
        super::build::member_references(&b.members).map(|_| ())
    }

    fn validate_switch(&self) -> Result<(), SpecError> {
        within("nnm.mode", self.nnm.mode, 1, caps::MAX_MODE)?;
        if let Some(w) = &self.nnm.switch {
            if w.job.is_empty() {
                return Err(SpecError::new("nnm.switch.job", "the id of a stored job"));
            }
            within("nnm.switch.mode", w.mode, 1, caps::MAX_MODE)?;
            positive("nnm.switch.amplitude_m", w.amplitude_m)?;
            let whirl = self.integration.whirl;
            match w.onto {
                SwitchOnto::Whirl if !whirl => {
                    return Err(SpecError::new("nnm.switch.onto", "\"whirl\" needs integration.whirl = true (the whirl's shooting)"));
                }
                SwitchOnto::Whirl if w.amplitude_m != default_switch_amplitude() => {
                    return Err(SpecError::new("nnm.switch.amplitude_m", "not used by onto = \"whirl\" (the whirl keeps the planar orbit's amplitude)"));
                }
                SwitchOnto::Whirl if w.mode == self.nnm.mode => {
                    return Err(SpecError::new("nnm.switch.mode", "onto = \"whirl\": the degenerate twin of nnm.mode, not nnm.mode itself"));
                }
                SwitchOnto::Whirl if self.nnm.partner_mode.is_some() => {
                    return Err(SpecError::new("nnm.partner_mode", "not used with nnm.switch (the whirl's start is the switched planar orbit)"));
                }
                SwitchOnto::Tongue if whirl => return Err(SpecError::new("nnm.switch.onto", "a whirl job switches onto the whirl: onto = \"whirl\"")),
                _ => {}
            }
        }
        Ok(())
    }

    fn validate_loads(&self) -> Result<(), SpecError> {
        let se3 = self.validated_kind() == ModelKind::Se3;
        for (i, l) in self.loads.iter().enumerate() {
            let f = |name: &str| format!("loads[{i}].{name}");
            match l.force_n.len() {
                2 => {}
                3 if se3 => {}
                3 => return Err(self.se3_only(&f("force_n"), "a force with a z component")),
                n => return Err(SpecError::new(&f("force_n"), format!("[fx, fy] or [fx, fy, fz], got {n} numbers"))),
            }
            for (c, v) in l.force_n.iter().enumerate() {
                finite(&format!("{}[{c}]", f("force_n")), *v)?;
            }
            match l.moment_nm {
                MomentSpec::Planar(m) => finite(&f("moment_nm"), m)?,
                MomentSpec::Spatial(_) if !se3 => return Err(self.se3_only(&f("moment_nm"), "a moment vector")),
                MomentSpec::Spatial(m) => {
                    for (c, v) in m.iter().enumerate() {
                        finite(&format!("{}[{c}]", f("moment_nm")), *v)?;
                    }
                }
            }
        }
        within("load_steps", self.load_steps, 1, caps::MAX_LOAD_STEPS)
    }

    /// Shear modulus G = E / (2 (1 + ν)).
    /// The SE(3) section: a rectangle `width_m` x `height_m` that must agree with `area_m2` and
    /// `second_moment_m4` (so a spec never states two sections), or explicit
    /// `second_moment_out_m4` and `torsion_constant_m4`; not both.
    fn validate_se3_section(&self) -> Result<(), SpecError> {
        let c = &self.beam.section;
        let f = |name: &str| format!("beam.section.{name}");
        match (c.width_m, c.height_m, c.second_moment_out_m4, c.torsion_constant_m4) {
            (Some(w), Some(h), None, None) => {
                positive(&f("width_m"), w)?;
                positive(&f("height_m"), h)?;
                let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs();
                if !close(w * h, c.area_m2) {
                    return Err(SpecError::new(&f("area_m2"), format!("{} differs from width_m x height_m = {}", c.area_m2, w * h)));
                }
                if !close(w * h.powi(3) / 12.0, c.second_moment_m4) {
                    return Err(SpecError::new(
                        &f("second_moment_m4"),
                        format!("{} differs from width_m height_m³/12 = {}", c.second_moment_m4, w * h.powi(3) / 12.0),
                    ));
                }
                Ok(())
            }
            (None, None, Some(i), Some(j)) => {
                positive(&f("second_moment_out_m4"), i)?;
                positive(&f("torsion_constant_m4"), j)
            }
            (Some(_), None, ..) => Err(SpecError::new(&f("height_m"), "a rectangle needs both width_m and height_m")),
            (None, Some(_), ..) => Err(SpecError::new(&f("width_m"), "a rectangle needs both width_m and height_m")),
            (Some(_), Some(_), ..) => Err(SpecError::new(&f("width_m"), "give a rectangle or second_moment_out_m4 with torsion_constant_m4, not both")),
            (None, None, None, _) => Err(SpecError::new(
                &f("second_moment_out_m4"),
                "model.kind = \"se3\" needs width_m and height_m, or second_moment_out_m4 and torsion_constant_m4",
            )),
            (None, None, Some(_), None) => Err(SpecError::new(&f("torsion_constant_m4"), "required with second_moment_out_m4")),
        }
    }

    pub fn shear_modulus_pa(&self) -> f64 {
        self.beam.material.youngs_modulus_pa / (2.0 * (1.0 + self.beam.material.poisson_ratio))
    }
}

fn finite(field: &str, v: f64) -> Result<(), SpecError> {
    if v.is_finite() { Ok(()) } else { Err(SpecError::new(field, format!("must be a finite number, got {v}"))) }
}

fn positive(field: &str, v: f64) -> Result<(), SpecError> {
    if v.is_finite() && v > 0.0 { Ok(()) } else { Err(SpecError::new(field, format!("must be a finite number > 0, got {v}"))) }
}

fn within(field: &str, v: usize, lo: usize, hi: usize) -> Result<(), SpecError> {
    if (lo..=hi).contains(&v) { Ok(()) } else { Err(SpecError::new(field, format!("must be between {lo} and {hi}, got {v}"))) }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) const CC: &str = r#"{
      "name": "cc",
      "beam": { "length_m": 1.0, "elements": 30,
        "section": { "area_m2": 1e-4, "second_moment_m4": 8.333333333333333e-10, "thickness_m": 0.01 },
        "material": { "youngs_modulus_pa": 2.1e11, "density_kg_m3": 7850.0 },
        "supports": { "start": "clamped", "end": "clamped" } }
    }"#;

    #[test]
    fn minimal_spec_parses_with_documented_defaults() {
        let s = JobSpec::from_json(CC).unwrap();
        assert_eq!(s.model.kind, ModelKind::Auto);
        assert_eq!(s.model.mass, MassKind::Lumped);
        assert_eq!(s.integration.steps_per_period, 256);
        assert_eq!(s.integration.rho_inf, 1.0);
        assert!((s.beam.section.shear_factor - 5.0 / 6.0).abs() < 1e-16);
        assert_eq!(s.beam.material.poisson_ratio, 0.3);
    }

    fn err(text: &str) -> SpecError {
        JobSpec::from_json(text).unwrap_err()
    }

    /// `nnm.switch.onto`: absent is a tongue and stays out of the stored spec; `"whirl"` needs
    /// the whirl's shooting and the planar mode's twin, and takes no amplitude or partner.
    #[test]
    fn a_switch_onto_the_whirl_is_checked() {
        let whirl: serde_json::Value = serde_json::from_str(include_str!("../../jobs/square-cantilever-whirl-se3.json")).unwrap();
        let with = |edit: &dyn Fn(&mut serde_json::Value)| {
            let mut v = whirl.clone();
            v["nnm"] = serde_json::json!({ "mode": 2, "switch": { "job": "j", "seq": 3, "mode": 1, "onto": "whirl" } });
            edit(&mut v);
            v.to_string()
        };
        let ok = JobSpec::from_json(&with(&|_| {})).unwrap();
        assert_eq!(ok.nnm.switch.as_ref().unwrap().onto, SwitchOnto::Whirl);
        assert!(serde_json::to_string(&ok).unwrap().contains("\"onto\":\"whirl\""));
        assert_eq!(err(&with(&|v| v["integration"]["whirl"] = false.into())).field, "nnm.switch.onto");
        assert_eq!(err(&with(&|v| v["nnm"]["switch"]["amplitude_m"] = 1e-3.into())).field, "nnm.switch.amplitude_m");
        assert_eq!(err(&with(&|v| v["nnm"]["switch"]["mode"] = 2.into())).field, "nnm.switch.mode");
        assert_eq!(err(&with(&|v| v["nnm"]["partner_mode"] = 1.into())).field, "nnm.partner_mode");
        assert_eq!(err(&with(&|v| v["nnm"]["switch"]["onto"] = "tongue".into())).field, "nnm.switch.onto");
        assert!(err(&with(&|v| v["nnm"]["switch"]["onto"] = "circle".into())).field.starts_with("nnm.switch"));
        let mut tongue = whirl.clone();
        tongue["integration"] = serde_json::json!({ "half_period": true });
        tongue["nnm"] = serde_json::json!({ "mode": 2, "switch": { "job": "j", "seq": 3, "mode": 4 } });
        let t = JobSpec::from_json(&tongue.to_string()).unwrap();
        assert_eq!(t.nnm.switch.as_ref().unwrap().onto, SwitchOnto::Tongue);
        assert!(!serde_json::to_string(&t).unwrap().contains("onto"));
    }

    #[test]
    fn trailing_bytes_after_the_document_are_refused() {
        let e = err(&format!("{CC} xyz"));
        assert!(e.syntax && e.message.contains("trailing"), "{e}");
        assert!(JobSpec::from_json(&format!("{CC} \n\t ")).is_ok());
    }

    #[test]
    fn bad_specs_name_the_field() {
        assert_eq!(err(&CC.replace("\"elements\": 30", "\"elements\": 0")).field, "beam.elements");
        assert_eq!(err(&CC.replace("\"elements\": 30", "\"elements\": 100000000")).field, "beam.elements");
        assert_eq!(err(&CC.replace("\"area_m2\": 1e-4", "\"area_m2\": -1e-4")).field, "beam.section.area_m2");
        assert_eq!(err(&CC.replace("\"length_m\": 1.0", "\"length_m\": 0.0")).field, "beam.length_m");
        let e = err(&CC.replace("\"area_m2\"", "\"aera_m2\""));
        assert_eq!(e.field, "beam.section.aera_m2");
        assert!(e.message.contains("aera_m2"), "{}", e.message);
        let e = err(&CC.replace("\"clamped\" }", "\"glued\" }"));
        assert!(e.field.starts_with("beam.supports"), "{e}");
        let e = err("{ \"beam\": ");
        assert!(!e.message.is_empty());
        let e = err(&CC.replace("\"elements\": 30", "\"elements\": -3"));
        assert_eq!(e.field, "beam.elements");
        let e = err(&CC.replace("\"elements\": 30", "\"elements\": 30, \"rise_m\": 0.9"));
        assert_eq!(e.field, "beam.rise_m");
        let tongues = |k: &str| CC.replace("\n    }", &format!(",\n      \"continuation\": {{ \"skip_tongues_from_harmonic\": {k} }}\n    }}"));
        assert_eq!(err(&tongues("1")).field, "continuation.skip_tongues_from_harmonic");
        assert_eq!(JobSpec::from_json(&tongues("7")).unwrap().continuation.skip_tongues_from_harmonic, Some(7));
        let half = |fields: &str| CC.replace("\n    }", &format!(",\n      \"integration\": {{ {fields} }}\n    }}"));
        assert!(JobSpec::from_json(&half("\"half_period\": true")).unwrap().integration.half_period);
        assert_eq!(err(&half("\"half_period\": true, \"steps_per_period\": 255")).field, "integration.half_period");
        assert_eq!(err(&half("\"half_period\": true, \"rho_inf\": 0.9")).field, "integration.half_period");
        let share = |v: &str| CC.replace("\n    }", &format!(",\n      \"continuation\": {{ \"tongue_share\": {v} }}\n    }}"));
        assert_eq!(err(&share("0")).field, "continuation.tongue_share");
        assert_eq!(err(&share("1.5")).field, "continuation.tongue_share");
        assert_eq!(JobSpec::from_json(&share("0.001")).unwrap().continuation.tongue_share, 0.001);
        // skip_unresolved_tongues: false by default and then left out of the stored spec (the
        // bodies of earlier jobs keep their hash)
        assert!(!JobSpec::from_json(CC).unwrap().continuation.skip_unresolved_tongues);
        assert!(!serde_json::to_string(&JobSpec::from_json(CC).unwrap()).unwrap().contains("skip_unresolved_tongues"));
        let unresolved = CC.replace("\n    }", ",\n      \"continuation\": { \"skip_unresolved_tongues\": true }\n    }");
        assert!(JobSpec::from_json(&unresolved).unwrap().continuation.skip_unresolved_tongues);
    }
}

#[cfg(test)]
mod frame_tests;
