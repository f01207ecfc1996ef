"""Tip compliance: the exact linearisation against central finite differences of the forward
solve, its symmetry, the integral approximation's limits, and the ellipsoid."""
import numpy as np
import pytest

from conftest import make_model


def _rotvec(Ra, Rb):
    D = Ra @ Rb.T
    return 0.5 * np.array([D[2, 1] - D[1, 2], D[0, 2] - D[2, 0], D[1, 0] - D[0, 1]])


def finite_difference_compliance(model, p, F0=np.zeros(3), hF=2e-4, hM=2e-6):
    C = np.zeros((6, 6))
    for j in range(6):
        w = np.zeros(6)
        w[j] = hF if j < 3 else hM
        a = model.forward(p, F0 + w[:3], w[3:], warm=False)
        b = model.forward(p, F0 - w[:3], -w[3:], warm=False)
        assert a.converged and b.converged
        C[:3, j] = (a.tip - b.tip) / (2 * w[j])
        C[3:, j] = _rotvec(a.rotation, b.rotation) / (2 * w[j])
    return C


CASES = [((0.0, 0.0, 0.0), (0, 0, 0)), ((0.5, 0.0, 0.0), (0, 0, 0)), ((0.8, 0.3, 0.0), (0, 0, 0)),
         ((1.5, 1.0, 0.0), (0, 0, 0)), ((0.5, 0.2, 0.1), (0.05, -0.02, 0.1))]


@pytest.mark.parametrize("p, F", CASES)
def test_exact_compliance_equals_central_finite_differences(model, p, F):
    C = model.forward(p, tip_force=F, compliance=True, warm=False).compliance
    Cfd = finite_difference_compliance(model, p, np.array(F, float))
    big = np.abs(C) > 0.01 * np.abs(C).max()
    rel = np.abs(C - Cfd)[big] / np.abs(C)[big]
    assert rel.max() < 1e-3
    # and the small entries are small in the same way
    assert np.abs(C - Cfd)[~big].max() < 1e-3 * np.abs(C).max()


@pytest.mark.parametrize("p, F", CASES)
def test_translational_block_is_symmetric_positive_definite(model, p, F):
    C = model.forward(p, tip_force=F, compliance=True, warm=False).compliance
    Cff = C[:3, :3]
    # symmetric as the physics is conservative; the discrete RK4 map keeps it to ~2e-6 at 24 steps
    assert np.abs(Cff - Cff.T).max() < 1e-5 * np.abs(Cff).max()
    assert np.linalg.eigvalsh(0.5 * (Cff + Cff.T)).min() > 0


def test_lateral_stiffness_at_the_half_bar_pose_is_about_4_newton_per_metre(model):
    # docs/model.md: at p = (0.5, 0, 0) the stiffness inverse has eigenvalues of about 4 N/m laterally
    C = model.forward([0.5, 0, 0], compliance=True).compliance
    k = np.sort(np.linalg.eigvalsh(np.linalg.inv(0.5 * (C[:3, :3] + C[:3, :3].T))))
    assert 3.0 < k[0] < 5.0 and 3.0 < k[1] < 5.0 and k[2] > 50


def test_straight_rod_compliance_is_the_cantilever_closed_form():
    # no gravity, no pressure: C_xx = L^3/(3EI) + L/(GA) (Timoshenko), C_zz = L/(EA)
    E = 250e3
    m = make_model(steps=100, robot__gravity_m_s2=[0.0, 0.0, 0.0], modulus__law="constant",
                   modulus__constant_kpa=E / 1e3)
    C = m.forward([0, 0, 0], compliance=True).compliance
    L, A, I = m.length_m, m.area_m2, m.Iyy
    G = E / 3
    assert C[0, 0] == pytest.approx(L**3 / (3 * E * I) + L / (G * A), rel=1e-8)
    assert C[2, 2] == pytest.approx(L / (E * A), rel=1e-8)
    assert C[0, 4] == pytest.approx(L**2 / (2 * E * I), rel=1e-8)
    assert C[4, 4] == pytest.approx(L / (E * I), rel=1e-8)
    # with nothing but the constitutive law, the seed's integral approximation is exact too
    Ci = m.integral_compliance(m.forward([0, 0, 0], centreline=True))
    assert np.allclose(Ci, C, rtol=1e-6, atol=1e-12 * np.abs(C).max())


def test_integral_approximation_misses_geometric_stiffness_under_gravity(model):
    # the hanging rod is stiffened by its own weight: the approximation is too compliant there
    r = model.forward([0.5, 0, 0], compliance=True, centreline=True)
    Ci = model.integral_compliance(r)
    assert np.allclose(Ci, Ci.T, atol=1e-12)
    assert not np.allclose(Ci[:3, :3], r.compliance[:3, :3], rtol=0.01)


def test_body_frame_compliance_is_the_rotated_base_frame_compliance(model):
    r = model.forward([0.8, 0.3, 0], compliance=True)
    Cb = model.body_compliance(r.compliance, r.rotation)
    # invariants survive a change of frame; a force along the tip tangent stretches the rod
    assert np.allclose(np.linalg.eigvalsh(Cb[:3, :3] + Cb[:3, :3].T),
                       np.linalg.eigvalsh(r.compliance[:3, :3] + r.compliance[:3, :3].T), rtol=1e-9)
    t = r.rotation[:, 2]
    assert Cb[2, 2] == pytest.approx(t @ r.compliance[:3, :3] @ t, rel=1e-9)


def test_ellipsoid_axes_are_the_compliance_eigenvectors(model):
    C = model.forward([0.5, 0, 0], compliance=True).compliance
    lengths, dirs = model.ellipsoid(C)
    assert lengths[0] >= lengths[1] >= lengths[2] > 0
    for L_, d in zip(lengths, dirs.T):
        assert np.allclose(0.5 * (C[:3, :3] + C[:3, :3].T) @ d, L_**2 * d, rtol=1e-9, atol=1e-12)
