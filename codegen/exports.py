"""The one list of exported functions: name, inputs, outputs, C file.

Every generated symbol is ``heli_<what>``. Generation runs once over
:data:`EXPORTS`; the loader, the layout header and the tests all read it.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
from heli_ptc.models import closedloop, controller, plant, reference, rosenbrock, sampled, scenario, signals, timing
from heli_ptc.models import estimator as kf
from heli_ptc.models.backend import CasadiBackend as B


@dataclass(frozen=True)
class Port:
    """One input or output of an exported function.

    Parameters
    ----------
    name : str
        Argument name (also the CasADi name).
    size : int
        Number of doubles.
    layout : str
        Name of the :mod:`heli_ptc.models.signals` vector giving the slot layout, or a
        unit for scalars.
    doc : str
        Meaning.
    """

    name: str
    size: int
    layout: str
    doc: str


@dataclass(frozen=True)
class Export:
    """An exported function.

    Parameters
    ----------
    name : str
        C symbol (``heli_...``).
    file : str
        Stem of the generated ``.c``/``.h`` pair it lives in.
    doc : str
        What it computes.
    inputs, outputs : tuple of Port
        Argument layout.
    """

    name: str
    file: str
    doc: str
    inputs: tuple[Port, ...]
    outputs: tuple[Port, ...]


def _vp(name: str, vec: signals.Vector, doc: str) -> Port:
    return Port(name, vec.size, vec.key, doc)


def _sp(name: str, unit: str, doc: str) -> Port:
    return Port(name, 1, unit, doc)


T = _sp("t", "s", "time")
DT = _sp("dt", "s", "step")
Zp = _vp("z", signals.Z, "plant state")
Rp = _vp("r", signals.REF, "reference and its derivatives")
ESTp = _vp("est", signals.EST, "adaptive estimates")
PCp = _vp("pc", signals.PC, "controller parameters")
PPp = _vp("pp", signals.PP, "plant parameters")
# the continuous closed loop: the controller's model and the integrated plant (models/closedloop.py)
PPMp = _vp("pp", signals.PP, "the controller's model of the plant (K^-1, amplifier limits)")
PPTp = _vp("pp_true", signals.PP, "the integrated plant's parameters (= pp unless the scenario says true_plant.*)")
REFPp = _vp("refp", signals.REFP, "reference parameters")
Xp = _vp("x", signals.X, "closed-loop state [z, est]")
Vp = _vp("v", signals.V, "commanded motor voltages (clipped by the amplifier model)")
Sp = _vp("s", signals.S, "sampled-loop state [z, est, filter states]")
FCp = _vp("fc", signals.FC, "velocity filter coefficients")
SENSp = _sp("sensing", "enum", "0 ideal (exact state), 1 velocity filter")
KVp = _vp("kv", scenario.KV, "scenario values (models/scenario.py KV)")
MODEp = Port("mode", signals.V.size, "V", "amplifier clip branch per channel: 1 at +V_max, -1 at -V_max, 0 passing")
# the sampled loop with the Kalman estimator (models/sampled.py step_kalman)
SKp = _vp("sk", signals.SK, "sampled-loop state [z, est, estimator prior]")
PPKp = _vp("pp", signals.PP, "the model of the plant: the law's and the estimator's")
KLp = _vp("l", signals.KL, "estimator gain L (heli_kf_riccati at the fixed point)")
SUBp = _sp("substeps", "1", "estimator.substeps: RK4 sub-steps of the prediction (1 .. 4)")
_KF_MAP_IN = (T, _sp("period", "s", "sample period T"), SKp, REFPp, PCp, PPKp, PPTp, KLp, SUBp)
# the same maps with a one-sample computation delay (models/sampled.py step_delayed, step_kalman_delayed)
SDp = _vp("sd", signals.SD, "delayed sampled-loop state [z, est, filter states, held volts]")
SKDp = _vp("skd", signals.SKD, "delayed sampled-loop state [z, est, estimator prior, held volts]")
_D_MAP_IN = (T, _sp("period", "s", "sample period T"), SDp, REFPp, PCp, PPMp, PPTp, FCp, SENSp)
_KFD_MAP_IN = (T, _sp("period", "s", "sample period T"), SKDp, REFPp, PCp, PPKp, PPTp, KLp, SUBp)
# the RODAS5P step's Jacobian: the structural nonzeros of dX/dx (models/rosenbrock.py closed_loop_jac_pattern)
NJAC = rosenbrock.closed_loop_jac_pattern().nnz()
JAC_LAYOUT = "J nonzeros"
JAC_DOC = ("the structural nonzeros of closed_loop_jac_pattern (models/rosenbrock.py) in CasADi's column-major "
           "order (column by column, rows ascending)")

EXPORTS: tuple[Export, ...] = (
    Export("heli_reference", "heli_reference",
           "reference z_d1, z_d3 and first/second derivatives at time t",
           (T, REFPp), (_vp("r", signals.REF, "reference"),)),
    Export("heli_ctrl_step", "heli_ctrl",
           "the control law (5.16)-(5.28) and the (5.11) input path at one instant",
           (T, Zp, Rp, ESTp, PCp, PPp),
           (_vp("u", signals.U, "u before h"), _vp("hu", signals.HU, "h(u)"),
            Port("v_cmd", signals.V.size, "V", "voltages before the amplifier clip"),
            _vp("v", signals.V, "voltages after the clip (what to write)"),
            Port("est_dot", signals.EST.size, "EST", "time derivative of the estimates (5.25)-(5.28)"),
            _vp("diag", signals.DIAG, "diagnostics"))),
    Export("heli_plant_rhs", "heli_plant",
           "plant (5.9)-(5.10) with amplifier clip: dz/dt",
           (Zp, Vp, PPp), (Port("z_dot", signals.Z.size, "Z", "dz/dt"),)),
    Export("heli_plant_rk4", "heli_plant",
           "one RK4 step of the plant with the voltages held (zero-order hold)",
           (DT, Zp, Vp, PPp), (Port("z_next", signals.Z.size, "Z", "state at t + dt"),)),
    Export("heli_cl_rhs", "heli_cl",
           "continuous-time closed loop dX/dt (reference, controller, plant, estimates)",
           (T, Xp, REFPp, PCp, PPMp, PPTp), (Port("x_dot", signals.X.size, "X", "dX/dt"),)),
    Export("heli_cl_rk4", "heli_cl",
           "one fixed-step RK4 step of the continuous-time closed loop",
           (T, DT, Xp, REFPp, PCp, PPMp, PPTp), (Port("x_next", signals.X.size, "X", "X at t + dt"),)),
    Export("heli_sampled_step", "heli_sampled",
           "one sample period of the rig's sampled loop (ZOH, filter, forward-Euler estimates)",
           (T, _sp("period", "s", "sample period T"), Sp, REFPp, PCp, PPMp, PPTp, FCp, SENSp),
           (Port("s_next", signals.S.size, "S", "S at t + T"),
            Port("v_cmd", signals.V.size, "V", "voltages commanded at t, before the clip"))),
    Export("heli_sampled_jac", "heli_sampled",
           "Jacobian of the fast part (z, filter) of heli_sampled_step, estimates held; column-major",
           (T, _sp("period", "s", "sample period T"), Sp, REFPp, PCp, PPMp, PPTp, FCp, SENSp),
           (Port("jac", len(sampled.FAST) ** 2, f"{len(sampled.FAST)}x{len(sampled.FAST)} column-major",
                 "d s_next[FAST] / d s[FAST], FAST = (z, filter states)"),)),
    Export("heli_sampled_kf_step", "heli_sampled_kf",
           "one sample period of the rig's sampled loop with the Kalman estimator (correct, ZOH law, plant, "
           "prediction, forward-Euler estimates)",
           _KF_MAP_IN,
           (Port("sk_next", signals.SK.size, "SK", "SK at t + T"),
            Port("v_cmd", signals.V.size, "V", "voltages commanded at t, before the clip"))),
    Export("heli_sampled_kf_jac", "heli_sampled_kf",
           "Jacobian of the fast part (z, estimator prior) of heli_sampled_kf_step, estimates held; column-major",
           _KF_MAP_IN,
           (Port("jac", len(sampled.FAST_KALMAN) ** 2,
                 f"{len(sampled.FAST_KALMAN)}x{len(sampled.FAST_KALMAN)} column-major",
                 "d sk_next[FAST_KALMAN] / d sk[FAST_KALMAN], FAST_KALMAN = (z, estimator prior)"),)),
    Export("heli_sampled_delay_step", "heli_sampled_delay",
           "one sample period of heli_sampled_step with a one-sample computation delay (the plant holds the "
           "volts computed one sample before)",
           _D_MAP_IN,
           (Port("sd_next", signals.SD.size, "SD", "SD at t + T"),
            Port("v_cmd", signals.V.size, "V", "voltages commanded at t, before the clip"))),
    Export("heli_sampled_delay_jac", "heli_sampled_delay",
           "Jacobian of the fast part (z, filter, held volts) of heli_sampled_delay_step, estimates held; "
           "column-major",
           _D_MAP_IN,
           (Port("jac", len(sampled.FAST_DELAYED) ** 2,
                 f"{len(sampled.FAST_DELAYED)}x{len(sampled.FAST_DELAYED)} column-major",
                 "d sd_next[FAST_DELAYED] / d sd[FAST_DELAYED], FAST_DELAYED = (z, filter states, held volts)"),)),
    Export("heli_sampled_kf_delay_step", "heli_sampled_kf_delay",
           "one sample period of heli_sampled_kf_step with a one-sample computation delay (the plant and the "
           "estimator's prediction hold the volts computed one sample before)",
           _KFD_MAP_IN,
           (Port("skd_next", signals.SKD.size, "SKD", "SKD at t + T"),
            Port("v_cmd", signals.V.size, "V", "voltages commanded at t, before the clip"))),
    Export("heli_sampled_kf_delay_jac", "heli_sampled_kf_delay",
           "Jacobian of the fast part (z, estimator prior, held volts) of heli_sampled_kf_delay_step, estimates "
           "held; column-major",
           _KFD_MAP_IN,
           (Port("jac", len(sampled.FAST_KALMAN_DELAYED) ** 2,
                 f"{len(sampled.FAST_KALMAN_DELAYED)}x{len(sampled.FAST_KALMAN_DELAYED)} column-major",
                 "d skd_next[FAST_KALMAN_DELAYED] / d skd[FAST_KALMAN_DELAYED], FAST_KALMAN_DELAYED = (z, "
                 "estimator prior, held volts)"),)),
    Export("heli_psi", "heli_timing",
           "the prescribed-time function psi(t, t_p) held from t_s on, and its time derivative",
           (T, PCp), (_sp("psi", "1", "psi(t) (psi(t_s) from t_s on)"), _sp("psi_dot", "1/s", "d psi/dt"))),
    Export("heli_velfilt_coeffs", "heli_velfilt",
           "Tustin coefficients of the rig's velocity filter w_c^2 s/(s^2 + 2 zeta w_c s + w_c^2)",
           (_sp("wc", "rad/s", "cut-off"), _sp("zeta", "1", "damping"), _sp("period", "s", "sample period T")),
           (_vp("fc", signals.FC, "coefficients [b0, b2, a1, a2]"),)),
    Export("heli_scenario_vectors", "heli_scenario_vectors",
           "a scenario's parameter vectors and X(0) from its values (models/scenario.py to_vectors)",
           (KVp,), (_vp("refp", signals.REFP, "reference parameters"), _vp("pc", signals.PC, "controller parameters"),
                    _vp("pp", signals.PP, "the controller's model of the plant"), _vp("x0", signals.X, "X(0)"),
                    _vp("pp_true", signals.PP, "the simulated plant's parameters (true_plant.* over pp)"))),
    # the state estimator (models/estimator.py): the gain's model and Riccati step, correct, predict
    Export("heli_kf_setup", "heli_kf",
           "the estimator's linearised model at period T: ZOH A_d, Van Loan Q_d, quantisation R",
           (PPp, _sp("period", "s", "sample period T"),
            _sp("q_acc", "(rad/s^2)^2/Hz", "white acceleration noise density on theta_ddot, psi_ddot"),
            _sp("q_dist", "(rad/s^3)^2/Hz", "random-walk density of the disturbances d_p, d_y"),
            _sp("counts_p", "counts/rev", "pitch encoder resolution"),
            _sp("counts_y", "counts/rev", "yaw encoder resolution")),
           (Port("ad", kf.NX * kf.NX, f"{kf.NX}x{kf.NX} column-major", "A_d = exp(A T) (XH x XH)"),
            Port("qdisc", kf.NX * kf.NX, f"{kf.NX}x{kf.NX} column-major", "discrete process noise Q_d (XH x XH)"),
            Port("r", signals.YM.size, "YM", "measurement variances q^2/12 (rad^2)"))),
    Export("heli_kf_riccati", "heli_kf",
           "one Riccati step of the prior covariance, the gain from it and the convergence test",
           (Port("p", kf.NX * kf.NX, f"{kf.NX}x{kf.NX} column-major", "prior covariance P"),
            Port("ad", kf.NX * kf.NX, f"{kf.NX}x{kf.NX} column-major", "A_d (heli_kf_setup)"),
            Port("qdisc", kf.NX * kf.NX, f"{kf.NX}x{kf.NX} column-major", "Q_d (heli_kf_setup)"),
            Port("r", signals.YM.size, "YM", "measurement variances (heli_kf_setup)")),
           (Port("p_next", kf.NX * kf.NX, f"{kf.NX}x{kf.NX} column-major", "P after one period"),
            _vp("l", signals.KL, "gain L = P C^T (C P C^T + R)^-1"),
            _sp("delta", "1", "max |P_next - P| / sqrt(P_next_ii P_next_jj)"),
            _sp("converged", "bool", "1 if delta <= models/estimator.py GAIN_TOL"))),
    Export("heli_kf_correct", "heli_kf",
           "the estimator's measurement update x_post = x_prior + L (y - C x_prior)",
           (_vp("xh", signals.XH, "prior estimate"), _vp("y", signals.YM, "measured angles"),
            _vp("l", signals.KL, "gain L")),
           (Port("xh_post", signals.XH.size, "XH", "posterior estimate"),
            Port("innov", signals.YM.size, "YM", "innovation y - C x_prior (rad)"))),
    Export("heli_kf_predict", "heli_kf",
           "one RK4 sub-step of the estimator's model (nominal plant + disturbances) with the written volts held",
           (_sp("h", "s", "sub-step T / estimator.substeps"), _vp("xh", signals.XH, "estimate"),
            _vp("v", signals.V, "volts written (clipped)"), PPp),
           (Port("xh_next", signals.XH.size, "XH", "estimate after h"),)),
    # the innovation stop's model-error allowance (models/estimator.py input_gain, mismatch_step)
    Export("heli_kf_input_gain", "heli_kf",
           "the estimator model's input acceleration per volt at the linearisation point",
           (PPp,), (Port("bacc", 4, "2x2 column-major", "d (theta_ddot, psi_ddot) / d (v_p, v_y), rad/s^2/V"),)),
    Export("heli_kf_mismatch", "heli_kf",
           "one period of the estimator's prior error per unit relative error of the input acceleration",
           (_vp("w", signals.XH, "prior error per unit relative input error (0 at rest)"),
            _vp("v", signals.V, "volts written this period"),
            _vp("v_prev", signals.V, "volts written the period before"),
            Port("ad", kf.NX * kf.NX, f"{kf.NX}x{kf.NX} column-major", "A_d (heli_kf_setup)"),
            _vp("l", signals.KL, "gain L"), Port("bacc", 4, "2x2 column-major", "heli_kf_input_gain")),
           (Port("w_next", signals.XH.size, "XH", "the prior error of the next period"),)),
    Export("heli_cl_rodas5p", "heli_ros",
           "one RODAS5P step (linearly implicit, order 5, embedded order 4) of the continuous closed loop, "
           "LU of I/(gamma h) - J inside; takes f, J and df/dt at its start and returns them at its end "
           "(models/rosenbrock.py closed_loop_step)",
           (T, _sp("h", "s", "step"), Xp, Port("f0", signals.X.size, "X", "dX/dt at (t, x) in mode"),
            Port("jac", NJAC, JAC_LAYOUT, "dX/dx at (t, x) in mode, " + JAC_DOC),
            Port("f_t", signals.X.size, "X", "d(dX/dt)/dt at (t, x) in mode"), MODEp,
            REFPp, PCp, PPMp, PPTp),
           (Port("x_next", signals.X.size, "X", "X at t + h (order 5)"),
            Port("err", signals.X.size, "X", "x_next minus the embedded order-4 solution"),
            Port("f_next", signals.X.size, "X", "dX/dt at (t + h, x_next), regime of the step's start"),
            *(Port(f"dense{m}", signals.X.size, "X", f"dense-output vector K_{m} (models/rosenbrock.py Tableau)")
              for m in range(len(rosenbrock.METHOD.dense))),
            _sp("pivot", "1", "smallest LU pivot relative to its row of I/(gamma h) - J"),
            Port("margin", signals.V.size, "V", "clip margins at (t + h, x_next) in mode (>= 0: mode holds)"),
            Port("own", signals.V.size, "V", "the clip's own branch at (t + h, x_next): 1, -1 or 0 per channel"),
            Port("jac_next", NJAC, JAC_LAYOUT, "dX/dx at (t + h, x_next), regime of the step's start, " + JAC_DOC),
            Port("f_t_next", signals.X.size, "X", "d(dX/dt)/dt at (t + h, x_next), regime of the step's start"))),
    Export("heli_cl_rodas5p_start", "heli_ros",
           "what heli_cl_rodas5p takes at a start or restart (t, x) in a branch of the clip: dX/dt, J, df/dt "
           "(regime of t), the branch's margins and the clip's own branch (models/rosenbrock.py closed_loop_start)",
           (T, Xp, MODEp, REFPp, PCp, PPMp, PPTp),
           (Port("f", signals.X.size, "X", "dX/dt at (t, x) in mode"),
            Port("jac", NJAC, JAC_LAYOUT, "dX/dx at (t, x) in mode, " + JAC_DOC),
            Port("f_t", signals.X.size, "X", "d(dX/dt)/dt at (t, x) in mode"),
            Port("margin", signals.V.size, "V", "clip margins at (t, x) in mode (>= 0: mode holds)"),
            Port("own", signals.V.size, "V", "the clip's own branch at (t, x): 1, -1 or 0 per channel"))),
    Export("heli_cl_clip", "heli_ros",
           "the continuous closed loop with the amplifier clip's branch frozen: dX/dt, the branch's margins and "
           "the clip's own branch (models/closedloop.py clip_margins)",
           (T, Xp, MODEp, REFPp, PCp, PPMp, PPTp),
           (Port("x_dot", signals.X.size, "X", "dX/dt with the clip in mode"),
            Port("margin", signals.V.size, "V", "clip margins in mode, V (>= 0 while mode is the clip's own)"),
            Port("own", signals.V.size, "V", "the clip's own branch at (t, x): 1, -1 or 0 per channel"))),
)


#: The delayed sampled maps: export -> (the map, its fast part, 1 for the Jacobian export).
_MAPS = {
    "heli_sampled_delay_step": (sampled.step_delayed, sampled.FAST_DELAYED, 0),
    "heli_sampled_delay_jac": (sampled.step_delayed, sampled.FAST_DELAYED, 1),
    "heli_sampled_kf_delay_step": (sampled.step_kalman_delayed, sampled.FAST_KALMAN_DELAYED, 0),
    "heli_sampled_kf_delay_jac": (sampled.step_kalman_delayed, sampled.FAST_KALMAN_DELAYED, 1),
}


def _syms(ports: tuple[Port, ...]) -> list[ca.SX]:
    return [ca.SX.sym(p.name, p.size) for p in ports]


def build(e: Export, options: dict[str, object], name: str | None = None) -> ca.Function:
    """Build the CasADi Function of an export from the models.

    Parameters
    ----------
    e : Export
        The export.
    options : dict
        CasADi Function options (e.g. ``{"cse": True}``).
    name : str, optional
        The Function's (and C symbol's) name; default ``e.name`` (the float32 variant adds a suffix).

    Returns
    -------
    casadi.Function
        Named inputs and outputs as in ``e``.
    """
    a = _syms(e.inputs)
    if e.name == "heli_reference":
        out = [ca.vertcat(*reference.reference(B, a[0], a[1]))]
    elif e.name == "heli_ctrl_step":
        c = controller.controller(B, *a)
        out = [ca.vertcat(*c[k]) for k in ("u", "hu", "v_cmd", "v", "est_dot", "diag")]
    elif e.name == "heli_plant_rhs":
        out = [ca.vertcat(*plant.rhs(B, *a))]
    elif e.name == "heli_plant_rk4":
        dt, z, v, pp = a
        out = [ca.vertcat(*closedloop.rk4(lambda _t, zz: plant.rhs(B, zz, v, pp), 0, dt, z))]
    elif e.name == "heli_cl_rhs":
        out = [ca.vertcat(*closedloop.rhs(B, *a))]
    elif e.name == "heli_cl_rk4":
        t, dt, x, refp, pc, pp, pp_true = a
        # every stage of the step on the same side of t_s as the step's start (see timing.psi_frozen)
        out = [ca.vertcat(*closedloop.rk4(
            lambda tt, xx: closedloop.rhs(B, tt, xx, refp, pc, pp, pp_true, t_regime=t), t, dt, x))]
    elif e.name == "heli_sampled_step":
        s_next, v_cmd = sampled.step(B, *a)
        out = [ca.vertcat(*s_next), ca.vertcat(*v_cmd)]
    elif e.name == "heli_sampled_jac":
        s_next, _ = sampled.step(B, *a)
        fast = list(sampled.FAST)
        jac = ca.jacobian(ca.vertcat(*s_next)[fast], a[2][fast])
        out = [ca.reshape(ca.densify(jac), -1, 1)]
    elif e.name == "heli_sampled_kf_step":
        s_next, v_cmd = sampled.step_kalman(B, *a)
        out = [ca.densify(ca.vertcat(*s_next)), ca.densify(ca.vertcat(*v_cmd))]
    elif e.name == "heli_sampled_kf_jac":
        s_next, _ = sampled.step_kalman(B, *a)
        fast = list(sampled.FAST_KALMAN)
        jac = ca.jacobian(ca.vertcat(*s_next)[fast], a[2][fast])
        out = [ca.reshape(ca.densify(jac), -1, 1)]
    elif e.name in _MAPS:
        step_fn, fast, jac_of = _MAPS[e.name]
        s_next, v_cmd = step_fn(B, *a)
        if jac_of:
            jac = ca.jacobian(ca.vertcat(*s_next)[list(fast)], a[2][list(fast)])
            out = [ca.reshape(ca.densify(jac), -1, 1)]
        else:
            out = [ca.densify(ca.vertcat(*s_next)), ca.densify(ca.vertcat(*v_cmd))]
    elif e.name == "heli_psi":
        t, pc = a
        tp, ts, kind, m = signals.PC.pick(pc, "tp", "ts", "psi_kind", "psi_m")
        out = list(timing.psi_frozen(B, t, tp, ts, kind, m))
    elif e.name == "heli_velfilt_coeffs":
        out = [ca.vertcat(*sampled.velfilt_coefficients(*a))]
    elif e.name == "heli_kf_input_gain":  # dense: a model edit may make an entry structurally zero
        out = [ca.densify(ca.vertcat(*kf.input_gain(B, a[0])))]
    elif e.name == "heli_kf_mismatch":
        out = [ca.densify(ca.vertcat(*kf.mismatch_step(*a)))]
    elif e.name == "heli_cl_rodas5p":
        out = rosenbrock.closed_loop_step(rosenbrock.METHOD, *a)
    elif e.name == "heli_cl_rodas5p_start":
        out = rosenbrock.closed_loop_start(*a)
    elif e.name == "heli_cl_clip":
        t, x, mode, refp, pc, pp, pp_true = a
        margin, own = closedloop.clip_margins(B, t, x, refp, pc, pp, pp_true, mode)
        out = [ca.vertcat(*closedloop.rhs(B, t, x, refp, pc, pp, pp_true, mode=mode)), ca.vertcat(*margin),
               ca.vertcat(*own)]
    elif e.name == "heli_scenario_vectors":
        o = scenario.to_vectors(B, a[0])
        out = [ca.vertcat(*o[k]) for k in scenario.TARGETS]
    elif e.name == "heli_kf_setup":
        pp, period, q_acc, q_dist, counts_p, counts_y = a
        ad, qdisc = kf.discretise(B, pp, period, q_acc, q_dist)
        out = [ca.vertcat(*kf.flat(ad)), ca.vertcat(*kf.flat(qdisc)),
               ca.vertcat(*kf.measurement_noise(counts_p, counts_y))]
    elif e.name == "heli_kf_riccati":
        p_next, gain, delta, conv = kf.riccati_step(B, *a)
        out = [ca.vertcat(*p_next), ca.vertcat(*gain), delta, conv]
    elif e.name == "heli_kf_correct":
        xpost, innov = kf.correct(*a)
        out = [ca.vertcat(*xpost), ca.vertcat(*innov)]
    elif e.name == "heli_kf_predict":
        h, xh, v, pp = a
        out = [ca.vertcat(*kf.predict_substep(B, xh, v, pp, h))]
    else:
        raise KeyError(e.name)
    return ca.Function(e.name if name is None else name, a, out, [p.name for p in e.inputs],
                       [p.name for p in e.outputs], dict(options))


#: The exports a target evaluates in its control period (harness/src/law.c: reference and law;
#: harness/src/rig/sensing.c: the velocity filter's coefficients, at start-up; harness/src/estimator.c:
#: the estimator's correction and prediction), generated also in single precision (generated/heli_*_f32.*,
#: codegen/float32.py). The estimator's gain (heli_kf_setup, heli_kf_riccati) is a start-up computation
#: of up to millions of Riccati steps to a 1e-12 tolerance: it stays double (a float32 period takes L, and
#: the allowance's A_d and B_acc, heli_kf_input_gain); the allowance's per-period step heli_kf_mismatch is
#: in the period.
PERIOD_EXPORTS: tuple[str, ...] = ("heli_reference", "heli_ctrl_step", "heli_velfilt_coeffs", "heli_kf_correct",
                                   "heli_kf_predict", "heli_kf_mismatch")


#: The files of the sampled-loop maps (heli_sampled_*): the gain check's and the limit tool's
#: (harness/src/limit.c), evaluated before a rig run starts, never in its period.
ANALYSIS_FILES: tuple[str, ...] = tuple(sorted({e.file for e in EXPORTS if e.name.startswith("heli_sampled_")}))

#: Compiler options appended, per generated ``.c``, to the build's own (so they win). Generation writes
#: them into manifest.json (``compile_options``), where harness/CMakeLists.txt and
#: :func:`heli_ptc.codegen.loader.build_shared` read them. The sampled-loop maps are about 4/5 of the
#: generated C; GCC compiles them at -O1 in about 40 % of the -O2 time, and ``heli_sim --limit`` (16
#: sampled-loop runs) takes the same time either way (README.md, "The C harness"). The level
#: changes no result in the equivalence build (no -ffast-math; -ffp-contract=off stays); a rig build with
#: -march may contract multiply-adds at -O2 and not at -O1, a rounding difference of its gain check only.
COMPILE_OPTIONS: dict[str, tuple[str, ...]] = {f"{stem}.c": ("-O1",) for stem in ANALYSIS_FILES}


def by_name(name: str) -> Export:
    """The export called ``name``."""
    for e in EXPORTS:
        if e.name == name:
            return e
    raise KeyError(name)
