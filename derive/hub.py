"""The rotating hub's energies (effects hub_rotation, axial_stress), as fields over the shape atoms.

docs/model.md "A rotating hub and axial stress": the hub turns by theta (rate Om); the joint is a
radial line, its exit at radius r_h. In the hub frame a point outside at s = eta l sits at
(r_h + s - u_f(s), w(s)), u_f(s) = 1/2 ∫0^s w_s^2 ds; its inertial velocity is the hub-frame one
(U along the beam, v across) plus Om z x position. To second order in w, with u_f kept only where it
multiplies Om^2 (centripetal tension) and g sin(theta) (gravity along the beam):

    |V|^2 = U^2 + v^2  - 2 U Om w + 2 Om v (r_h + s) + Om^2 (w^2 + (r_h + s)^2 - 2 (r_h + s) u_f)

and gravity (along -Y inertial) has the potential g Y, Y = sin(theta) (r_h + s - u_f) + cos(theta) w.
By parts, ∫0^1 f(eta) u_f d eta = 1/(2l) ∫0^1 G(eta) w_eta^2 d eta with G(eta) = ∫_eta^1 f: the
u_f terms are quadratic forms over the slope atoms I(k, (1, q), (1, q')), k <= 2. What the model
without the hub has (U^2 + v^2, J_L's slope rate squared) is not repeated here: these are the
additions, so that T = T_beam + hub_kinetic(...), and V_gravity is replaced by hub_gravity(...).
"""

from __future__ import annotations

from .fields import C, Field, J_h, Om, S, Sum, U, l, r_h, scalar


def _u_f_weighted(slope: Field, a, b, c) -> Sum:
    """∫0^1 G(eta) w_eta^2 d eta / (2 l) with G = a + b eta + c eta^2 (a quadratic form in xi)."""
    weighted = slope.scale(a) + slope.times_eta().scale(b) + slope.times_eta().times_eta().scale(c)
    return weighted.inner(slope) / (2 * l)


def hub_kinetic(P: dict, on: set, w: Field, v: Field, slope_rate) -> Sum:
    """T's terms in the hub rate Om (the 1x1 expression to add to the beam's T).

    w, v: the deflection and the hub-frame transverse velocity fields (lagrangian.derive's);
    slope_rate: the tip slope's rate (a 1x1 expression) when rotary_inertia is on, else None."""
    rho_A, l0 = P["rho_A"], P["l0"]
    one = scalar(1)
    inner_radius = r_h - (l0 - l)  # the inside part spans radii inner_radius .. r_h
    T = Om**2 / 2 * (J_h + rho_A * (r_h**3 - inner_radius**3) / 3) * one
    # the vibrating part: Coriolis, transport, centrifugal softening, rigid spin
    radius_v = v.scale(r_h) + v.times_eta().scale(l)  # (r_h + eta l) v
    T += rho_A * l * (-U * Om * w.integral() + Om * radius_v.integral() + Om**2 / 2 * w.inner(w))
    T += rho_A * l * Om**2 / 2 * (r_h**2 + r_h * l + l**2 / 3) * one
    slope = w.d_eta()
    if "axial_stress" in on:  # - Om^2 rho_A l ∫ (r_h + s) u_f: the centripetal tension
        T += -(Om**2) * rho_A * l * _u_f_weighted(slope, r_h + l / 2, -r_h, -l / 2)
    if "tip_mass" in on:
        M_L, wt, vt = P["M_L"], w.at_tip(), v.at_tip()
        T += M_L * (-U * Om * wt + Om * (r_h + l) * vt + Om**2 / 2 * wt.T * wt)
        T += M_L * Om**2 / 2 * (r_h + l) ** 2 * one
        if "axial_stress" in on:
            T += -(Om**2) * M_L * (r_h + l) * _u_f_weighted(slope, 1, 0, 0)
    if "rotary_inertia" in on:  # J_L turns at Om + the slope rate
        T += P["J_L"] * (Om * slope_rate + Om**2 / 2 * one)
    return T


def hub_gravity(P: dict, on: set, w: Field) -> Sum:
    """V of gravity along -Y inertial on the rotated beam, tip mass and inside part (replaces the
    transverse g w of the model without the hub: at theta = 0, C = 1 and S = 0 it is that)."""
    g, rho_A, l0 = P["g"], P["rho_A"], P["l0"]
    one = scalar(1)
    inner_radius = r_h - (l0 - l)
    V = g * C * rho_A * l * w.integral()
    V += g * S * (rho_A * l * (r_h + l / 2) + rho_A * (r_h**2 - inner_radius**2) / 2) * one
    slope = w.d_eta()
    if "axial_stress" in on:  # - g sin(theta) rho_A l ∫ u_f d eta
        V += -g * S * rho_A * l * _u_f_weighted(slope, 1, -1, 0)
    if "tip_mass" in on:
        M_L = P["M_L"]
        V += g * C * M_L * w.at_tip() + g * S * M_L * (r_h + l) * one
        if "axial_stress" in on:
            V += -g * S * M_L * _u_f_weighted(slope, 1, 0, 0)
    return V


def tip_along(P: dict, on: set, w: Field) -> Sum:
    """The tip's hub-frame coordinate along the beam, r_h + l - u_f(l) (u_f with axial_stress)."""
    x = (r_h + l) * scalar(1)
    if "axial_stress" in on:
        x += -_u_f_weighted(w.d_eta(), 1, 0, 0)
    return x
