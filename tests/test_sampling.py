"""Issue 7: the gain a sample period can carry, predicted and confirmed by simulation.

The prediction (largest Lyapunov exponent of the sampled closed-loop map along
the run and the clip activity, bisection over the freeze time t_s) must be confirmed by simulation of the
same sampled loop: at the predicted limit the voltages are smooth, at 1.2x
the predicted held psi they chatter sample to sample or pin at the clip, even
while the angles still track. Judged by the voltages, not only the angles.
"""

from __future__ import annotations

import numpy as np
import pytest
import sampling_oracle as sampling
from heli_ptc.models import scenario
from heli_ptc.tools import reference

pytestmark = pytest.mark.slow  # a long file: started first (tests/conftest.py)


@pytest.fixture(scope="module")
def vec(root):
    return scenario.load_vectors(root / "scenarios" / "paper.json")


@pytest.fixture(scope="module")
def limit(vec):
    """``limit(rate_hz, sensing)``: the oracle's bisection at tol 0.05 s, each (rate, sensing) once per module."""
    done = {}

    def get(rate_hz: float, sensing: str = "ideal") -> sampling.Limit:
        if (rate_hz, sensing) not in done:
            done[rate_hz, sensing] = sampling.ts_limit(vec, 1.0 / rate_hz, sensing=sensing, tol=0.05)
        return done[rate_hz, sensing]

    return get


@pytest.mark.parametrize("rate_hz,sensing", [(500.0, "ideal"), (1000.0, "ideal"), (1000.0, "filter")])
def test_predicted_limit_is_confirmed_by_simulation(vec, limit, rate_hz, sensing):
    T = 1.0 / rate_hz
    lim = limit(rate_hz, sensing)
    assert 0.0 < lim.ts_max < lim.ts_unstable < vec.pc[sampling.PC_TP]
    t_end = max(vec.t_end, reference.ts_for_psi(vec, 1.2 * lim.psi_max) + 5.0)

    below = sampling.with_ts(vec, lim.ts_max)
    run_b = sampling.simulate(below, T, t_end=t_end, sensing=sensing)
    ch_b = sampling.chatter(below, run_b)
    assert sampling.carried(below, run_b)
    assert run_b.lyapunov < 0.0
    assert not ch_b.chattering, ch_b

    above = sampling.with_ts(vec, reference.ts_for_psi(vec, 1.2 * lim.psi_max))
    run_a = sampling.simulate(above, T, t_end=t_end, sensing=sensing)
    ch_a = sampling.chatter(above, run_a)
    assert not sampling.carried(above, run_a)
    # the failure is visible in the voltages: chatter, pinned at the clip, or divergence
    assert ch_a.chattering or run_a.diverged, ch_a


def test_faster_sampling_carries_more_gain(limit):
    l_slow = limit(500.0)
    l_fast = limit(2000.0)
    assert l_fast.psi_max > 1.5 * l_slow.psi_max


def test_the_paper_freeze_time_is_beyond_what_1khz_carries(vec, limit):
    """README, Findings: at 1 kHz the voltages chatter well before t_s = 9.9 s."""
    lim = limit(1000.0)
    assert reference.psi_held(vec, 9.9) > lim.psi_max
    run = sampling.simulate(sampling.with_ts(vec, 9.9), 1e-3, t_end=15.0)
    ch = sampling.chatter(sampling.with_ts(vec, 9.9), run)
    assert ch.chattering
    # ... while the pitch angle still tracks to within a degree
    x = run.x
    k = run.t > 10.5
    from heli_ptc.codegen.exports import build, by_name
    ref = build(by_name("heli_reference"), {"cse": True}).map(int(k.sum()))(run.t[k].reshape(1, -1), vec.refp)
    err = np.degrees(np.abs(x[k, 0] - np.array(ref)[0]))
    assert err.max() < 1.0


def test_filter_coefficients_are_an_unbiased_differentiator():
    """The Tustin coefficients give zero DC gain and unit ramp gain.

    (That the C filter uses the same coefficients is checked on the rig's logged
    rates in tests/test_rig.py::test_encoder_and_velocity_filter_in_the_log.)
    """
    T = 1e-3
    b0, b2, a1, a2 = sampling.velfilt_coefficients(2 * np.pi * 20, 0.85, T)
    # H(z) = b0 (1 - z^-2) / (1 + a1 z^-1 + a2 z^-2): H(1) = 0 since b2 = -b0 and 1 + a1 + a2 != 0 (stable)
    assert b2 == -b0 and abs(1 + a1 + a2) > 1e-6
    # response to the ramp x_k = k T converges to slope 1
    s1 = s2 = 0.0
    y = 0.0
    for k in range(5000):
        x = k * T
        y = b0 * x + s1
        s1, s2 = -a1 * y + s2, b2 * x - a2 * y
    assert abs(y - 1.0) < 1e-9


def test_psi_inverse(vec):
    for psi in (1.0, 2.0, 16.3, 100.0):
        ts = reference.ts_for_psi(vec, psi)
        assert abs(reference.psi_held(vec, ts) - psi) < 1e-9 * psi
