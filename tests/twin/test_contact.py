"""The scalar Hertz-Mindlin law: oracle, limits, symmetry; compiled kernel = plain Python."""
import math

import numpy as np
import pytest

from twin.engine import damping_beta
from twin.kernels.contact import hertz_mindlin, law_row

Y, G = 1.68331e7, 3.37671e6  # bench README Y*, G* of the reference material
R, M = 0.75e-3, 7.0686e-6     # R* = R/2, m* = m/2 of two 3 mm beads


def law(delta, n=(0.0, 0.0, 1.0), vr=(0.0, 0.0, 0.0), wr=(0.0, 0.0, 0.0), *, beta=0.0,
        mu=0.3, shear=None, dt=1e-6, clip=False, fn=hertz_mindlin):
    shear = np.zeros((1, 1, 3)) if shear is None else shear
    kn, kt, gn, gt = law_row(Y, G, beta, mu, 0.0)[:4]
    return fn(delta, *n, *vr, *wr, R, M, kn, kt, gn, gt, mu, clip, dt, shear, 0, 0), shear


def test_readme_constants():
    # beta(0.5) = -0.215454 (README); e = 1 means no damping.
    assert damping_beta(0.5) == pytest.approx(-0.215454, abs=5e-7)
    assert damping_beta(1.0) == 0.0


@pytest.mark.parametrize("delta", [1e-7, 1e-6, 2e-5])
def test_normal_force_is_minus_gradient_of_hertz_energy(delta):
    # U = 8/15 Y* sqrt(R*) d^(5/2); central difference error O(h^2) ~ 1e-8 relative.
    def energy(d):
        return 8.0 / 15.0 * Y * math.sqrt(R) * d ** 2.5
    h = delta * 1e-4
    (f, _), _ = law(delta), None
    assert f[2] == pytest.approx((energy(delta + h) - energy(delta - h)) / (2 * h), rel=1e-7)
    assert f[6] == f[2]  # fn along n = +z


def test_damping_opposes_approach_and_attractive_tail_is_kept():
    beta = damping_beta(0.5)
    (approach, _), _ = law(1e-6, vr=(0, 0, -1.0), beta=beta), None
    (recede, _), _ = law(1e-6, vr=(0, 0, +1.0), beta=beta), None
    (elastic, _), _ = law(1e-6), None
    assert approach[6] > elastic[6] > 0.0 > recede[6]  # not clipped: LIGGGHTS limitForce off
    (clipped, _) = law(1e-6, vr=(0, 0, +1.0), beta=beta, clip=True)
    assert clipped[6] == 0.0


def test_coulomb_limit_and_spring_reset():
    # A fast slide: the spring force exceeds mu |F_n|, so F_t = mu |F_n| and xi = -F_t / k_t.
    (f, shear) = law(1e-6, vr=(1.0, 0.0, 0.0), dt=1e-5, mu=0.3)
    ft = math.hypot(f[0], f[1])
    assert ft == pytest.approx(0.3 * abs(f[6]), rel=1e-12)
    kt = 8.0 * G * math.sqrt(R * 1e-6)
    assert shear[0, 0, 0] == pytest.approx(-f[0] / kt, rel=1e-12)
    assert f[0] < 0.0  # friction opposes the slip


def test_sticking_contact_is_damped_and_spring_projected():
    beta = damping_beta(0.5)
    shear = np.array([[[1e-9, 0.0, 5e-10]]])  # has a normal component: projected away
    (f, shear) = law(1e-5, vr=(1e-4, 0, 0), beta=beta, shear=shear, dt=1e-6)
    assert shear[0, 0, 2] == 0.0
    kt = 8.0 * G * math.sqrt(R * 1e-5)
    gt = -2 * math.sqrt(5 / 6) * beta * math.sqrt(kt * M)
    assert f[0] == pytest.approx(-kt * (1e-9 + 1e-10) - gt * 1e-4, rel=1e-12)


def test_rolling_contributes_to_the_slip_velocity():
    # n = +z from j to i: the contact point of i moves at v_i + n x (R_i w_i) (LIGGGHTS
    # "vtr1 = vt1 - (enz*wr2 - eny*wr3)"; the README's "- n x" is the other cross order).
    # A spin w_r = (0, w, 0) slips like a translation v_x = -w: n x (0, w, 0) = (-w, 0, 0).
    (spin, _) = law(1e-6, wr=(0.0, 1e-3, 0.0))
    (slide, _) = law(1e-6, vr=(-1e-3, 0.0, 0.0))
    np.testing.assert_allclose(spin[:3], slide[:3], rtol=1e-14, atol=0.0)
    # torque direction t = n x F_t
    assert spin[4] == pytest.approx(spin[0], rel=1e-14)  # (n x F)_y = nz Fx


def test_law_is_exactly_antisymmetric():
    # Computing the pair from j's side (n -> -n, v_r -> -v_r, same w_r sum) gives exactly the
    # opposite force: the basis of exact momentum conservation.
    rng = np.random.default_rng(1)
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    vr = rng.normal(size=3) * 0.1
    wr = rng.normal(size=3) * 1e-3
    (fi, si) = law(1e-6, n=tuple(n), vr=tuple(vr), wr=tuple(wr), beta=damping_beta(0.5))
    (fj, sj) = law(1e-6, n=tuple(-n), vr=tuple(-vr), wr=tuple(wr), beta=damping_beta(0.5))
    np.testing.assert_array_equal(np.array(fi[:3]), -np.array(fj[:3]))
    np.testing.assert_array_equal(si, -sj)


def test_compiled_equals_plain_python():
    rng = np.random.default_rng(2)
    for _ in range(20):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        args = dict(n=tuple(n), vr=tuple(rng.normal(size=3)), wr=tuple(rng.normal(size=3) * 1e-3),
                    beta=damping_beta(0.7), shear=rng.normal(size=(1, 1, 3)) * 1e-7)
        delta = float(rng.uniform(1e-8, 1e-5))
        (fa, sa) = law(delta, **{**args, "shear": args["shear"].copy()})
        (fb, sb) = law(delta, **{**args, "shear": args["shear"].copy()},
                       fn=hertz_mindlin.py_func)
        np.testing.assert_allclose(fa, fb, rtol=1e-13, atol=1e-300)
        np.testing.assert_allclose(sa, sb, rtol=1e-13, atol=1e-300)
