"""Patellofemoral joint: a massless rectangular patella held in static equilibrium.

Paper section 2.3, eqs 13-17.  The patella (length L_p, thickness h) touches the femur at a
single frictionless point: its posterior face is tangent to a trochlear circle (centre C,
radius rho, femur frame).  The quadriceps tendon pulls its superior pole toward a femoral
via point Q; the inextensible patellar ligament (length L_pl) ties its inferior pole to the
tibial tuberosity T.  Both tendons attach at mid-thickness of the end faces.

With the face tangent to the circle the patella has one free coordinate, its orientation
alpha (angle of its long axis from the tibial axis, positive when the superior pole tilts
posteriorly, the paper's sign); the ligament length fixes where along the face the contact
lies.  Contact and ligament forces do no work on that coordinate, so by virtual work the
equilibrium of eqs 13-15 is the stationary point of the quadriceps tendon length::

    dL_q / d alpha = 0,

which we solve with Newton's method (a CasADi rootfinder, so exact derivatives follow by
the implicit function theorem).  At equilibrium the envelope theorem gives the quadriceps
generalized forces from the partial derivatives of L_q at fixed alpha.

Angles (tibia frame, x anterior): patella axis (-sin a, cos a); quadriceps force on the
patella (-sin t_q, cos t_q) F_q; ligament force on it (-sin b, -cos b) F_pl; femur on
patella (cos a, sin a) F_r.  These are the paper's eq 13 mirrored in x, and give eq 17,
F_r = F_q sin(t_q + b) / cos(a + b), and eq 15 unchanged.
"""
from __future__ import annotations

import casadi as ca

from . import planar as pl


#: (m^2) the discriminant below which the ligament's reach (:func:`_root`) is continued
DISCRIMINANT_MIN = 1e-6


def _root(disc):
    """sqrt(disc), the half-chord (m) of the ligament's circle about T on the face's line.  A
    negative disc is a patella the ligament cannot reach (T farther than L_pl from that line: a
    patella angle or a femur pose far from any equilibrium, where a solver's trial step goes);
    sqrt would be NaN there, and the evaluation would fail (CasADi's "NaN detected").  Below
    DISCRIMINANT_MIN (a 1 mm half-chord; at equilibrium it is about the ligament's length, 4 cm)
    it is continued by sqrt(d0) exp((disc - d0) / (2 d0)), which meets sqrt with the same value
    and slope and stays within (0, 1 mm]: the geometry is finite and once differentiable
    everywhere, and unchanged wherever it exists.  Both branches are finite for every disc
    (CasADi evaluates both)."""
    d0 = DISCRIMINANT_MIN
    return ca.if_else(disc >= d0, ca.sqrt(ca.fmax(disc, d0)),
                      d0 ** 0.5 * ca.exp((ca.fmin(disc, d0) - d0) / (2.0 * d0)))


class Patellofemoral:
    """Patella geometry in the femur frame; needs the knee joint (the femur's pose in the tibia
    frame, kneeforce.model.tibiofemoral or kneeforce.model.hinge) for T."""

    def __init__(self, params, joint):
        self.p = params
        self.joint = joint
        self._build()

    # -- geometry for a given patella angle ------------------------------------------------
    def geometry(self, alpha, x_k, phi_k, y_k=None):
        """Patella points (femur frame) for orientation alpha (rad, tibia frame)."""
        p = self.p
        alpha_f = alpha - phi_k                       # orientation relative to the femur
        axis = (-ca.sin(alpha_f), ca.cos(alpha_f))    # inferior -> superior pole
        normal = (ca.cos(alpha_f), ca.sin(alpha_f))   # anterior face normal
        contact = pl.add(p.trochlea_centre, pl.scale(p.trochlea_radius, normal))
        tub = self.joint.tibia_to_femur(p.tuberosity, x_k, phi_k, y_k)
        mid = pl.add(contact, pl.scale(p.thickness / 2, normal))
        A = pl.sub(mid, tub)
        proj = pl.dot(A, axis)
        disc = proj * proj - pl.dot(A, A) + p.ligament_length ** 2
        u = proj - _root(disc)                        # contact -> inferior face distance
        inferior = pl.sub(mid, pl.scale(u, axis))
        superior = pl.add(mid, pl.scale(p.length - u, axis))
        return {"axis": axis, "normal": normal, "contact": contact, "tuberosity": tub,
                "inferior": inferior, "superior": superior, "u": u, "discriminant": disc}

    def tendon_path(self, alpha, x_k, phi_k, y_k=None):
        """Quadriceps tendon from the superior pole to the via point Q, wrapping over the
        trochlear circle in deep flexion (tendofemoral contact): (length m, unit pull on the
        patella, wrap indicator)."""
        g = self.geometry(alpha, x_k, phi_k, y_k)
        return pl.circle_wrap(g["superior"], self.p.quadriceps_via, self.p.trochlea_centre,
                              self.p.trochlea_radius)

    def tendon_femur_force(self, alpha, x_k, phi_k, F_q=1.0):
        """Tendofemoral contact (N, femur frame): the force the quadriceps tendon presses on the
        trochlea where it wraps over it in deep flexion, for a quadriceps tension F_q; zero
        while the tendon runs straight to the patella."""
        g = self.geometry(alpha, x_k, phi_k)
        return pl.scale(F_q, pl.circle_wrap_force(g["superior"], self.p.quadriceps_via, self.p.trochlea_centre,
                                                   self.p.trochlea_radius))

    def tendon_length(self, alpha, x_k, phi_k, y_k=None):
        """Quadriceps tendon length from the via point Q to the superior pole (m)."""
        return self.tendon_path(alpha, x_k, phi_k, y_k)[0]

    def _build(self):
        a, x, f = ca.SX.sym("alpha"), ca.SX.sym("x_k"), ca.SX.sym("phi_k")
        L = self.tendon_length(a, x, f)
        dL = ca.jacobian(L, a)
        self._residual = ca.Function("patella_residual", [a, x, f], [dL])
        G = ca.Function("G", [a, ca.vertcat(x, f)], [dL])
        self._rootfinder = ca.rootfinder("patella_equilibrium", "newton", G,
                                         {"abstol": 1e-13, "max_iter": 50, "error_on_fail": True})

    def equilibrium_residual(self, alpha, x_k, phi_k):
        """dL_q/d alpha (m/rad): zero at patellar equilibrium (eq 15)."""
        return self._residual(alpha, x_k, phi_k)

    def initial_guess(self, phi_k):
        """Starting value for alpha (rad): a fit to the default model's equilibrium path."""
        return 0.03 + 0.16 * phi_k

    def solve_alpha(self, x_k, phi_k, guess=None):
        """Equilibrium orientation alpha (rad).  Numeric for floats, or MX with exact
        derivatives through the rootfinder."""
        if guess is None:
            guess = self.initial_guess(phi_k)
        return self._rootfinder(guess, ca.vertcat(x_k, phi_k))

    # -- forces at equilibrium (eqs 13, 14, 16, 17) ------------------------------------------
    def forces(self, alpha, x_k, phi_k, F_q=1.0):
        """Patellar-ligament and patellofemoral forces (N) and lines of action for a
        quadriceps tension F_q, from the force balance of eq 13; also the moment residual
        about the contact point (N m, zero at equilibrium, eq 14) and the paper's
        quantities m_q, m_pl, theta_q, beta."""
        g = self.geometry(alpha, x_k, phi_k)
        u_q = self.tendon_path(alpha, x_k, phi_k)[1]
        u_l = pl.unit(pl.sub(g["tuberosity"], g["inferior"]))
        n = g["normal"]
        # F_q u_q + F_pl u_l + F_r n = 0  (Cramer's rule)
        det = pl.cross(u_l, n)
        F_pl = -F_q * pl.cross(u_q, n) / det
        F_r = -F_q * pl.cross(u_l, u_q) / det
        arm_q = pl.sub(g["superior"], g["contact"])
        arm_l = pl.sub(g["inferior"], g["contact"])
        moment = F_q * pl.cross(arm_q, u_q) + F_pl * pl.cross(arm_l, u_l)
        force_residual = pl.add(pl.add(pl.scale(F_q, u_q), pl.scale(F_pl, u_l)), pl.scale(F_r, n))
        m_q = ca.fabs(pl.cross(arm_q, u_q))
        m_pl = ca.fabs(pl.cross(arm_l, u_l))
        # directions in the tibia frame -> the paper's angles
        uq_t, ul_t = pl.rotate(phi_k, u_q), pl.rotate(phi_k, u_l)
        theta_q = ca.atan2(-uq_t[0], uq_t[1])
        beta = ca.atan2(-ul_t[0], -ul_t[1])
        return {"F_pl": F_pl, "F_r": F_r, "moment_residual": moment,
                "force_residual": force_residual, "m_q": m_q, "m_pl": m_pl,
                "theta_q": theta_q, "beta": beta, "u_q": u_q, "u_l": u_l, "geometry": g}
