"""Damped-least-squares IK and the Fourier-series kinematics model, against the DH forward kinematics."""

from __future__ import annotations

import numpy as np
import pytest

from calib.transforms import from_ur_pose
from grasp.kinematics import UR5, DHParameters, FourierKinematics, URKinematics, pose_error, solve_dls
from grasp.kinematics.analytic_ik import analytic_flange_solutions
from grasp.kinematics.dh import flange_pose

TCP = from_ur_pose([0.0, 0.01, 0.14, 0.0, 0.0, 0.3])


def random_q(count, seed):
    return np.random.default_rng(seed).uniform(-np.pi, np.pi, (count, 6))


def calibrated_ur5(seed=7) -> DHParameters:
    """A UR5 whose identified table differs from the published one by about a millimetre and a milliradian."""
    rng = np.random.default_rng(seed)
    return DHParameters("ur5", d=UR5.d + rng.normal(0, 1e-3, 6), a=UR5.a + rng.normal(0, 1e-3, 6),
                        alpha=UR5.alpha + rng.normal(0, 1e-3, 6), theta_offset=rng.normal(0, 1e-3, 6))


@pytest.fixture(scope="module")
def nominal_series():
    return FourierKinematics.fit(URKinematics(T_flange_tcp=TCP).forward)


def test_dls_converges_from_a_perturbed_seed():
    arm = URKinematics(T_flange_tcp=TCP)
    rng = np.random.default_rng(1)
    for q in random_q(20, 2):
        result = solve_dls(arm, arm.forward(q), q + rng.normal(0, 0.05, 6))
        assert result.converged, result
        assert result.position_error_m < 1e-12 and result.rotation_error_rad < 1e-12
        assert np.linalg.norm(pose_error(arm.forward(result.q), arm.forward(q))) < 1e-11


def test_dls_reports_an_unreachable_target():
    arm = URKinematics()
    target = arm.forward(np.zeros(6))
    target[:3, 3] = [1.5, 0.0, 0.2]
    result = solve_dls(arm, target, np.zeros(6), max_iterations=30)
    assert not result.converged and result.position_error_m > 0.5


def test_calibrated_table_makes_the_closed_form_inexact_and_dls_repairs_it():
    arm = URKinematics(calibrated_ur5(), TCP)
    assert not arm.dh.is_nominal() and UR5.is_nominal()
    worst_closed_form, worst_refined, edge_poses = 0.0, 0.0, 0
    for q in random_q(50, 3):
        T = arm.forward(q)
        closed_form = analytic_flange_solutions(arm.dh, T @ np.linalg.inv(TCP))
        refined = arm.ik_solutions(T)
        assert len(refined) >= 1
        worst_refined = max(worst_refined, np.abs(arm.forward(refined)[:, :3, 3] - T[:3, 3]).max())
        if len(closed_form):
            worst_closed_form = max(worst_closed_form, np.abs(arm.forward(closed_form)[:, :3, 3] - T[:3, 3]).max())
            assert np.abs(arm.ik_closest(T, q) - q).max() < 1e-6
        else:
            edge_poses += 1  # the nominal arm cannot reach it: seeded from a nearby pose
    assert worst_closed_form > 1e-4
    assert worst_refined < 1e-10
    assert edge_poses >= 1


def test_fourier_series_reproduces_the_dh_fk(nominal_series):
    arm = URKinematics(T_flange_tcp=TCP)
    Q = random_q(2000, 4)
    assert nominal_series.feature_count == 3 ** 6
    position, rotation = nominal_series.raw(Q)
    T = arm.forward(Q)
    assert np.abs(position - T[:, :3, 3]).max() < 1e-9
    assert np.abs(rotation - T[:, :3, :3]).max() < 1e-9
    assert np.abs(nominal_series.forward(Q) - T).max() < 1e-9


def test_flange_position_needs_few_fourier_terms():
    series = FourierKinematics.fit(URKinematics().forward)
    counts = series.term_counts(1e-10)
    assert counts[:3].max() <= 20
    # The flange position does not depend on q6: no position term carries a cos/sin of q6.
    q6_terms = np.arange(series.feature_count) % 3 != 0
    assert np.abs(series.coefficients[q6_terms, :3]).max() < 1e-10


def test_fourier_jacobian_is_the_dh_jacobian(nominal_series):
    arm = URKinematics(T_flange_tcp=TCP)
    for q in random_q(20, 5):
        assert np.abs(nominal_series.jacobian(q) - arm.jacobian(q)).max() < 1e-9


def test_fourier_series_of_a_calibrated_table_is_exact():
    arm = URKinematics(calibrated_ur5(), TCP)
    series = FourierKinematics.fit(arm.forward, seed=3)
    Q = random_q(500, 6)
    assert np.abs(series.forward(Q) - arm.forward(Q)).max() < 1e-9


def test_higher_harmonics_absorb_a_periodic_joint_error():
    def geared(Q):
        # A twice-per-turn transmission error of 0.2 mrad on joint 2: not a DH chain any more.
        Q = np.array(Q, dtype=np.float64)
        Q[..., 1] += 2e-4 * np.sin(2 * Q[..., 1])
        return flange_pose(UR5, Q)

    Q = random_q(500, 8)
    truth = geared(Q)[:, :3, 3]
    first_order = FourierKinematics.fit(geared)
    higher = FourierKinematics.fit(geared, harmonics=(1, 3, 1, 1, 1, 1))
    first_error = np.abs(first_order.raw(Q)[0] - truth).max()
    higher_error = np.abs(higher.raw(Q)[0] - truth).max()
    assert first_error > 5e-5
    assert higher_error < 1e-7
    # The higher-harmonic model is then the IK model: DLS on it reaches the geared robot's pose.
    q_true = np.array([0.3, -1.3, 1.4, -1.6, -1.5, 0.2])
    target = geared(q_true)
    seed = URKinematics().ik_closest(target, q_true)
    result = solve_dls(higher, target, seed, position_tolerance_m=1e-11, rotation_tolerance_rad=1e-9)
    assert result.converged
    assert np.abs(geared(result.q)[:3, 3] - target[:3, 3]).max() < 1e-7
    assert np.abs(geared(seed)[:3, 3] - target[:3, 3]).max() > 1e-5
    assert np.abs(result.q - q_true).max() < 1e-6
