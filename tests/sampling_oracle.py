"""Test oracle of the C limit tool (harness/src/limit.c): the same algorithm in Python/CasADi.

What a sample period can carry: the sampled closed loop and its stability limit.

The chapter's law is continuous-time. On the rig it runs at a sample period T
with a zero-order hold on the motor voltages, the estimates integrated by
forward Euler over each period (as ``heli_law_integrate`` does in C), and the
plant evolving continuously in between. This module builds that discrete map

    X_{k+1} = F(t_k, X_k),   X = [z (4), estimates (7)]

symbolically (CasADi SX, from the same ``models/`` as the generated C), and
computes along a scenario's trajectory the spectral radius of the Jacobian
dz_{k+1}/dz_k of its plant part, the estimates held at their current values.
After the freeze time t_s the gain psi is constant, so the loop is a
fixed-gain sampled system whose local stability requires that radius below 1.
The estimates are excluded from the eigenvalue test on purpose: without
persistent excitation their directions are marginal (eigenvalues 1 + O(1e-10)
of the full Jacobian, pure integrators once the errors are small), which says
nothing about the divergence of the fast loop; their effect enters through
the trajectory, where rho_hat multiplies the loop gain.

The *latest freeze time* t_s (equivalently the *largest held psi*) for which
the radius stays below 1 along the whole run is the limit a sample period
can carry; it is found by bisection over t_s, each candidate simulated in full
because the estimates (rho_hat in particular, which multiplies the loop gain)
grow differently along different runs.

Two sensing models: ``ideal`` (exact angles and rates at the sample
instants: the limit of the sample period alone) and ``filter`` (exact angles,
rates from the rig's Tustin velocity filter, the same coefficients as
``harness/src/rig/sensing.c``: the limit of the deployed loop; encoder
quantisation is not part of the smooth map). Measured on the paper scenario
(the C limit tool: ``heli_sim scenarios/paper.json --limit``): ideal sensing carries
t_s = 9.40 s (held psi 16.5) at 1 kHz, 9.70 s (33) at 2 kHz, 9.88 s (84) at
5 kHz; with Quanser's 20 Hz velocity filter only t_s = 2.56 s (psi 1.34) at
1 kHz and no more than psi 1.5 at any rate -- the filter, not the sample
rate, is what binds on the rig.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np
from heli_ptc.codegen.exports import build, by_name
from heli_ptc.models import sampled, signals
from heli_ptc.models.scenario import Vectors
from heli_ptc.tools import reference

PC_TS = signals.PC.index("ts")
PC_TP = signals.PC.index("tp")


N_FILT = signals.S.size - signals.X.size  # filter states of S (models/sampled.py)
SENSING = {"ideal": 0.0, "filter": 1.0, "kalman": 2.0}


def velfilt_coefficients(wc: float, zeta: float, T: float) -> np.ndarray:
    """Tustin coefficients of the rig's velocity filter (see :func:`models.sampled.velfilt_coefficients`).

    Parameters
    ----------
    wc, zeta, T : float
        Cut-off (rad/s), damping, sample period (s).

    Returns
    -------
    ndarray, shape (4,)
        ``[b0, b2, a1, a2]``.
    """
    return np.array(sampled.velfilt_coefficients(wc, zeta, T), dtype=float)


@dataclass
class SampledRun:
    """A sampled closed-loop run and its stability record.

    Attributes
    ----------
    t : ndarray, shape (N+1,)
        Sample instants (s).
    x : ndarray, shape (N+1, 11)
        Closed-loop state at the sample instants.
    radius_t : ndarray, shape (M,)
        Instants at which the Jacobian was evaluated (from t_s on).
    radius : ndarray, shape (M,)
        Spectral radius of dz_{k+1}/dz_k there (estimates held).
    diverged : bool
        The state became non-finite or left a physically meaningful range.
    lyapunov : float
        Largest Lyapunov exponent (1/s) of the fast part of the sampled loop
        along the run from t_s on (inf if diverged); stable when negative.
    v_cmd : ndarray, shape (N, 2)
        Voltages commanded at each sample (before the clip), from the
        measured state the law saw.
    """

    t: np.ndarray
    x: np.ndarray
    radius_t: np.ndarray
    radius: np.ndarray
    diverged: bool
    lyapunov: float
    v_cmd: np.ndarray

    @property
    def max_radius(self) -> float:
        """Largest spectral radius after t_s (inf if the run diverged)."""
        if self.diverged or self.radius.size == 0:
            return math.inf
        return float(np.max(self.radius))


_CACHE: dict[str, ca.Function] = {}


def _functions(kalman: bool = False) -> tuple[ca.Function, ca.Function]:
    """The exported heli_sampled_step and heli_sampled_jac, or their Kalman versions (as generated to C)."""
    if not _CACHE:
        from heli_ptc.codegen.generate import load_options

        opts = load_options()["casadi_options"]
        for key, name in (("f", "heli_sampled_step"), ("j", "heli_sampled_jac"), ("kf", "heli_sampled_kf_step"),
                          ("kj", "heli_sampled_kf_jac"), ("setup", "heli_kf_setup"), ("ric", "heli_kf_riccati")):
            _CACHE[key] = build(by_name(name), opts)
    return (_CACHE["kf"], _CACHE["kj"]) if kalman else (_CACHE["f"], _CACHE["j"])


def _delayed_functions(kalman: bool) -> tuple[ca.Function, ca.Function]:
    """The exported maps with a one-sample delay (heli_sampled_delay_* or heli_sampled_kf_delay_*)."""
    key = "kd" if kalman else "fd"
    if key not in _CACHE:
        from heli_ptc.codegen.generate import load_options

        opts = load_options()["casadi_options"]
        stem = "heli_sampled_kf_delay" if kalman else "heli_sampled_delay"
        _CACHE[key] = build(by_name(stem + "_step"), opts)
        _CACHE[key + "j"] = build(by_name(stem + "_jac"), opts)
    return _CACHE[key], _CACHE[key + "j"]


def kalman_gain(vec: Vectors, T: float) -> np.ndarray:
    """The estimator's gain at T as heli_rig computes it (models/estimator.py steady_gain on the generated steps).

    Parameters
    ----------
    vec : Vectors
        Scenario vectors (the model pp, ``estimator.*``, the encoder counts).
    T : float
        Sample period (s).

    Returns
    -------
    ndarray, shape (12,)
        L (layout KL).
    """
    from heli_ptc.models import estimator

    _functions()
    v = vec.values
    ad, qd, r = (np.array(o).ravel() for o in _CACHE["setup"](
        vec.pp, T, v["estimator.q_acc"], v["estimator.q_dist"], v["rig.enc_counts_p"], v["rig.enc_counts_y"]))
    return estimator.steady_gain(lambda *a: _CACHE["ric"](*a), ad, qd, r)[0]


def _map(vec: Vectors, T: float, sensing: str, delay: int = 0) -> tuple[ca.Function, ca.Function, list, np.ndarray,
                                                                     int]:
    """The map of a sensing: step, Jacobian, its parameter ports after (t, T, state), S(0), fast size.

    delay 1: the delayed map of the same sensing (models/sampled.py step_delayed, step_kalman_delayed), its
    state the undelayed one followed by the held volts, 0 V at k = 0 (as harness/src/limit.c).
    """
    if delay:
        f, jac, tail, s0, _ = _map(vec, T, sensing)
        f, jac = _delayed_functions(sensing == "kalman")
        nf = len(sampled.FAST_KALMAN_DELAYED if sensing == "kalman" else sampled.FAST_DELAYED)
        return f, jac, tail, np.concatenate([s0, np.zeros(signals.V.size)]), nf
    x0 = vec.x0.copy()
    if sensing == "kalman":
        f, jac = _functions(kalman=True)
        # the prior at rest at the initial angles (heli_kf_start)
        prior = np.zeros(signals.XH.size)
        for n in ("theta", "psi"):
            prior[signals.XH.index(n)] = x0[signals.X.index(n)]
        tail = [vec.refp, vec.pc, vec.pp, vec.pp_true, kalman_gain(vec, T), float(vec.values["estimator.substeps"])]
        return f, jac, tail, np.concatenate([x0, prior]), len(sampled.FAST_KALMAN)
    f, jac = _functions()
    fc = velfilt_coefficients(vec.values["rig.vel_filter_wc"], vec.values["rig.vel_filter_zeta"], T)
    # at rest at the initial angles: s1 = s2 = b2 * angle (heli_velfilt_reset)
    filt = {n: 0.0 for n in signals.S.names[signals.X.size:]}
    for ang, _rate, s1, s2 in sampled.FILTERED:
        filt[s1] = filt[s2] = fc[signals.FC.index("b2")] * x0[signals.X.index(ang)]
    s0 = np.concatenate([x0, [filt[n] for n in signals.S.names[signals.X.size:]]])
    return f, jac, [vec.refp, vec.pc, vec.pp, vec.pp_true, fc, SENSING[sensing]], s0, len(sampled.FAST)


def simulate(vec: Vectors, T: float, t_end: float | None = None,
             jac_every: int = 20, sensing: str = "ideal", delay: int = 0) -> SampledRun:
    """Simulate the sampled loop and record the Jacobian's spectral radius after t_s.

    Parameters
    ----------
    vec : Vectors
        Scenario vectors (t_s, gains, parameters, X(0)).
    T : float
        Sample period (s).
    t_end : float, optional
        End time (default: the scenario's).
    jac_every : int
        Evaluate the Jacobian every this many samples from t_s on.
    sensing : {"ideal", "filter", "kalman"}
        See :mod:`heli_ptc.models.sampled`. The filter coefficients come from the
        scenario's ``rig.vel_filter_wc/zeta``; the filter starts at rest at
        the initial angles (``heli_velfilt_reset``). kalman: the estimator's
        map (``heli_sampled_kf_step``), its gain by :func:`kalman_gain`, its prior
        at rest at the initial angles.
    delay : {0, 1}
        1: a one-sample computation delay (``rig.delay_samples``): the delayed map of the sensing.

    Returns
    -------
    SampledRun
        The run; ``x`` has 11 columns (filter states dropped).
    """
    if sensing not in SENSING:
        raise ValueError(f"sensing: expected ideal, filter or kalman, got {sensing!r}")
    if delay not in (0, 1):
        raise ValueError(f"delay: expected 0 or 1, got {delay!r}")
    f, jac, tail, x0, nf = _map(vec, T, sensing, delay)
    t_end = vec.t_end if t_end is None else t_end
    n = int(round(t_end / T))
    tk = np.arange(n + 1) * T
    chunk = 500
    acc = {}
    xs = np.empty((n + 1, x0.size))
    vc = np.zeros((n, 2))
    xs[0] = x0
    xcur = x0.copy()
    k = 0
    diverged = False
    while k < n:
        m = min(chunk, n - k)
        if m not in acc:
            xsym = ca.MX.sym("x", x0.size)
            tsym = ca.MX.sym("t")
            step = ca.Function("s", [xsym, tsym], list(f(tsym, T, xsym, *tail)))
            acc[m] = step.mapaccum("acc", m, [0], [0])
        res = acc[m](xcur, tk[k:k + m].reshape(1, -1))
        out = np.array(res[0])
        xs[k + 1:k + m + 1] = out.T
        vc[k:k + m] = np.array(res[1]).T
        xcur = out[:, -1]
        k += m
        # SAFETY of the analysis: stop a run that has clearly left the physical range.
        if not np.all(np.isfinite(xcur)) or abs(xcur[0]) > math.pi or abs(xcur[1]) > 1e3:
            xs = xs[:k + 1]
            tk = tk[:k + 1]
            vc = vc[:k]
            diverged = True
            break
    ts = vec.pc[PC_TS]
    k0 = int(math.ceil(ts / T))
    radius = np.empty(0)
    lyap = math.inf
    idx = np.arange(k0, len(tk) - 1, jac_every)
    if not diverged and len(tk) - 1 > k0:
        # Tangent dynamics along the run from t_s on: delta_{k+1} = J_k delta_k,
        # renormalised every step; the mean log growth is the largest Lyapunov
        # exponent of the sampled loop (per second), the right test for a
        # time-varying loop (a frozen-time radius above 1 at some instants is
        # neither necessary nor sufficient).
        d = np.ones(nf)  # the unit vector with equal entries, as harness/src/limit.c
        d /= np.linalg.norm(d)
        logsum = 0.0
        chunk_j = 1000
        jm = jac.map(chunk_j)
        radius_list = []
        for c0 in range(k0, len(tk) - 1, chunk_j):
            ks = np.arange(c0, min(c0 + chunk_j, len(tk) - 1))
            pad = chunk_j - ks.size
            kk = np.concatenate([ks, np.full(pad, ks[-1])])
            Js = np.array(jm(tk[kk].reshape(1, -1), T, xs[kk].T, *tail))
            # column j of the output is the column-major nf x nf Jacobian at sample kk[j]
            Js = Js.T.reshape(chunk_j, nf, nf).transpose(0, 2, 1)[: ks.size]
            if not np.all(np.isfinite(Js)):
                logsum = math.inf
                break
            for j, J in zip(ks, Js, strict=True):
                d = J @ d
                nrm = float(np.linalg.norm(d))
                logsum += math.log(nrm) if nrm > 0 else -745.0
                d /= nrm if nrm > 0 else 1.0
                if (j - k0) % jac_every == 0:
                    radius_list.append(float(np.max(np.abs(np.linalg.eigvals(J)))))
        lyap = logsum / ((len(tk) - 1 - k0) * T)
        radius = np.array(radius_list)
    return SampledRun(tk, xs[:, :signals.X.size], tk[idx][: radius.size], radius, diverged, lyap, vc)


def with_ts(vec: Vectors, ts: float) -> Vectors:
    """A copy of the scenario vectors with another freeze time.

    Parameters
    ----------
    vec : Vectors
        Scenario vectors.
    ts : float
        New t_s (s), 0 <= ts < tp.

    Returns
    -------
    Vectors
        Copy with ``pc[ts]`` replaced.
    """
    pc = vec.pc.copy()
    pc[PC_TS] = ts
    return replace(vec, pc=pc)


def carried(vec: Vectors, run: SampledRun) -> bool:
    """Whether the sample period carries the run's gain.

    Carried means: perturbations of the fast loop decay along the run from
    t_s on (largest Lyapunov exponent < 0) *and* the loop stays out of the
    amplifier clip after t_s (clip active on less than 1 % of the samples
    from t_s + 0.5 s on). The second condition catches the loops that the
    linearisation calls stable only because the voltages are pinned at the
    clip (a saturated limit cycle kills the loop gain).

    Parameters
    ----------
    vec : Vectors
        Scenario vectors of the run.
    run : SampledRun
        The run.

    Returns
    -------
    bool
        True if carried.
    """
    return (not run.diverged) and run.lyapunov < 0.0 and chatter(vec, run).clip_fraction < 0.01


@dataclass
class Limit:
    """The latest freeze time (largest held psi) a sample period carries.

    Attributes
    ----------
    T : float
        Sample period (s).
    ts_max : float
        Latest stable t_s found (s); 0 when even t_s = 0 is unstable.
    psi_max : float
        psi(ts_max).
    lyapunov_at : float
        Largest Lyapunov exponent at ts_max (1/s, < 0).
    ts_unstable : float
        Smallest t_s found unstable (bisection bracket, s).
    """

    T: float
    ts_max: float
    psi_max: float
    lyapunov_at: float
    ts_unstable: float


def ts_limit(vec: Vectors, T: float, tol: float = 0.01,
             t_after: float = 5.0, sensing: str = "ideal") -> Limit:
    """Bisection for the latest t_s whose sampled loop stays stable.

    Parameters
    ----------
    vec : Vectors
        Scenario vectors.
    T : float
        Sample period (s).
    tol : float
        Bracket width on t_s (s).
    t_after : float
        How long after t_s each candidate is simulated (s) (at least to the
        scenario's end time when that is later).
    sensing : {"ideal", "filter", "kalman"}
        See :mod:`heli_ptc.models.sampled`.

    Returns
    -------
    Limit
        The limit and its bracket.
    """
    tp = vec.pc[PC_TP]

    def stable(ts: float) -> tuple[bool, float]:
        vv = with_ts(vec, ts)
        run = simulate(vv, T, t_end=max(vec.t_end, ts + t_after), sensing=sensing)
        return carried(vv, run), run.lyapunov

    lo, hi = 0.0, tp * (1 - 1e-6)
    ok_lo, r_lo = stable(lo)
    if not ok_lo:
        return Limit(T, 0.0, reference.psi_held(vec, 0.0), r_lo, 0.0)
    ok_hi, r_hi = stable(hi)
    if ok_hi:
        return Limit(T, hi, reference.psi_held(vec, hi), r_hi, math.inf)
    r_at = r_lo
    # psi(ts) grows like 1/(tp - ts): bisect on log(tp - ts) so that the bracket
    # is tight in psi as well as in time.
    while hi - lo > tol:
        mid = tp - math.sqrt((tp - lo) * (tp - hi))
        ok, r = stable(mid)
        if ok:
            lo, r_at = mid, r
        else:
            hi = mid
    return Limit(T, lo, reference.psi_held(vec, lo), r_at, hi)


@dataclass
class Chatter:
    """How the voltages behave after t_s (judge stability by the voltages too).

    Attributes
    ----------
    flip_fraction : float
        Fraction of samples at which the pitch-voltage increment changes sign
        (0 for a smooth signal, 1 for sample-to-sample chatter).
    median_step : float
        Median |V_p(k+1) - V_p(k)| (V).
    clip_fraction : float
        Fraction of samples with a commanded voltage beyond the amplifier limit.
    """

    flip_fraction: float
    median_step: float
    clip_fraction: float

    @property
    def chattering(self) -> bool:
        """Voltages chatter (sign flips most samples with steps over 1 V) or pin at the clip."""
        return (self.flip_fraction > 0.5 and self.median_step > 1.0) or self.clip_fraction > 0.1


def chatter(vec: Vectors, run: SampledRun, settle: float = 0.5) -> Chatter:
    """Measure voltage chatter from ``settle`` seconds after t_s to the end.

    Parameters
    ----------
    vec : Vectors
        Scenario vectors of the run.
    run : SampledRun
        The run.
    settle : float
        Seconds after t_s before measuring.

    Returns
    -------
    Chatter
        The measures.
    """
    lim = np.array([vec.pp[signals.PP.index("V_max_p")], vec.pp[signals.PP.index("V_max_y")]])
    k = run.t[:-1] > vec.pc[PC_TS] + settle
    v_cmd = run.v_cmd[k[: run.v_cmd.shape[0]]]
    v = np.clip(v_cmd, -lim, lim)
    d = np.diff(v[:, 0])
    flips = float(np.mean(d[1:] * d[:-1] < 0)) if d.size > 2 else 0.0
    clip = float(np.mean(np.any(np.abs(v_cmd) > lim, axis=1))) if v_cmd.size else 0.0
    return Chatter(flips, float(np.median(np.abs(d))) if d.size else 0.0, clip)


RATES_HZ: tuple[float, ...] = (250.0, 500.0, 1000.0, 2000.0, 5000.0)
