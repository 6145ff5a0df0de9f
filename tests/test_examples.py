"""The examples that ship: the active-mass-driver building and the portal frame, each run."""

from __future__ import annotations

import importlib.util
import time
from pathlib import Path

import numpy as np
import pytest

import robustrel as rr
from robustrel.examples import amd_building as amd

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _module(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# --------------------------------------------------------------------------- portal frame
def test_portal_frame_with_rigid_beams_is_the_shear_building():
    frame = _module("portal_frame")
    p = {n: np.array([2.0e5, 3.0e5]) for n in frame.COLUMNS}
    p.update({n: np.array([1e14, 1e14]) for n in frame.BEAMS})  # rigid beams: no joint rotation
    K = frame.frame_stiffness(p)
    story = 2 * 12 * p["EIc1"] / frame.HEIGHT ** 3  # two fixed-fixed columns per story
    expected = np.array([[2, -1, 0], [-1, 2, -1], [0, -1, 1]])[None] * story[:, None, None]
    np.testing.assert_allclose(K, expected, rtol=1e-6, atol=1e-8 * story.max())
    # flexible beams make every story softer than that, and K stays symmetric positive definite
    p.update({n: np.array([3.0e5, 3.0e5]) for n in frame.BEAMS})
    K = frame.frame_stiffness(p)
    np.testing.assert_allclose(K, np.swapaxes(K, 1, 2), rtol=1e-12)
    assert np.all(np.linalg.eigvalsh(K) > 0)
    assert np.all(np.diagonal(K, axis1=1, axis2=2)[:, 0] < 2 * story)


def test_portal_frame_sorm_inside_importance_sampling():
    frame = _module("portal_frame")
    results = frame.main(("sorm",))
    for name, problem in frame.problems().items():
        sorm = results[f"{name}/sorm"]
        # +-4 % at 95 % (IS at 1 % c.o.v.: stability 3.481e-5, drift 9.221e-5)
        sampled = rr.analyze(problem, "is", seed=0, target_cov=0.02)
        assert sorm.status == "converged", sorm.messages
        lo, hi = sampled.ci
        assert lo <= sorm.failure_probability <= hi, (name, sorm.failure_probability, lo, hi)


# ------------------------------------------------------------- active-mass-driver building
def test_amd_building_model():
    structure = amd.structure()
    assert structure.n_total_dof == 11 and structure.dof_labels[-1] == "AMD on 10"
    loop = amd.loop()
    assert loop.n_states == 22 + 3 + 25  # plant, Pade block, LQG compensator
    nominal = amd.nominal()
    A = loop.assemble({k: np.array([v]) for k, v in nominal.items()}).A[0]
    assert np.linalg.eigvals(A).real.max() < 0
    x10, s1 = rr.rms(loop, nominal, ["x10", "s1"], spectral_density=amd.SPECTRAL_DENSITY)[0]
    assert x10 < amd.THRESHOLDS["roof_drift"] and s1 < amd.THRESHOLDS["stroke"]


@pytest.mark.slow
@pytest.mark.parametrize("limit_state", amd.LIMIT_STATES)
def test_amd_building_sorm_inside_importance_sampling(limit_state):
    problem = amd.problem(limit_state)
    t0 = time.perf_counter()
    sorm = rr.analyze(problem, "sorm")
    t1 = time.perf_counter()
    # +-6 % at 95 %: at target_cov 0.05 the interval of `is` under-covers here (stroke: 2 of
    # seeds 0-5 miss SORM, and their spread is 7.9 %, not 5 %), too loose a reference for SORM
    sampled = rr.analyze(problem, "is", seed=0, target_cov=0.03)
    t2 = time.perf_counter()
    lo, hi = sampled.ci
    print(f"\n{limit_state}: SORM p = {sorm.failure_probability:.4g} (beta {sorm.beta:.4f}, "
          f"{sorm.status}, {sorm.n_evaluations} evaluations, {t1 - t0:.1f} s); IS p = "
          f"{sampled.failure_probability:.4g} [{lo:.4g}, {hi:.4g}] ({sampled.n_evaluations} "
          f"evaluations, {t2 - t1:.1f} s)")
    assert sorm.status == "converged", sorm.messages
    assert sampled.status == "converged", sampled.messages
    assert lo <= sorm.failure_probability <= hi


# ------------------------------------------------ frame with rotations kept, as a problem file
def test_frame_file_states_the_element_stiffness_and_sorm_agrees_with_sampling():
    frame = _module("portal_frame")
    pf = rr.load_problem_file(EXAMPLES / "frame_rotations.toml")
    problem = pf.problem("lqr", "drift")
    structure = problem.limit_state.loop.structure
    assert structure.n_dof == 6 and structure.mode_shape_states["joint 2R"] == 5
    p = problem.space.as_mapping(problem.space.sample(20, np.random.default_rng(0))[1])
    K = structure.second_order(p)[2]
    # the expressions of the file are the element matrices summed joint by joint
    np.testing.assert_allclose(K, frame.frame_matrix(p, 2), rtol=1e-12, atol=1e-9)
    for name in ("stability", "drift"):
        problem = pf.problem("lqr", name)
        sorm = rr.analyze(problem, "sorm")
        # +-4 % at 95 %: SORM is within 1 % of importance sampling at 0.5 % c.o.v. (6.91e-8)
        sampled = rr.analyze(problem, "is", seed=0, target_cov=0.02)
        assert sorm.status == "converged", sorm.messages
        lo, hi = sampled.ci
        assert lo <= sorm.failure_probability <= hi, (name, sorm.failure_probability, lo, hi)
