"""Table I: for harmonic gaits, time average of every integrand = z* Pi(jw) z / 2."""

import zlib

import numpy as np
import pytest

from swimenv.costs import COST_NAMES, get_cost
from swimenv.model import BodyParams, Chain


def _average(chain, cost, theta_hat, q, omega, K=64):
    t = np.arange(K) * (2 * np.pi / omega) / K  # exact for trigonometric polynomials of degree < K
    ph = np.exp(1j * omega * t)[:, None]
    vt = np.real(ph * theta_hat)
    dvt = np.real(1j * omega * ph * theta_hat)
    u = np.real(ph * q)
    du = np.real(1j * omega * ph * q)
    return float(np.mean(cost.integrand(chain, vt, dvt, u, du)))


@pytest.mark.parametrize("actuated", [None, "odd", "2,5,6"])
@pytest.mark.parametrize("name", COST_NAMES)
def test_time_average_equals_half_quadratic_form(name, actuated):
    rng = np.random.default_rng(zlib.crc32(f"{name}/{actuated}".encode()))
    n = 7
    chain = Chain(BodyParams(n_links=n, actuated=actuated))
    la = chain.B_act.shape[1]
    cost = get_cost(name)
    for _ in range(5):
        omega = float(rng.uniform(0.5, 80.0))
        th = rng.standard_normal(n) + 1j * rng.standard_normal(n)
        q = 1e-3 * (rng.standard_normal(la) + 1j * rng.standard_normal(la))
        z = np.concatenate([th, q])
        Pi = cost.pi(chain, omega)
        assert Pi.shape == (n + la, n + la)
        assert np.allclose(Pi, Pi.conj().T, atol=0)
        half_form = 0.5 * float(np.real(z.conj() @ Pi @ z))
        avg = _average(chain, cost, th, q, omega)
        assert avg == pytest.approx(half_form, rel=1e-10, abs=1e-14 * (abs(half_form) + 1e-12))


def test_pi_batched_over_omega():
    chain = Chain(BodyParams(n_links=5))
    w = np.array([1.0, 2.0, 3.0])
    for name in COST_NAMES:
        P = get_cost(name).pi(chain, w)
        assert P.shape == (3, 9, 9)
        for k in range(3):
            assert np.allclose(P[k], get_cost(name).pi(chain, w[k]))


def test_unknown_cost_lists_valid_names():
    with pytest.raises(ValueError, match="valid costs are: perturbation, joint_deflection"):
        get_cost("speed")
