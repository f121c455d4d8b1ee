"""Hill-type musculotendon actuator (Pandy et al. 1990 / Zajac 1989 structure,
De Groote et al. 2016 smooth curves).

Every model formula is written with ``casadi`` operations only, so one definition
serves Python floats (``ca.exp(1.0)`` returns a float) and CasADi SX/MX symbols.
No Python ``if`` branches on values that may be symbolic; non-smooth corners are
replaced by documented smooth forms. SI units throughout (m, s, N, rad);
"normalized" means fibre length / l_M_opt, fibre velocity / (v_max * l_M_opt),
force / F0.

Sign convention: velocities are time derivatives of lengths, so shortening is
negative. The tendon force F_T is the musculotendon state (Pandy 1990).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

__all__ = [
    "MuscleParameters", "ActivationParameters",
    "active_force_length", "passive_force_length", "force_velocity",
    "force_velocity_inverse", "tendon_force", "tendon_length",
    "fiber_kinematics", "fiber_velocity", "fiber_state",
    "tendon_force_from_fiber", "tendon_taut_fraction", "dF_dt_explicit", "implicit_residual",
    "activation_derivative", "activation_after", "steady_state_activation",
    "excitation_for_steady_activation", "isometric_activation_for_force",
    "max_isometric_tendon_force", "forces", "normalized_forces",
]


@dataclass(frozen=True)
class MuscleParameters:
    """Musculotendon parameters (SI). v_max in optimal fibre lengths per second."""

    name: str
    F0: float                 # N, maximum isometric force
    l_M_opt: float            # m, optimal fibre length
    alpha_opt: float          # rad, pennation angle at optimal fibre length
    l_T_slack: float          # m, tendon slack length
    v_max: float = 10.0       # l_M_opt / s, maximum shortening velocity
    tendon_strain_at_F0: float = 0.033  # tendon strain at F_T = F0
    passive_strain_at_zero: float = 0.0  # fibre strain where the passive force starts (-)
    passive_strain_at_one: float = 0.6   # fibre strain where the passive force reaches F0 (-)

    def passive(self, l_M_norm):
        """This fibre's passive force f_PE(l_M_norm) (-): passive_force_length with its strains."""
        return passive_force_length(l_M_norm, self.passive_strain_at_zero, self.passive_strain_at_one)

    @property
    def width(self) -> float:
        """Fibre 'height' l_M*sin(alpha) (m), constant (constant-thickness pennation)."""
        return self.l_M_opt * math.sin(self.alpha_opt)

    @property
    def k_T(self) -> float:
        """Linear tendon stiffness (N/m): F0 is reached at the given strain."""
        return self.F0 / (self.tendon_strain_at_F0 * self.l_T_slack)


@dataclass(frozen=True)
class ActivationParameters:
    """First-order activation dynamics: time constants (s) and minimum activation."""

    tau_rise: float = 0.010
    tau_fall: float = 0.050
    a_min: float = 0.01

    @property
    def a_max(self) -> float:
        """The activation that full excitation sustains (eq 21 with u = 1, da/dt = 0):
        1 + a_min tau_rise / tau_fall, the ceiling of every solver's activations."""
        return float(steady_state_activation(self, 1.0))


# ----------------------------------------------------------------------------
# Normalized curves (De Groote et al. 2016)
# ----------------------------------------------------------------------------
# (b1i, b2i, b3i, b4i) for the three Gaussians of the active force-length curve.
_FL_B = (
    (0.814483478343008, 1.055033428970575, 0.162384573599574, 0.063303448465465),
    (0.433004984392647, 0.716775413397760, -0.029947116970696, 0.200356847296188),
    (0.1, 1.0, 0.5 * math.sqrt(0.5), 0.0),
)
_FV_D = (-0.318323436899127, -8.149156043475250, -0.374121508647863, 0.885644059915004)
_KPE, _E0 = 4.0, 0.6

#: Smoothing width (normalized force) of the smooth max that keeps f_PE >= 0.
#: f_PE(1) = PASSIVE_SMOOTHING/2 = 5e-4 instead of 0; elsewhere the deviation from
#: max(raw, 0) is < PASSIVE_SMOOTHING**2 / (4*|raw|).
PASSIVE_SMOOTHING = 1e-3
#: Width of the smooth toe of the tendon law, as a strain (length = this * l_T_slack).
TENDON_TOE_STRAIN = 1e-4
#: Floor on a*f_L in the explicit dynamics (avoids division by zero). Inactive in
#: the physiological range: a >= a_min = 0.01 and f_L >= 0.026 for 0.4 <= l_M_norm <= 1.8.
AFL_FLOOR = 1e-4


def _smooth_max0(x, eps):
    """Smooth, C-infinity approximation of max(x, 0) with width eps (>= max(x, 0))."""
    return 0.5 * (x + ca.sqrt(x * x + eps * eps))


def _fl_raw(l_M_norm):
    return sum(b1 * ca.exp(-0.5 * (l_M_norm - b2) ** 2 / (b3 + b4 * l_M_norm) ** 2)
               for b1, b2, b3, b4 in _FL_B)


def _fv_raw(v_M_norm):
    d1, d2, d3, d4 = _FV_D
    # d1*log(x + sqrt(x^2+1)) + d4 == d1*asinh(x) + d4; asinh avoids cancellation
    # for large negative x (fast lengthening).
    return d1 * ca.asinh(d2 * v_M_norm + d3) + d4


#: Raw De Groote f_L(1) = 0.99943... (the raw curve peaks at l = 1.0133, value 1.0005).
FL_NORMALIZATION = _fl_raw(1.0)
#: Raw De Groote f_V(0) = 1.00212...
FV_NORMALIZATION = _fv_raw(0.0)


def active_force_length(l_M_norm):
    """Active force-length f_L (-), normalized so that f_L(1) = 1 exactly.

    Raw De Groote curve divided by its value at 1 (FL_NORMALIZATION), so F0 is the
    active isometric force at l_M_opt; the peak (~1.0011) lies at l_M_norm ~1.013.
    Valid for l_M_norm > 0.15 (a Gaussian width vanishes at 0.149).
    """
    return _fl_raw(l_M_norm) / FL_NORMALIZATION


def passive_force_length(l_M_norm, strain_at_zero=0.0, strain_at_one=_E0):
    """Passive fibre force f_PE (-), exponential (kPE = 4), smoothly >= 0.

    f_PE = (exp(kPE (l_M_norm - 1 - e_z) / (e_1 - e_z)) - 1) / (exp(kPE) - 1): zero at the
    strain e_z = strain_at_zero, F0 at e_1 = strain_at_one.  The defaults (0, 0.6) are the
    De Groote et al. 2016 / Thelen 2003 curve; a muscle may set its own strains (e.g. the
    Uhlrich et al. 2022 calibration of passive curves, as the Millard curve's
    strain_at_zero_force and strain_at_one_norm_force).  The raw curve is slightly negative
    below e_z (down to -1/(e^4-1) = -0.019); a smooth max of width PASSIVE_SMOOTHING removes
    the non-physical push while staying differentiable.
    """
    strain = l_M_norm - 1.0 - strain_at_zero
    raw = (ca.exp(_KPE * strain / (strain_at_one - strain_at_zero)) - 1.0) / (math.exp(_KPE) - 1.0)
    return _smooth_max0(raw, PASSIVE_SMOOTHING)


def force_velocity(v_M_norm):
    """Force-velocity f_V (-) of v_M/(v_max*l_M_opt), normalized so f_V(0) = 1 exactly.

    Raw De Groote curve divided by FV_NORMALIZATION = 1.00212; increasing, with
    f_V(-1) ~ 0.011 and slow (logarithmic) growth when lengthening.
    """
    return _fv_raw(v_M_norm) / FV_NORMALIZATION


def force_velocity_inverse(f_V):
    """Normalized fibre velocity v_M_norm (-) giving f_V; exact inverse (sinh form)."""
    d1, d2, d3, d4 = _FV_D
    return (ca.sinh((f_V * FV_NORMALIZATION - d4) / d1) - d3) / d2


# ----------------------------------------------------------------------------
# Tendon and fibre kinematics
# ----------------------------------------------------------------------------
def tendon_force(p: MuscleParameters, l_T):
    """Tendon force (N) of tendon length l_T (m): linear k_T*(l_T - l_T_slack).

    The corner at slack is replaced by a smooth max of width TENDON_TOE_STRAIN*l_T_slack:
    k_T*width/2 (1.5e-3*F0) at slack, within k_T*width^2/(4*stretch) of linear when taut.
    """
    return p.k_T * _smooth_max0(l_T - p.l_T_slack, TENDON_TOE_STRAIN * p.l_T_slack)


def tendon_length(p: MuscleParameters, F_T):
    """Tendon length (m) at force F_T >= 0 (N): exact inverse of the taut linear law.

    The dynamics use only this inverse and k_T, so they follow the paper's linear
    tendon exactly for F_T >= 0 (keep F_T >= 0 as a bound).
    """
    return p.l_T_slack + F_T / p.k_T


def fiber_kinematics(p: MuscleParameters, l_MT, l_T):
    """Fibre length l_M (m) and cos(pennation) from l_MT and l_T (m).

    Constant thickness: l_M*sin(alpha) = width, l_M*cos(alpha) = l_MT - l_T.
    Requires l_MT > l_T (otherwise cos_alpha <= 0 is unphysical).
    """
    x = l_MT - l_T
    l_M = ca.sqrt(x * x + p.width ** 2)
    return l_M, x / l_M


def fiber_velocity(p: MuscleParameters, l_MT, l_T, v_MT, v_T):
    """Fibre velocity v_M (m/s) from d/dt of l_M^2 = (l_MT - l_T)^2 + width^2.

    l_M*v_M = (l_MT - l_T)*(v_MT - v_T), i.e. v_M = cos(alpha)*(v_MT - v_T), so
    v_MT = v_T + v_M/cos(alpha) holds exactly (width is constant).
    """
    l_M, cos_alpha = fiber_kinematics(p, l_MT, l_T)
    return cos_alpha * (v_MT - v_T)


def fiber_state(p: MuscleParameters, l_MT, F_T):
    """Fibre length l_M (m) and cos(alpha) given l_MT (m) and the tendon-force state F_T (N)."""
    return fiber_kinematics(p, l_MT, tendon_length(p, F_T))


def tendon_force_from_fiber(p: MuscleParameters, a, l_M_norm, v_M_norm):
    """Tendon force (N) in equilibrium with the fibre: F0*(a*f_L*f_V + f_PE)*cos(alpha).

    cos(alpha) follows from l_M_norm by constant thickness: sin(alpha) = sin(alpha_opt)/l_M_norm.
    """
    cos_alpha = ca.sqrt(1.0 - (math.sin(p.alpha_opt) / l_M_norm) ** 2)
    f_fibre = (a * active_force_length(l_M_norm) * force_velocity(v_M_norm)
               + p.passive(l_M_norm))
    return p.F0 * f_fibre * cos_alpha


# ----------------------------------------------------------------------------
# Musculotendon contraction dynamics (Pandy 1990, eq. 20)
# ----------------------------------------------------------------------------
def tendon_taut_fraction(p: MuscleParameters, F_T):
    """dF_T/dl_T of the smooth tendon law (tendon_force) divided by k_T, as a function of the
    force itself: F^2 / (F^2 + F_toe^2) with F_toe = k_T * toe width / 2 (-).  1 when taut,
    -> 0 as the tendon goes slack (exact: for s(x) = (x + sqrt(x^2 + e^2))/2, ds/dx = s^2/(s^2 + e^2/4))."""
    F_toe = 0.5 * p.k_T * TENDON_TOE_STRAIN * p.l_T_slack
    return F_T * F_T / (F_T * F_T + F_toe * F_toe)


def dF_dt_explicit(p: MuscleParameters, l_MT, v_MT, F_T, a):
    """Explicit tendon-force rate dF_T/dt (N/s) from l_MT (m), v_MT (m/s), F_T (N), a (-).

    F_T -> l_T -> (l_M, alpha); the f_V needed for equilibrium is inverted to v_M;
    then v_T = v_MT - v_M/cos(alpha) (exact, see fiber_velocity) and dF_T/dt = k_T*v_T while
    the tendon is stretched.  A tendon cannot push: while it shortens, its stiffness is that
    of the smooth tendon law at the current force (tendon_taut_fraction), so the force tends to
    zero and never crosses it; a slack tendon that is being stretched takes up force at once.
    a*f_L is floored at AFL_FLOOR (smooth elsewhere).
    """
    l_M, cos_alpha = fiber_state(p, l_MT, F_T)
    l_M_norm = l_M / p.l_M_opt
    a_fl = ca.fmax(a * active_force_length(l_M_norm), AFL_FLOOR)
    f_V = (F_T / (p.F0 * cos_alpha) - p.passive(l_M_norm)) / a_fl
    v_M = force_velocity_inverse(f_V) * p.v_max * p.l_M_opt
    v_T = v_MT - v_M / cos_alpha
    shortening = ca.fmin(v_T, 0.0)
    return p.k_T * (v_T - (1.0 - tendon_taut_fraction(p, F_T)) * shortening)


def implicit_residual(p: MuscleParameters, l_MT, v_MT, F_T, dF_T_dt, a):
    """Normalized equilibrium residual F_T/F0 - (a*f_L*f_V + f_PE)*cos(alpha) (-).

    Uses v_T = dF_T_dt/k_T and v_M = cos(alpha)*(v_MT - v_T); zero exactly when
    dF_T_dt equals dF_dt_explicit (where the AFL_FLOOR is inactive).
    """
    l_T = tendon_length(p, F_T)
    l_M, cos_alpha = fiber_kinematics(p, l_MT, l_T)
    v_M = cos_alpha * (v_MT - dF_T_dt / p.k_T)
    F_eq = tendon_force_from_fiber(p, a, l_M / p.l_M_opt, v_M / (p.v_max * p.l_M_opt))
    return (F_T - F_eq) / p.F0


# ----------------------------------------------------------------------------
# Activation dynamics (Pandy 1990, eq. 21)
# ----------------------------------------------------------------------------
# The printed equation is OCR-damaged ("... + (1/τrise)[u −(a − amin) − (u − a)u^{-1}").
# Our reading (second factor 1/tau_fall, closing bracket, no inverse):
#     da/dt = (u - a)*u/tau_rise + [u - (a - a_min) - (u - a)*u]/tau_fall
# u = 0: da/dt = -(a - a_min)/tau_fall -> decays to a_min with time constant tau_fall.
# u = 1: da/dt = (1 - a)/tau_rise + a_min/tau_fall -> rises with time constant tau_rise
#        to 1 + a_min*tau_rise/tau_fall (= 1.001 with defaults, i.e. slightly above 1).
# Constant u: fixed point a* = u + a_min*tau_rise/(tau_rise*(1 - u) + tau_fall*u).
def activation_derivative(act: ActivationParameters, u, a):
    """da/dt (1/s) for excitation u and activation a (both -), our reading of eq. 21."""
    return ((u - a) * u / act.tau_rise
            + (u - (a - act.a_min) - (u - a) * u) / act.tau_fall)


def activation_after(act, u, a0, dt):
    """Activation (-) after dt (s) at an excitation u held constant, from a0: the exact
    solution of eq 21 (the transcription of piecewise-constant excitations, kneeforce.ocp.collocation).

    At constant u, eq 21 is affine in a: da/dt = c0 + c1 a with c0 = da/dt(u, a = 0) and
    c1 = da/dt(u, 1) - da/dt(u, 0) = -u/tau_rise - (1 - u)/tau_fall < 0, so
    a(dt) = a* + (a0 - a*) exp(c1 dt) with a* = -c0/c1 (steady_state_activation).  ``act``
    may hold symbols (its tau_rise, tau_fall, a_min); u, a0, dt broadcast elementwise."""
    c0 = activation_derivative(act, u, 0.0 * u)
    c1 = activation_derivative(act, u, 0.0 * u + 1.0) - c0
    a_star = -c0 / c1
    return a_star + (a0 - a_star) * _exp(c1 * dt)


def _exp(x):
    """exp of a number, an array or a CasADi expression."""
    return ca.exp(x) if isinstance(x, (ca.SX, ca.MX, ca.DM)) else np.exp(x)


def steady_state_activation(act: ActivationParameters, u):
    """Activation (-) with da/dt = 0 at constant excitation u: u + a_min*tr/(tr(1-u)+tf*u)."""
    tr, tf = act.tau_rise, act.tau_fall
    return u + act.a_min * tr / (tr * (1.0 - u) + tf * u)


def excitation_for_steady_activation(act: ActivationParameters, a):
    """Excitation u (-) with da/dt = 0 at activation a (inverse of steady_state_activation).

    Root of (tf-tr)*u^2 + (tr - a*(tf-tr))*u - (a - a_min)*tr = 0, in the
    cancellation-free form 2c/(b + sqrt(b^2 + 4*d*c)). Valid for a_min <= a <= a*(1).
    """
    tr, d = act.tau_rise, act.tau_fall - act.tau_rise
    b = tr - a * d
    c = (a - act.a_min) * tr
    return 2.0 * c / (b + ca.sqrt(b * b + 4.0 * d * c))


# ----------------------------------------------------------------------------
# Initial state / bounds helpers
# ----------------------------------------------------------------------------
def isometric_activation_for_force(p: MuscleParameters, l_MT, F_T):
    """Activation (-) holding tendon force F_T (N) at l_MT (m) with v_M = 0 (eq. 20, dF/dt = 0).

    a = (F_T/(F0*cos(alpha)) - f_PE)/f_L; may leave [a_min, 1] if F_T is infeasible.
    """
    l_M, cos_alpha = fiber_state(p, l_MT, F_T)
    l_M_norm = l_M / p.l_M_opt
    return ((F_T / (p.F0 * cos_alpha) - p.passive(l_M_norm))
            / active_force_length(l_M_norm))


def max_isometric_tendon_force(p: MuscleParameters, l_MT, a=1.0):
    """Tendon force (N) in isometric (v_M = 0) equilibrium at l_MT (m) and activation a.

    NUMERIC ONLY (floats): solves F/F0 = (a*f_L + f_PE)*cos(alpha) with scipy brentq,
    bracket [0, 2*F0] widened if needed. Returns 0 if the fibre cannot pull.
    """
    from scipy.optimize import brentq

    l_MT, a = float(l_MT), float(a)

    def residual(F):
        l_M, cos_alpha = fiber_state(p, l_MT, F)
        l_M_norm = l_M / p.l_M_opt
        return F / p.F0 - (a * active_force_length(l_M_norm)
                           + p.passive(l_M_norm)) * cos_alpha

    if residual(0.0) >= 0.0:
        return 0.0
    hi = 2.0 * p.F0
    while residual(hi) < 0.0:
        if hi > 1e3 * p.F0:
            raise ValueError(f"{p.name}: no isometric equilibrium below {hi:g} N")
        hi *= 2.0
    return brentq(residual, 0.0, hi, xtol=1e-12 * p.F0)


# ----------------------------------------------------------------------------
# F / F0: the solvers' musculotendon force variable
# ----------------------------------------------------------------------------
def _F0(muscles, like):
    F0 = [p.F0 for p in muscles]
    return ca.DM(F0) if isinstance(like, (ca.SX, ca.MX, ca.DM)) else np.asarray(F0, float)


def forces(muscles, f):
    """Musculotendon forces F_mt (N) from f = F_mt / F0, the variable every solver works on
    (per muscle of ``muscles``: a vector, or the columns of a (K, muscles) array; CasADi or
    numpy).  The one conversion between the two; it is not a variable scale (the scales are
    part of the compiled derivatives' key, F0 is a number of the model)."""
    return f * _F0(muscles, f)


def normalized_forces(muscles, F):
    """f = F_mt / F0 from musculotendon forces F_mt (N): the inverse of :func:`forces`."""
    return F / _F0(muscles, F)
