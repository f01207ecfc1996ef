"""The fast paths of the solver core give the answers of the plain ones (correctness only, no timings).

integrate0 and integrate_tan are rewrites of `integrate` for speed; the warm forward path skips
tangent integrations; the batch reorders its rows. Each is checked against an independent route:
the general integrator, finite differences, cold solves row by row.
"""
import numpy as np
import pytest

from softcli.core import kernels as K
from softcli.model import RobotModel


@pytest.fixture(scope="module")
def model():
    return RobotModel.from_file(None)


def _loads(model, P_bar, F_extra, Fn):
    P = model.pressures_pa(P_bar)
    F = model._F0 + np.asarray(F_extra, float)
    n0, lP, dEdP = np.empty(3), np.empty(3), np.empty(model.n_groups)
    E, fz = K._loads(P, F, Fn, model.geo, model.gfz, model.gl, model.elaw, dEdP, lP, n0)
    return E, fz, lP, n0


@pytest.mark.parametrize("with_nodes", [False, True])
def test_integrate0_is_the_general_rk4_map(model, with_nodes):
    rng = np.random.default_rng(3)
    Fn = rng.normal(size=(model.steps + 1, 3)) * 0.02 if with_nodes else np.zeros((0, 3))
    E, fz, lP, n0 = _loads(model, [0.7, 0.2, 0.4], [0.01, -0.02, 0.03], Fn)
    m0 = np.array([2e-3, -1e-3, 4e-4])
    y1, y2 = np.empty(15), np.empty(15)
    z = np.zeros((0, 15))
    K.integrate(m0, n0, E, fz, lP, model.geo, model.steps, z, np.zeros((0, 3)), np.zeros(0), np.zeros(0),
                np.zeros((0, 3)), y1, z, Fn)
    K.integrate0(m0, n0, E, fz, lP, model.geo, model.steps, y2, Fn)
    assert np.allclose(y1, y2, rtol=0, atol=1e-14)


def test_integrate_tan_tangents_are_derivatives_of_the_map(model):
    """Tangents along m0, n0, E and the fluid loads against central differences of integrate0."""
    Fn = np.zeros((0, 3))
    E, fz, lP, n0 = _loads(model, [0.9, 0.1, 0.3], [0.0, 0.0, 0.0], Fn)
    m0 = np.array([1e-3, 2e-3, -3e-4])
    rng = np.random.default_rng(5)
    nd = 4
    dm = rng.normal(size=(nd, 3)) * 1e-3
    dn = rng.normal(size=(nd, 3)) * 1e-2
    dE = rng.normal(size=nd) * 1e3
    dfz = rng.normal(size=nd) * 1e-2
    dlP = rng.normal(size=(nd, 3)) * 1e-4
    T = np.zeros((nd, 15))
    T[:, 12:15] = dm
    yL = np.empty(15)
    K.integrate_tan(m0, n0, E, fz, lP, model.geo, model.steps, T, dn, dE, dfz, dlP, yL, Fn)
    for d in range(nd):
        h = 1e-6
        yp, ym = np.empty(15), np.empty(15)
        K.integrate0(m0 + h * dm[d], n0 + h * dn[d], E + h * dE[d], fz + h * dfz[d], lP + h * dlP[d],
                     model.geo, model.steps, yp, Fn)
        K.integrate0(m0 - h * dm[d], n0 - h * dn[d], E - h * dE[d], fz - h * dfz[d], lP - h * dlP[d],
                     model.geo, model.steps, ym, Fn)
        fd = (yp - ym) / (2 * h)
        assert np.allclose(T[d], fd, rtol=1e-5, atol=1e-7 * np.abs(fd).max()), d


def test_the_same_point_again_runs_no_tangent_integration(model):
    model.reset()
    a = model.forward([0.6, 0.2, 0.1])
    b = model.forward([0.6, 0.2, 0.1])
    assert b.integrations == 1 and b.iterations == 0 and b.converged
    assert np.allclose(a.tip, b.tip, atol=1e-12)
    assert b.residual < model.tol


def test_warm_trajectory_matches_cold_solves(model):
    """Predicted warm starts (secant sensitivity, stored Jacobian) end at the cold answers."""
    model.reset()
    s = np.linspace(0, 2 * np.pi, 60)
    path = np.c_[0.4 + 0.3 * np.sin(s), 0.3 + 0.2 * np.cos(s), 0.1 + 0.1 * np.sin(2 * s)]
    cold = RobotModel.from_file(None)
    for p in path:
        w = model.forward(p)
        c = cold.forward(p, warm=False)
        assert w.converged and w.residual < model.tol
        assert np.allclose(w.tip, c.tip, atol=1e-9)
        assert np.allclose(w.base_moment, c.base_moment, rtol=1e-6, atol=1e-12)


def test_warm_forward_refuses_nan_and_recovers_from_a_jump(model):
    model.reset()
    model.forward([0.1, 0.1, 0.1])
    far = model.forward([1.4, 0.0, 1.3])  # a jump: the prediction is not used, the answer is the cold one
    assert far.converged
    c = RobotModel.from_file(None).forward([1.4, 0.0, 1.3], warm=False)
    assert np.allclose(far.tip, c.tip, atol=1e-9)
    from softcli.errors import InputError

    with pytest.raises(InputError):
        model.forward([np.nan, 0.1, 0.1])


def test_compliance_on_the_warm_path_is_the_cold_one(model):
    model.reset()
    model.forward([0.3, 0.5, 0.2])
    w = model.forward([0.31, 0.5, 0.2], compliance=True)
    c = RobotModel.from_file(None).forward([0.31, 0.5, 0.2], warm=False, compliance=True)
    assert np.allclose(w.compliance, c.compliance, rtol=1e-6, atol=1e-9 * np.abs(c.compliance).max())


def test_batch_in_any_order_puts_each_answer_in_its_row(model):
    rng = np.random.default_rng(11)
    Pb = rng.uniform(0, 1.5, size=(300, 3))
    res = model.forward_batch(Pb)
    assert res.converged.all()
    one = RobotModel.from_file(None)
    for i in rng.choice(len(Pb), 25, replace=False):
        r = one.forward(Pb[i], warm=False)
        assert np.allclose(res.tips[i], r.tip, atol=1e-9), i
        assert np.allclose(res.rotations[i], r.rotation, atol=1e-9), i
    order = model._neighbour_order(Pb)
    assert sorted(order.tolist()) == list(range(len(Pb)))


def test_forward_after_inverse_confirms_its_equilibrium_cheaply(model):
    model.reset()
    ik = model.inverse([0.02, 0.01, 0.12], warm=False)
    assert ik.converged
    fr = model.forward(ik.pressures_bar)
    assert fr.converged and fr.residual < model.tol
    assert fr.integrations == 1  # no tangents: IK's equilibrium and Jacobian are the warm state
    assert np.allclose(fr.tip, ik.tip, atol=1e-8)


_BLAS_CHECK = r"""
import sys
import numpy as np
import softcli.core  # loads scipy's cython_blas alone (start-up: numba's BLAS check)
assert "scipy.linalg.cython_blas" in sys.modules, "not preloaded"
assert "scipy.linalg" not in sys.modules, "scipy.linalg's __init__ ran anyway"
from numba import njit

@njit(cache=False)
def dot(a, b):  # BLAS through numba: needs the real module's function pointers
    return np.dot(a, b)

rng = np.random.default_rng(0)
a, b = rng.normal(size=(5, 4)), rng.normal(size=(4, 3))
assert np.allclose(dot(a, b), a @ b, rtol=1e-12, atol=1e-12)
import scipy.linalg  # the whole package later, as any user code would
assert scipy.linalg.cython_blas is sys.modules["scipy.linalg.cython_blas"]
from scipy.linalg import cython_blas
assert cython_blas is scipy.linalg.cython_blas and "dgemm" in cython_blas.__pyx_capi__
A = rng.normal(size=(4, 4)) + 4 * np.eye(4)
x = scipy.linalg.solve(A, np.ones(4))
assert np.allclose(A @ x, np.ones(4))
print("ok")
"""


def test_preloaded_blas_module_is_the_real_one():
    """The start-up shortcut (softcli.core: cython_blas without scipy.linalg's __init__) leaves
    numba's BLAS calls and a later `import scipy.linalg` working, with the same module object."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _BLAS_CHECK], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]
    # scipy.linalg imported first: nothing is preloaded, the submodule is scipy's own
    first = ("import scipy.linalg, sys; import softcli.core; import scipy.linalg.cython_blas as c; "
             "assert scipy.linalg.cython_blas is c is sys.modules['scipy.linalg.cython_blas']; print('ok')")
    out = subprocess.run([sys.executable, "-c", first], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]
