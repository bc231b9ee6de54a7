"""The α(σ) filter: each profile against its closed form, α² built from λ_max² (not λ_max), the gain band."""

from __future__ import annotations

import numpy as np
import pytest

import qpreach as qr
from qpreach.filter import PROFILES

#: each profile's α²/λ² at x = σ/ε, written out independently of qpreach.filter
CLOSED_FORMS = {
    "quadratic": lambda x: 1 - x**2,
    "linear": lambda x: (1 - x) ** 2,
    "smooth": lambda x: 1 - 3 * x**2 + 2 * x**3,
    "quartic": lambda x: (1 - x) ** 4,
}


def test_every_profile_is_tested():
    assert set(PROFILES) == set(CLOSED_FORMS)


@pytest.mark.parametrize("profile", sorted(CLOSED_FORMS))
def test_alpha_squared_is_lambda_squared_times_the_profile(profile):
    # λ_max = 16 ≠ 1: a filter that computed α² = λ_max · p(x) (or α = λ_max² ...) gives other numbers
    eps, lam = 0.4, 16.0
    flt = qr.SigmaFilter(eps, lam, profile)
    sigma = np.array([0.0, 0.1, 0.2, 0.3, 0.39, 0.4, 0.5])
    x = np.minimum(sigma / eps, 1.0)
    expected = lam**2 * CLOSED_FORMS[profile](x)
    np.testing.assert_allclose(flt.alpha_squared(sigma), expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(flt.alpha(sigma), lam * np.sqrt(CLOSED_FORMS[profile](x)), rtol=1e-12)
    assert flt.alpha_squared(np.array([0.0]))[0] == pytest.approx(256.0)  # λ_max² at σ = 0


def test_quartic_gain_band():
    """The closed-loop gain σ²/(σ² + α²) of the quartic profile is ½ where λ²(1 − x)⁴ = ε²x² (solved here
    with numpy's polynomial roots), and its slope at ε is zero (C³ contact) where the quadratic's is not."""
    eps, lam = 0.44, 85.0
    flt = qr.SigmaFilter(eps, lam, "quartic")
    # λ²(1 − x)⁴ − ε²x² = 0: the root in (0, 1)
    poly = lam**2 * np.polynomial.Polynomial([1, -1]) ** 4 - eps**2 * np.polynomial.Polynomial([0, 0, 1])
    x_half = min(r.real for r in poly.roots() if abs(r.imag) < 1e-12 and 0 < r.real < 1)
    sigma = x_half * eps
    assert sigma**2 / (sigma**2 + flt.alpha_squared(np.array([sigma]))[0]) == pytest.approx(0.5, rel=1e-9)
    h = 1e-4 * eps
    for profile, flat in (("quartic", True), ("quadratic", False)):
        f = qr.SigmaFilter(eps, lam, profile)
        slope = (f.alpha_squared(np.array([eps]))[0] - f.alpha_squared(np.array([eps - h]))[0]) / h
        assert (abs(slope) < 1e-6) == flat, profile
