import math

import numpy as np

from tracker.peak import (first_argmax_colmajor, psrm, round_half_away, shifted_response, signed_frequencies,
                          subcell_peak)


def _gaussian_response(n, dy, dx, sigma=1.5):
    f = signed_frequencies(n)
    yy = f[:, None] - dy
    xx = f[None, :] - dx
    # periodic Gaussian bump centred at (dy, dx) in the unshifted convention
    yy = (yy + n / 2) % n - n / 2
    xx = (xx + n / 2) % n - n / 2
    return np.exp(-0.5 * (yy**2 + xx**2) / sigma**2)


def test_signed_frequencies_even_and_odd():
    np.testing.assert_array_equal(signed_frequencies(5), [0, 1, 2, -2, -1])
    np.testing.assert_array_equal(signed_frequencies(6), [0, 1, 2, 3, -2, -1])


def test_newton_recovers_subcell_shift():
    n = 40
    resp = _gaussian_response(n, 3.3, -5.6)
    f = signed_frequencies(n)
    dy, dx = subcell_peak(resp, f, f, 5)
    assert abs(dy - 3.3) < 0.05 and abs(dx + 5.6) < 0.05


def test_zero_newton_iterations_keep_integer_peak():
    n = 40
    resp = _gaussian_response(n, 3.3, -5.6)
    f = signed_frequencies(n)
    assert subcell_peak(resp, f, f, 0) == (3.0, -6.0)


def test_first_argmax_is_column_major():
    a = np.zeros((4, 4))
    a[3, 0] = a[0, 2] = 1.0
    assert first_argmax_colmajor(a) == (3, 0)


def test_round_half_away_differs_from_numpy():
    assert round_half_away(2.5) == 3 and round_half_away(-2.5) == -3 and np.round(2.5) == 2


def test_shifted_response_doubles_peak_offset():
    n = 10
    resp = np.zeros((n, n))
    resp[2, 7] = 1.0  # unshifted displacement (2, -3)
    m = shifted_response(resp)
    peak = np.fft.fftshift(resp)
    r, c = np.unravel_index(np.argmax(peak), peak.shape)
    centre = n // 2
    # 1-based peak p moves to 2p - centre: 0-based 2r + 1 - centre
    assert np.unravel_index(np.argmax(m), m.shape) == ((2 * r + 1 - centre) % n, (2 * c + 1 - centre) % n)


def test_psrm_by_hand():
    m = np.full((10, 10), 0.1)
    m[1, 1] = 0.2  # side-lobe cell
    m[5, 5] = 1.0
    half = math.ceil(10 * 0.225 / 2)  # 2
    side = m.copy()
    side[5 - half:5 + half + 1, 5 - half:5 + half + 1] = 0
    vals = side[side != 0]
    expect = (1.0 - vals.mean()) / vals.std() + 100 * 1.0
    assert math.isclose(psrm(m), expect, rel_tol=1e-12)


def test_psrm_flat_side_lobe_is_nan():
    m = np.full((10, 10), 0.1)
    m[5, 5] = 1.0
    assert math.isnan(psrm(m))
