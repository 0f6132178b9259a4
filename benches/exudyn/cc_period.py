#!/usr/bin/env python3
"""Exudyn side of the lienm step-timing comparison: one plain period of free vibration of a
clamped-clamped geometrically exact (Simo-Reissner, shear-deformable) 2D beam.

Same beam as lienm's jobs/cc-nnm1-se2.json: L = 1 m, 30 elements, 10 mm x 10 mm steel section
(A = 1e-4 m^2, I = 8.333e-10 m^4, E = 210 GPa, rho = 7850 kg/m^3, nu = 0.3, shear factor 5/6).
Initial state: linear mode 1 scaled to a mid-span transverse displacement of one thickness
(0.01 m), zero velocity. One linear period T = 1/f1 in 256 constant steps of the trapezoidal rule
(Newmark beta = 1/4, gamma = 1/2, which is also Exudyn's generalized-alpha at spectral radius 1).

Run from the repository root:

    python3 benches/exudyn/cc_period.py            # regular exudyn module (exudynCPP)
    python3 benches/exudyn/cc_period.py --fast     # exudynCPPfast (no range checks, AVX2)
    python3 benches/exudyn/cc_period.py --reps 9   # more repetitions

What is timed: the wall time of mbs.SolveDynamic(...) only (model build, Assemble and the
eigenvalue analysis are outside the clock). SolveDynamic includes Exudyn's per-call solver
set-up (system vectors, mass matrix, initial accelerations), which is small next to 256 steps
but is reported separately via Exudyn's own timers. Best and median of --reps repetitions; each
repetition starts again from the same initial coordinates stored in the system (SolveDynamic
does not overwrite them unless updateInitialValues=True).

The last line printed is one JSON object (the headline configuration, see HEADLINE below).
"""

import argparse
import json
import statistics
import sys
import time

parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
parser.add_argument("--fast", action="store_true", help="load exudynCPPfast (no range checks) instead of exudynCPP")
parser.add_argument("--reps", type=int, default=7, help="repetitions per configuration (best and median reported; >= 5)")
parser.add_argument("--elements", type=int, default=30)
parser.add_argument("--steps", type=int, default=256, help="steps per period")
args = parser.parse_args()

if args.fast:
    sys.exudynFast = True  # must be set before the first `import exudyn`

import numpy as np
import exudyn as exu
from exudyn.itemInterface import (CoordinateConstraint, MarkerNodeCoordinate, NodePointGround, NodeRigidBody2D,
                                  ObjectBeamGeometricallyExact2D)

# ---------------------------------------------------------------------------------------------
# Beam data (identical to lienm jobs/cc-nnm1-se2.json)
# ---------------------------------------------------------------------------------------------
L = 1.0
NE = args.elements
WIDTH = 0.01
THICK = 0.01
A = 1e-4                      # = WIDTH * THICK
I = 8.333333333333334e-10     # = WIDTH * THICK**3 / 12
E = 210e9
RHO = 7850.0
NU = 0.3
G = E / (2.0 * (1.0 + NU))
KAPPA = 5.0 / 6.0             # shear correction factor
AMPLITUDE = THICK             # mid-span transverse displacement of the initial mode shape

EA, GAk, EI = E * A, KAPPA * G * A, E * I
RHO_A, RHO_I = RHO * A, RHO * I   # translational mass per length, rotary inertia per length


def build():
    """Build and assemble the clamped-clamped beam; returns (mbs, SC, node list, constrained
    ODE2 indices, ODE2 index of the mid-span transverse coordinate)."""
    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    le = L / NE
    # NodeRigidBody2D: coordinates (u_x, u_y, theta), displacements and rotation are additive to the
    # reference (x_k, 0, 0). Cross-section reference angle 0 = section along the y axis.
    nodes = [mbs.AddNode(NodeRigidBody2D(referenceCoordinates=[k * le, 0.0, 0.0])) for k in range(NE + 1)]
    for k in range(NE):
        mbs.AddObject(ObjectBeamGeometricallyExact2D(
            nodeNumbers=[nodes[k], nodes[k + 1]],   # 2-node (linear) element
            length=le,
            massPerLength=RHO_A,
            crossSectionInertia=RHO_I,
            bendingStiffness=EI,
            axialStiffness=EA,
            shearStiffness=GAk,
            visualization={'show': False, 'drawHeight': THICK, 'color': [-1., -1., -1., -1.]}))
    # Clamp both end nodes: each of the 3 nodal coordinates is tied to a ground coordinate by a
    # CoordinateConstraint (one Lagrange multiplier each, 6 algebraic equations in total; lienm
    # instead removes the 6 dofs, so Exudyn solves 93 + 6 = 99 unknowns per Newton iteration
    # against lienm's 87).
    nGround = mbs.AddNode(NodePointGround(referenceCoordinates=[0.0, 0.0, 0.0]))
    mGround = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=nGround, coordinate=0))
    for n in (nodes[0], nodes[-1]):
        for j in range(3):
            m = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=n, coordinate=j))
            mbs.AddObject(CoordinateConstraint(markerNumbers=[mGround, m]))
    mbs.Assemble()
    constrained = [mbs.GetNodeODE2Index(n) + j for n in (nodes[0], nodes[-1]) for j in range(3)]
    mid = mbs.GetNodeODE2Index(nodes[NE // 2]) + 1   # NE even: node NE/2 is at x = L/2
    return mbs, SC, nodes, constrained, mid


def first_bending_mode(mbs, constrained, nodes):
    """Linear modes about the reference state via Exudyn's ComputeODE2Eigenvalues (dense eigh of the
    element-assembled K and M with the clamped coordinates removed). Returns f1 [Hz] and the full
    ODE2 vector of the first mode with a significant transverse component (= mode 1 here)."""
    omega2, vecs = mbs.ComputeODE2Eigenvalues(constrainedCoordinates=constrained, numberOfEigenvalues=6, ignoreAlgebraicEquations=True,
                                              useSparseSolver=False)
    ix = [mbs.GetNodeODE2Index(n) for n in nodes]
    iy = [mbs.GetNodeODE2Index(n) + 1 for n in nodes]
    for i in range(len(omega2)):
        phi = vecs[:, i]
        if np.max(np.abs(phi[iy])) > np.max(np.abs(phi[ix])):   # bending (transverse), not axial
            return np.sqrt(omega2[i]) / (2 * np.pi), phi, np.sqrt(omega2[:6]) / (2 * np.pi)
    raise RuntimeError("no bending mode among the first 6")


# Newton tolerances. Exudyn's Newton test is on the force residual, not on the increment:
# converged when |r|_2 / |r_predictor|_2 <= relativeTolerance  OR  |r|_2 <= absoluteTolerance,
# |r|_2 being the L2 norm of the full residual (93 ODE2 equations in N / N m, 6 constraint
# equations in m) at the end of the iteration. For this beam (EA = 2.1e7 N) the residual cannot
# go below ~3e-7 N (round-off in the element forces), so Exudyn's default absoluteTolerance of
# 1e-10 is never reachable: with it, a step converges only if the relative test is met, which
# fails at small amplitudes (the predictor residual is small there). We therefore use
# relativeTolerance = 1e-10 (as asked) together with absoluteTolerance = 1e-6 N, i.e. "iterate
# until the residual is 1e-10 of the predictor's or at the round-off floor".
REL_TOL = 1e-10
ABS_TOL = 1e-6


def settings(steps, endTime, fullNewton=True, sparse=False, relTol=REL_TOL, absTol=ABS_TOL, newmark=True):
    """Simulation settings: constant-step trapezoidal rule, no output of any kind, one thread."""
    s = exu.SimulationSettings()
    ti = s.timeIntegration
    ti.solverType = exu.DynamicSolverType.GeneralizedAlpha   # Exudyn's implicit 2nd-order solver (index 3)
    ti.startTime = 0.0
    ti.endTime = endTime
    ti.numberOfSteps = steps
    ti.automaticStepSize = False           # constant h = T / steps
    ti.adaptiveStep = False                # never reduce/increase h (would change the step count)
    ti.verboseMode = 0
    ti.stepInformation = 0
    ga = ti.generalizedAlpha
    if newmark:
        # Trapezoidal rule = Newmark with beta = 1/4, gamma = 1/2 (average acceleration).
        ga.useNewmark = True
        ga.newmarkBeta = 0.25
        ga.newmarkGamma = 0.5
    else:
        # Exudyn's generalized-alpha (Arnold-Bruls form) at spectral radius 1: alpha_m = alpha_f = 1/2,
        # beta = 1/4, gamma = 1/2; the same scheme (checked below: same result to round-off).
        ga.useNewmark = False
        ga.spectralRadius = 1.0
    ga.useIndex2Constraints = False        # index-3 (position-level) constraints; the clamps are linear
    ga.computeInitialAccelerations = True  # a0 = M^-1 (-f_int(q0)) from the displaced initial state
    nw = ti.newton
    nw.relativeTolerance = relTol
    nw.absoluteTolerance = absTol
    # useModifiedNewton=False: Jacobian (element AD Jacobians assembled) and LU refactorisation in
    # every Newton iteration, as lienm does. Exudyn's time-integration default is True: the
    # Jacobian is kept across iterations and steps and only recomputed on poor contraction.
    nw.useModifiedNewton = not fullNewton
    nw.maxIterations = 25
    nw.numericalDifferentiation.forODE2 = False   # element Jacobian by Exudyn's automatic differentiation (default)
    ti.reuseConstantMassMatrix = True      # mass matrix is constant: assembled once per SolveDynamic (default)
    # linear solver for the (93 + 6) x (93 + 6) iteration matrix: Exudyn's own dense LU or Eigen's sparse LU
    s.linearSolver.solverType = exu.LinearSolverType.EigenSparse if sparse else exu.LinearSolverType.EXUdense
    # sparse only: the sparsity pattern never changes, so Eigen's symbolic analysis is done once per solve
    s.linearSolver.reuseAnalyzedPattern = sparse
    # no output at all
    s.solution.file.write = False
    s.solution.sensors.active = False
    s.solution.sensors.writePeriod = 1e10
    s.solution.restart.write = False
    s.show.computationTime = False
    s.show.globalTimers = False
    s.show.statistics = False
    s.parallel.numberOfThreads = 1
    return s


def run(mbs, s, reps):
    """Solve `reps` times from the same stored initial state (SolveDynamic starts from the initial
    coordinates each call); returns wall times, solver counters of the last run, final ODE2 coords."""
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        mbs.SolveDynamic(s, storeSolver=True, autoAssemble=False)   # raises exu.SolverError on failure
        times.append(time.perf_counter() - t0)
    it = mbs.sys['dynamicSolver'].it
    stats = dict(newton_iterations=it.newtonStepsCount, jacobians=it.newtonJacobiCount, steps=it.numberOfSteps,
                 solver_total=mbs.sys['dynamicSolver'].timer.total)   # Exudyn's internal timer of the solve
    q = np.array(mbs.systemData.GetODE2Coordinates(exu.ConfigurationType.Current))
    return times, stats, q


class Quiet:
    """Silence Exudyn's printed failure advice (it prints to stdout before raising)."""
    def __enter__(self):
        import io
        self.old, sys.stdout = sys.stdout, io.StringIO()
    def __exit__(self, *a):
        sys.stdout = self.old


CONFIGS = [  # label, fullNewton, sparse, relTol, absTol
    ("full Newton, dense LU (EXUdense)", True, False, REL_TOL, ABS_TOL),
    ("full Newton, sparse LU (EigenSparse)", True, True, REL_TOL, ABS_TOL),
    ("modified Newton (Exudyn default), dense LU", False, False, REL_TOL, ABS_TOL),
    ("modified Newton (Exudyn default), sparse LU", False, True, REL_TOL, ABS_TOL),
    ("all Exudyn Newton defaults: modified Newton, dense LU, relTol 1e-8, absTol 1e-10", False, False, 1e-8, 1e-10),
]
HEADLINE = "full Newton, sparse LU (EigenSparse)"


def main():
    mbs, SC, nodes, constrained, mid = build()
    nODE2 = mbs.systemData.ODE2Size()
    f1, phi, f6 = first_bending_mode(mbs, constrained, nodes)
    T = 1.0 / f1
    steps = args.steps

    print(f"exudyn {exu.__version__} (module: {'exudynCPPfast' if args.fast else 'exudynCPP'}), python {sys.version.split()[0]}, numpy {np.__version__}")
    print(f"beam: L={L} m, {NE} two-node ObjectBeamGeometricallyExact2D elements, EA={EA:.6g} N, kGA={GAk:.6g} N, EI={EI:.6g} N m^2, "
          f"rhoA={RHO_A:.6g} kg/m, rhoI={RHO_I:.6g} kg m")
    print(f"unknowns: {nODE2} ODE2 coordinates + {mbs.systemData.AEsize()} Lagrange multipliers (clamps)")
    print("mass: Exudyn's element mass matrix = consistent (linear shape functions, exactly integrated), "
          "section inertia diag(rhoA, rhoA, rhoI); constant, assembled once per solve")
    print(f"first natural frequencies [Hz] (ComputeODE2Eigenvalues): {', '.join(f'{f:.4f}' for f in f6)}")
    print(f"f1 (first bending) = {f1:.6f} Hz, T = {T:.9f} s   [lienm, lumped mass: 53.251 Hz; Timoshenko theory: 53.13 Hz]")
    print(f"{steps} steps per period, h = {T / steps:.6e} s; Newton relTol = {REL_TOL:g}, absTol = {ABS_TOL:g} N unless stated")

    results = {}
    for amp in (AMPLITUDE, 1e-2 * THICK):
        # initial coordinates: mode 1 (in the nodal coordinates u_x, u_y, theta, all additive)
        # scaled to the wanted mid-span transverse displacement; zero velocity
        q0 = phi * (amp / phi[mid])
        mbs.systemData.SetODE2Coordinates(q0.tolist(), configuration=exu.ConfigurationType.Initial)
        mbs.systemData.SetODE2Coordinates_t([0.0] * nODE2, configuration=exu.ConfigurationType.Initial)
        print(f"\n=== initial mid-span displacement {amp:g} m ({amp / THICK:g} thickness) ===")
        # check: Newmark(1/4, 1/2) and generalized-alpha(rho_inf = 1) are the same scheme here
        _, _, qn = run(mbs, settings(steps, T, newmark=True), 1)
        _, _, qg = run(mbs, settings(steps, T, newmark=False), 1)
        print(f"check: |q(T) Newmark(1/4,1/2) - q(T) gen-alpha(rho=1)|_inf = {np.max(np.abs(qn - qg)):.3e} m")
        for label, full, sparse, rt, at in CONFIGS:
            print(f"- {label}:")
            try:
                with Quiet():
                    t1, st1, q1 = run(mbs, settings(steps, T, full, sparse, rt, at), args.reps)
                    t10, st10, q10 = run(mbs, settings(10 * steps, 10 * T, full, sparse, rt, at), max(2, (args.reps + 1) // 2))
            except exu.SolverError:
                print("    FAILED: Newton did not converge (the residual does not get below absoluteTolerance)")
                continue
            r = dict(best=min(t1), median=statistics.median(t1), best10=min(t10) / 10, median10=statistics.median(t10) / 10,
                     it_per_step=st1['newton_iterations'] / st1['steps'], jac_per_step=st1['jacobians'] / st1['steps'],
                     mid_T=float(q1[mid]), mid_10T=float(q10[mid]))
            results[(amp, label)] = r
            print(f"    1 period       : best {r['best'] * 1e3:8.3f} ms, median {r['median'] * 1e3:8.3f} ms over {len(t1)} runs "
                  f"-> {r['best'] / steps * 1e6:6.1f} us/step (Exudyn's own solver timer: {st1['solver_total'] * 1e3:.3f} ms)")
            print(f"    10 periods / 10: best {r['best10'] * 1e3:8.3f} ms, median {r['median10'] * 1e3:8.3f} ms over {len(t10)} runs "
                  f"-> {r['best10'] / steps * 1e6:6.1f} us/step")
            print(f"    {st1['steps']} steps, {st1['newton_iterations']} Newton iterations ({r['it_per_step']:.3f}/step), "
                  f"{st1['jacobians']} Jacobian evaluations+factorisations ({r['jac_per_step']:.3f}/step)")
            print(f"    mid-span u_y: q0 = {amp:.6e} m, at T = {r['mid_T']:.9e} m, at 10T = {r['mid_10T']:.9e} m")

    h = results[(AMPLITUDE, HEADLINE)]
    dflt = results.get((AMPLITUDE, CONFIGS[4][0]))
    line = {
        "exudyn_version": exu.__version__,
        "module": "exudynCPPfast" if args.fast else "exudynCPP",
        "f1_hz": round(float(f1), 6),
        "elements": NE,
        "steps": steps,
        "periods": 1,
        "amplitude_m": AMPLITUDE,
        "best_s_per_period": h['best'],
        "median_s_per_period": h['median'],
        "best_s_per_period_from_10_periods": h['best10'],
        "newton_iterations_per_step": h['it_per_step'],
        "midspan_at_T": h['mid_T'],
        "full_newton_dense_best_s_per_period": results[(AMPLITUDE, CONFIGS[0][0])]['best'],
        "modified_newton_sparse_best_s_per_period": results[(AMPLITUDE, CONFIGS[3][0])]['best'],
        "modified_newton_sparse_newton_iterations_per_step": results[(AMPLITUDE, CONFIGS[3][0])]['it_per_step'],
        "exudyn_defaults_best_s_per_period": dflt['best'] if dflt else None,
        "exudyn_defaults_newton_iterations_per_step": dflt['it_per_step'] if dflt else None,
        "settings": ("GeneralizedAlpha solver with useNewmark=True, newmarkBeta=0.25, newmarkGamma=0.5 (trapezoidal rule), "
                     f"{steps} constant steps, full Newton (useModifiedNewton=False: Jacobian + LU every iteration), "
                     f"relativeTolerance={REL_TOL:g} (residual / predictor residual), absoluteTolerance={ABS_TOL:g} N, "
                     "EigenSparse LU (reuseAnalyzedPattern=True), element Jacobian by automatic differentiation, consistent mass, "
                     "clamps as 6 CoordinateConstraints (Lagrange multipliers), no output, numberOfThreads=1"),
    }
    print(json.dumps(line))


if __name__ == "__main__":
    main()
