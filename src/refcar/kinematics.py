"""3-D kinematics of a double-wishbone, pushrod-rocker axle (reference implementation).

One corner (the left one; the right corner is its mirror image in the car's centre plane) is a
double wishbone (lower and upper A-arm, each turning about its inboard pivot axis), a rigid upright
(lower and upper ball joint, tie-rod outer joint, wheel centre, spin axis), a tie rod to the
steering rack (front) or to a fixed chassis point (rear toe link), a pushrod from the upright or the
lower wishbone to a rocker turning on a fixed axis, a corner damper from the rocker to the chassis,
a torsion bar (= the rocker's rotation) and a drop link from the rocker to the arm of a transverse
anti-roll bar. A heave spring and a heave damper link the left and right rockers.

Generalised coordinates of one corner, ``q = [a_lower, a_upper, phi_upright, a_rocker, b_arb]`` [rad]:
the wishbone angles about their pivot axes, the upright's rotation about its kingpin axis (after the
minimal rotation that carries the design kingpin direction onto the current one), the rocker angle
and the ARB arm angle. Five closure equations (all in [m]): kingpin length, tie-rod length, pushrod
length, drop-link length and the prescribed wheel-centre height ``z_wc = z_wc_design + z``. They are
solved by Newton's method with continuation from the design position (q = 0).

Motion ratios (virtual work, thesis chapter 6) are computed with EXACT derivatives by the implicit-
function theorem: at a converged pose, ``J dq/dz = -dr/dz`` and ``ds/dz = grad_q(s) . dq/dz``; the
Jacobians come from CasADi's algorithmic differentiation of the same expressions that
:func:`build_axle_function` generates as C for the sweep FMU (``refcar/fmus/suspension``).

Coordinate system: x rearward, y to the right, z up, origin on the ground below the front axle
centre; SI units ([m], [rad]) everywhere inside.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from functools import lru_cache

import casadi as ca
import numpy as np

from carparam.errors import StageError, VehicleParameterError

__all__ = [
    "CornerHardpoints",
    "SweepRange",
    "AxleKinematics",
    "AxleModel",
    "AxlePose",
    "KinematicsError",
    "AssemblyError",
    "ToggleError",
    "BranchFlipError",
    "DEFAULTS",
    "POINT_NAMES",
    "AXIS_NAMES",
    "PARAM_LAYOUT",
    "point_start",
    "N_PARAM",
    "N_Q",
    "OUTPUT_NAMES",
    "corner_parameter_vector",
    "mirror_parameter_vector",
    "build_axle_function",
    "read_kinematics_xml",
    "vehicle_kinematics",
    "parse_kinematics_xml",
]

#: Solver and checking defaults of the kinematic closure (one place).
DEFAULTS = {
    "newton_tol_m": 1e-12,  # residual norm for convergence [m]
    "newton_max_iter": 30,
    "max_step_m": 0.002,  # continuation step in wheel travel [m]
    "max_step_rack_m": 0.004,  # continuation step in rack travel [m]
    "cond_max": 1e3,  # Jacobian condition number above which the linkage is near toggle
    "max_bisections": 8,
}

N_Q = 5
Q_NAMES = ("a_lower_rad", "a_upper_rad", "phi_upright_rad", "a_rocker_rad", "b_arb_rad")

#: Hardpoints of a corner (left side, car frame) in parameter-vector order.
POINT_NAMES = (
    "lower_front_pivot",
    "lower_rear_pivot",
    "upper_front_pivot",
    "upper_rear_pivot",
    "lower_ball_joint",
    "upper_ball_joint",
    "tie_rod_outer",
    "tie_rod_inner",
    "wheel_centre",
    "spin_axis_inner",
    "pushrod_outer",
    "pushrod_inner",
    "rocker_pivot",
    "damper_rocker",
    "damper_chassis",
    "heave_spring_rocker",
    "heave_damper_rocker",
    "drop_link_rocker",
    "arb_arm_end",
    "arb_pivot",
)
#: Direction vectors (normalised on use).
AXIS_NAMES = ("rocker_axis", "arb_axis")


def _layout() -> tuple[dict[str, slice | int], int]:
    lay: dict[str, slice | int] = {}
    k = 0
    for n in POINT_NAMES + AXIS_NAMES:
        lay[n] = slice(k, k + 3)
        k += 3
    lay["rack_axis"] = slice(k, k + 3)  # physical rack direction: NOT mirrored for the right side
    k += 3
    for n in ("pushrod_on_upright", "pushrod_length", "tie_rod_length", "drop_link_length"):
        lay[n] = k
        k += 1
    return lay, k


PARAM_LAYOUT, N_PARAM = _layout()


def point_start(name: str) -> int:
    """Index of the x component of point or axis ``name`` (three entries x, y, z) in the parameter vector."""
    entry = PARAM_LAYOUT[name]
    if not isinstance(entry, slice):
        raise KeyError(f"{name!r} is a scalar of the parameter vector; expected a point or axis")
    return entry.start


#: Axle outputs of :func:`build_axle_function` (``y``), in order.
OUTPUT_NAMES = (
    "z_wheel_left",
    "z_wheel_right",
    "y_wheel_left",
    "y_wheel_right",
    "damper_compression_left",
    "damper_compression_right",
    "rocker_angle_left",
    "rocker_angle_right",
    "heave_spring_compression",
    "heave_damper_compression",
    "arb_twist",
    "roll_angle",
    "steer_angle_left",
    "steer_angle_right",
    "camber_left",
    "camber_right",
)


class KinematicsError(StageError):
    """The linkage cannot be solved; ``axle``, ``corner`` and ``travel`` say where."""

    def __init__(self, message: str, *, axle: str = "", corner: str = "", travel: dict | None = None):
        self.axle, self.corner, self.travel = axle, corner, dict(travel or {})
        super().__init__(message)


class AssemblyError(KinematicsError, VehicleParameterError):
    """The hardpoints (and link lengths) do not assemble at the design position."""

    def __init__(self, message: str, *, axle: str = "", corner: str = "", loop: str = ""):
        self.loop = loop
        self.axle, self.corner, self.travel = axle, corner, {}
        VehicleParameterError.__init__(self, message)


class ToggleError(KinematicsError):
    """The Jacobian became (nearly) singular: a link at toggle (dead centre)."""


class BranchFlipError(KinematicsError):
    """The solution jumped to another assembly branch (a chirality sign changed)."""


# --------------------------------------------------------------------------------------- data
Vec = tuple[float, float, float]


@dataclass(frozen=True)
class CornerHardpoints:
    """Hardpoints of the LEFT corner of an axle in the car frame [m] (right = mirror image).

    Every point field is an ``(x, y, z)`` tuple [m]; ``rocker_axis``, ``arb_axis`` and
    ``rack_axis`` are direction vectors [-] (``rack_axis`` is the direction the rack moves for a
    positive rack travel, the same for both sides; ``(0, 0, 0)`` for a fixed toe link).
    ``pushrod_on`` is ``"upright"`` or ``"lower_wishbone"``. Link lengths [m] default (``None``)
    to the design distances; giving one (e.g. a pushrod adjusted for ride height) makes the design
    position an assembly problem of its own.
    """

    lower_front_pivot: Vec
    lower_rear_pivot: Vec
    upper_front_pivot: Vec
    upper_rear_pivot: Vec
    lower_ball_joint: Vec
    upper_ball_joint: Vec
    tie_rod_outer: Vec
    tie_rod_inner: Vec
    wheel_centre: Vec
    spin_axis_inner: Vec
    pushrod_outer: Vec
    pushrod_inner: Vec
    rocker_pivot: Vec
    damper_rocker: Vec
    damper_chassis: Vec
    heave_spring_rocker: Vec
    heave_damper_rocker: Vec
    drop_link_rocker: Vec
    arb_arm_end: Vec
    arb_pivot: Vec
    rocker_axis: Vec
    arb_axis: Vec = (0.0, 1.0, 0.0)
    rack_axis: Vec = (0.0, 1.0, 0.0)
    pushrod_on: str = "upright"
    pushrod_length_m: float | None = None
    tie_rod_length_m: float | None = None
    drop_link_length_m: float | None = None

    def __post_init__(self):
        problems = []
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in POINT_NAMES + AXIS_NAMES + ("rack_axis",):
                if len(v) != 3 or not all(math.isfinite(float(c)) for c in v):
                    problems.append(f"{f.name} = {v!r}; expected 3 finite coordinates [m]")
        if self.pushrod_on not in ("upright", "lower_wishbone"):
            problems.append(f"pushrod_on = {self.pushrod_on!r}; expected 'upright' or 'lower_wishbone'")
        for name in ("pushrod_length_m", "tie_rod_length_m", "drop_link_length_m"):
            v = getattr(self, name)
            if v is not None and not (v > 0):
                problems.append(f"{name} = {v!r}; expected > 0 m")
        if problems:
            raise VehicleParameterError(problems)


@dataclass(frozen=True)
class SweepRange:
    """Ranges of the suspension sweep experiments of one axle.

    Attributes
    ----------
    wheel_travel_min_m, wheel_travel_max_m : float
        Full rebound and full bump wheel-centre travel [m].
    rack_travel_min_m, rack_travel_max_m : float
        Rack travel range [m] (0, 0 at the rear).
    steer_steps : int
        Number of discrete rack travels (1 at the rear).
    opposite_steps : int
        Number of discrete opposite-wheel positions.
    ramp_points : int
        Samples along one ramp.
    """

    wheel_travel_min_m: float = -0.030
    wheel_travel_max_m: float = 0.030
    rack_travel_min_m: float = 0.0
    rack_travel_max_m: float = 0.0
    steer_steps: int = 1
    opposite_steps: int = 5
    ramp_points: int = 61

    def __post_init__(self):
        if not self.wheel_travel_min_m < 0.0 < self.wheel_travel_max_m:
            raise VehicleParameterError(
                f"sweep wheel travel [{self.wheel_travel_min_m}, {self.wheel_travel_max_m}] m; expected min < 0 < max"
            )
        if self.rack_travel_min_m > self.rack_travel_max_m:
            raise VehicleParameterError(
                f"sweep rack travel [{self.rack_travel_min_m}, {self.rack_travel_max_m}] m; expected min <= max"
            )
        for name in ("steer_steps", "opposite_steps", "ramp_points"):
            if getattr(self, name) < 1:
                raise VehicleParameterError(f"sweep {name} = {getattr(self, name)}; expected >= 1")


@dataclass(frozen=True)
class AxleKinematics:
    """One axle: name, left-corner hardpoints and sweep ranges."""

    name: str
    left: CornerHardpoints
    sweep: SweepRange = field(default_factory=SweepRange)

    @property
    def track_m(self) -> float:
        """Design track = 2 |y| of the wheel centre [m]."""
        return 2.0 * abs(self.left.wheel_centre[1])


# ------------------------------------------------------------------------- parameter vectors
def corner_parameter_vector(hp: CornerHardpoints) -> np.ndarray:
    """Pack a corner's hardpoints into the parameter vector of the generated functions [m]."""
    p = np.zeros(N_PARAM)
    for n in POINT_NAMES:
        p[PARAM_LAYOUT[n]] = getattr(hp, n)
    for n in AXIS_NAMES + ("rack_axis",):
        v = np.asarray(getattr(hp, n), float)
        nrm = np.linalg.norm(v)
        if n != "rack_axis" and nrm == 0.0:
            raise VehicleParameterError(f"{n} = {tuple(v)}; expected a non-zero direction")
        p[PARAM_LAYOUT[n]] = v / nrm if nrm > 0 else v
    p[PARAM_LAYOUT["pushrod_on_upright"]] = 1.0 if hp.pushrod_on == "upright" else 0.0
    po = hp.pushrod_outer
    p[PARAM_LAYOUT["pushrod_length"]] = hp.pushrod_length_m or _dist(po, hp.pushrod_inner)
    p[PARAM_LAYOUT["tie_rod_length"]] = hp.tie_rod_length_m or _dist(hp.tie_rod_outer, hp.tie_rod_inner)
    p[PARAM_LAYOUT["drop_link_length"]] = hp.drop_link_length_m or _dist(hp.drop_link_rocker, hp.arb_arm_end)
    return p


def mirror_parameter_vector(p: np.ndarray) -> np.ndarray:
    """Mirror a corner's parameter vector in the centre plane (y -> -y), rack axis kept."""
    m = np.array(p, float)
    for n in POINT_NAMES + AXIS_NAMES:
        m[point_start(n) + 1] *= -1.0
    return m


def _dist(a, b) -> float:
    return float(np.linalg.norm(np.subtract(a, b)))


# ------------------------------------------------------------------------ symbolic model
def _rot(v, k, a):
    """Rodrigues: rotate vector v about unit axis k by angle a."""
    return v * ca.cos(a) + ca.cross(k, v) * ca.sin(a) + k * ca.dot(k, v) * (1 - ca.cos(a))


def _unit(v):
    return v / ca.sqrt(ca.dot(v, v))


def _skew(c):
    return ca.vertcat(ca.horzcat(0, -c[2], c[1]), ca.horzcat(c[2], 0, -c[0]), ca.horzcat(-c[1], c[0], 0))


def _corner(q, p, z, u):
    """Residual, pose points and corner outputs of one corner (symbolic)."""
    P = {n: p[PARAM_LAYOUT[n]] for n in POINT_NAMES + AXIS_NAMES + ("rack_axis",)}
    w = p[PARAM_LAYOUT["pushrod_on_upright"]]
    L_pr, L_tr, L_dl = (p[PARAM_LAYOUT[n]] for n in ("pushrod_length", "tie_rod_length", "drop_link_length"))
    a_l, a_u, phi, a_r, b = q[0], q[1], q[2], q[3], q[4]
    k_l = _unit(P["lower_rear_pivot"] - P["lower_front_pivot"])
    k_u = _unit(P["upper_rear_pivot"] - P["upper_front_pivot"])
    lbj = P["lower_front_pivot"] + _rot(P["lower_ball_joint"] - P["lower_front_pivot"], k_l, a_l)
    pro_lw = P["lower_front_pivot"] + _rot(P["pushrod_outer"] - P["lower_front_pivot"], k_l, a_l)
    ubj = P["upper_front_pivot"] + _rot(P["upper_ball_joint"] - P["upper_front_pivot"], k_u, a_u)
    d0 = P["upper_ball_joint"] - P["lower_ball_joint"]
    L_kp = ca.sqrt(ca.dot(d0, d0))
    e0 = d0 / L_kp
    e = _unit(ubj - lbj)
    c = ca.cross(e0, e)
    C = _skew(c)
    R0 = ca.DM.eye(3) + C + ca.mtimes(C, C) / (1 + ca.dot(e0, e))

    def upright(name):
        v = ca.mtimes(R0, P[name] - P["lower_ball_joint"])
        return lbj + _rot(v, e, phi)

    tro, wc, wsa, pro_up = (upright(n) for n in ("tie_rod_outer", "wheel_centre", "spin_axis_inner", "pushrod_outer"))
    pro = w * pro_up + (1 - w) * pro_lw
    k_r = _unit(P["rocker_axis"])
    R = P["rocker_pivot"]

    def rocker(name):
        return R + _rot(P[name] - R, k_r, a_r)

    pri, dr, hsr, hdr, dlr = (
        rocker(n)
        for n in ("pushrod_inner", "damper_rocker", "heave_spring_rocker", "heave_damper_rocker", "drop_link_rocker")
    )
    k_a = _unit(P["arb_axis"])
    ae = P["arb_pivot"] + _rot(P["arb_arm_end"] - P["arb_pivot"], k_a, b)
    tri = P["tie_rod_inner"] + u * P["rack_axis"]

    def closure(a, bb, L):
        d = a - bb
        return (ca.dot(d, d) - L * L) / (2 * L)

    r = ca.vertcat(
        closure(ubj, lbj, L_kp),
        closure(tro, tri, L_tr),
        closure(pro, pri, L_pr),
        closure(ae, dlr, L_dl),
        wc[2] - (P["wheel_centre"][2] + z),
    )
    L_d0 = ca.norm_2(P["damper_rocker"] - P["damper_chassis"])
    comp_d = L_d0 - ca.norm_2(dr - P["damper_chassis"])
    ax = wc - wsa
    ax0 = P["wheel_centre"] - P["spin_axis_inner"]
    sg = ca.sign(ax0[1])
    steer = ca.atan2(-ax[0] * sg, ax[1] * sg) - ca.atan2(-ax0[0] * sg, ax0[1] * sg)
    camber = -ca.asin(ax[2] / ca.norm_2(ax)) + ca.asin(ax0[2] / ca.norm_2(ax0))
    # chirality indicators: upright block determinant, pushrod and drop-link transmission
    J = ca.jacobian(r, q)
    blk = J[ca.Slice(0, 2), :3]
    blk = ca.vertcat(blk, J[4, :3])
    chir = ca.vertcat(ca.det(blk), J[2, 3], J[3, 4])
    return dict(
        r=r,
        J=J,
        wc=wc,
        comp_d=comp_d,
        a_r=a_r,
        b=b,
        hsr=hsr,
        hdr=hdr,
        steer=steer,
        camber=camber,
        chir=chir,
        pts=dict(lbj=lbj, ubj=ubj, tro=tro, tri=tri, wc=wc, pro=pro, pri=pri, dr=dr, hsr=hsr, hdr=hdr, dlr=dlr, ae=ae),
    )


@lru_cache(maxsize=1)
def build_axle_function() -> ca.Function:
    """CasADi function of one axle: residuals, Jacobians, outputs and output Jacobians.

    ``axle(qL[5], qR[5], pL[N], pR[N], zL, zR, u) -> (rL, rR, JL, JR, rzL, rzR, ruL, ruR, y, YL, YR,
    chirL, chirR)``; ``y`` holds :data:`OUTPUT_NAMES`, ``YL = dy/dqL``, ``YR = dy/dqR``. The right
    corner is evaluated with the mirrored parameter vector; its rocker angle is reported with its
    sign flipped so that the two sides read alike in symmetric motion.
    """
    qL, qR = ca.SX.sym("qL", N_Q), ca.SX.sym("qR", N_Q)
    pL, pR = ca.SX.sym("pL", N_PARAM), ca.SX.sym("pR", N_PARAM)
    zL, zR, u = ca.SX.sym("zL"), ca.SX.sym("zR"), ca.SX.sym("u")
    cl, cr = _corner(qL, pL, zL, u), _corner(qR, pR, zR, u)
    hs0 = ca.norm_2(pL[PARAM_LAYOUT["heave_spring_rocker"]] - pR[PARAM_LAYOUT["heave_spring_rocker"]])
    hd0 = ca.norm_2(pL[PARAM_LAYOUT["heave_damper_rocker"]] - pR[PARAM_LAYOUT["heave_damper_rocker"]])
    y = ca.vertcat(
        cl["wc"][2] - pL[point_start("wheel_centre") + 2],
        cr["wc"][2] - pR[point_start("wheel_centre") + 2],
        cl["wc"][1],
        cr["wc"][1],
        cl["comp_d"],
        cr["comp_d"],
        cl["a_r"],
        -cr["a_r"],
        hs0 - ca.norm_2(cl["hsr"] - cr["hsr"]),
        hd0 - ca.norm_2(cl["hdr"] - cr["hdr"]),
        cl["b"] + cr["b"],
        (cl["wc"][2] - cr["wc"][2]) / (cl["wc"][1] - cr["wc"][1]),
        cl["steer"],
        cr["steer"],
        cl["camber"],
        cr["camber"],
    )
    out = [
        cl["r"],
        cr["r"],
        cl["J"],
        cr["J"],
        ca.jacobian(cl["r"], zL),
        ca.jacobian(cr["r"], zR),
        ca.jacobian(cl["r"], u),
        ca.jacobian(cr["r"], u),
        y,
        ca.jacobian(y, qL),
        ca.jacobian(y, qR),
        cl["chir"],
        cr["chir"],
    ]
    names_out = ["rL", "rR", "JL", "JR", "rzL", "rzR", "ruL", "ruR", "y", "YL", "YR", "chirL", "chirR"]
    return ca.Function(
        "susp_axle", [qL, qR, pL, pR, zL, zR, u], out, ["qL", "qR", "pL", "pR", "zL", "zR", "u"], names_out
    )


@lru_cache(maxsize=1)
def _corner_points_function() -> ca.Function:
    q, p, z, u = ca.SX.sym("q", N_Q), ca.SX.sym("p", N_PARAM), ca.SX.sym("z"), ca.SX.sym("u")
    c = _corner(q, p, z, u)
    names = list(c["pts"])
    return ca.Function("corner_points", [q, p, z, u], [c["pts"][n] for n in names], ["q", "p", "z", "u"], names)


# ------------------------------------------------------------------------- numeric solver
@dataclass(frozen=True)
class AxlePose:
    """A solved pose of an axle: coordinates, outputs and exact motion ratios.

    ``outputs`` maps :data:`OUTPUT_NAMES` and the motion ratios ``mr_damper_left``,
    ``mr_damper_right``, ``mr_torsion_left``, ``mr_torsion_right`` [m/rad], ``mr_heave_spring``,
    ``mr_heave_damper``, ``mr_arb`` [-] and ``cond_left``/``cond_right`` (Jacobian condition
    numbers) to floats (SI units).
    """

    q_left: np.ndarray
    q_right: np.ndarray
    outputs: dict


def motion_ratios(res: dict) -> dict:
    """Exact motion ratios from one evaluation of :func:`build_axle_function` (numpy).

    Implicit-function theorem: ``dq/dz = -J^-1 dr/dz`` for each corner, then each output's
    derivative along the own-wheel, heave (dz_L = dz_R) and roll (dz_L = -dz_R = 1/2 per unit of
    z_L - z_R) directions. Element displacements are compressions, so MRs are positive in bump.
    """
    JL, JR = np.asarray(res["JL"]), np.asarray(res["JR"])
    dqL = -np.linalg.solve(JL, np.asarray(res["rzL"]).ravel())
    dqR = -np.linalg.solve(JR, np.asarray(res["rzR"]).ravel())
    YL, YR = np.asarray(res["YL"]), np.asarray(res["YR"])
    dyL, dyR = YL @ dqL, YR @ dqR
    ix = {n: i for i, n in enumerate(OUTPUT_NAMES)}
    heave = dyL + dyR
    roll = 0.5 * (dyL - dyR)
    return _mr_from_derivatives(dyL, dyR, heave, roll, ix, JL, JR)


def _mr_from_derivatives(dyL, dyR, heave, roll, ix, JL, JR):
    return {
        "mr_damper_left": 1.0 / dyL[ix["damper_compression_left"]],
        "mr_damper_right": 1.0 / dyR[ix["damper_compression_right"]],
        "mr_torsion_left": 1.0 / dyL[ix["rocker_angle_left"]],
        "mr_torsion_right": 1.0 / dyR[ix["rocker_angle_right"]],
        "mr_heave_spring": 2.0 / heave[ix["heave_spring_compression"]],
        "mr_heave_damper": 2.0 / heave[ix["heave_damper_compression"]],
        "_roll_dtheta_car": roll[ix["roll_angle"]],
        "_roll_dtheta_arb": roll[ix["arb_twist"]],
        "cond_left": float(np.linalg.cond(JL, 1)),
        "cond_right": float(np.linalg.cond(JR, 1)),
    }


class AxleModel:
    """Numeric closure of one axle (Python reference of the sweep FMU).

    Parameters
    ----------
    axle : AxleKinematics
        Hardpoints and sweep ranges.
    options : dict, optional
        Overrides of :data:`DEFAULTS`.

    Raises
    ------
    AssemblyError
        The linkage does not close at the design position (names the loop).
    """

    LOOPS = ("kingpin (upper/lower wishbone)", "tie rod", "pushrod", "drop link", "wheel-centre height")
    CHIRALITY = ("upright (wishbones/tie rod)", "pushrod-rocker", "drop link-ARB arm")

    def __init__(self, axle: AxleKinematics, *, options: dict | None = None):
        unknown = set(options or {}) - set(DEFAULTS)
        if unknown:
            raise TypeError(f"unknown kinematics option(s) {sorted(unknown)}; expected some of {sorted(DEFAULTS)}")
        self.opts = {**DEFAULTS, **(options or {})}
        self.axle = axle
        self.pL = corner_parameter_vector(axle.left)
        self.pR = mirror_parameter_vector(self.pL)
        self.track_m = axle.track_m
        self._f = build_axle_function()
        self.q0L, self.q0R = self._assemble()
        res = self._eval(self.q0L, self.q0R, 0.0, 0.0, 0.0)
        self.chir0L = np.sign(np.asarray(res["chirL"]).ravel())
        self.chir0R = np.sign(np.asarray(res["chirR"]).ravel())

    # -- evaluation
    def _eval(self, qL, qR, zL, zR, u) -> dict:
        out = self._f(qL, qR, self.pL, self.pR, zL, zR, u)
        return {k: np.asarray(v) for k, v in zip(self._f.name_out(), out)}

    def _assemble(self):
        """Newton from q = 0 at zero travel; AssemblyError naming the worst loop on failure."""
        qL, qR = np.zeros(N_Q), np.zeros(N_Q)
        res = self._eval(qL, qR, 0.0, 0.0, 0.0)
        for _ in range(self.opts["newton_max_iter"] * 2):
            rL, rR = res["rL"].ravel(), res["rR"].ravel()
            if max(np.abs(rL).max(), np.abs(rR).max()) < self.opts["newton_tol_m"] * 10:
                return qL, qR
            try:
                qL = qL - _damped(res["JL"], rL)
                qR = qR - _damped(res["JR"], rR)
            except np.linalg.LinAlgError:
                break
            res = self._eval(qL, qR, 0.0, 0.0, 0.0)
        rL = res["rL"].ravel()
        k = int(np.argmax(np.abs(rL)))
        lengths = {
            1: ("tie_rod_length", "tie_rod_length_m"),
            2: ("pushrod_length", "pushrod_length_m"),
            3: ("drop_link_length", "drop_link_length_m"),
        }
        detail = ""
        if k in lengths:
            detail = f" ({lengths[k][1]} = {self.pL[PARAM_LAYOUT[lengths[k][0]]]:.4f} m)"
        raise AssemblyError(
            f"{self.axle.name} axle, left corner: cannot assemble at design position: {self.LOOPS[k]} loop "
            f"does not close (residual {rL[k]:.4g} m){detail}; expected a link length the hardpoints can reach",
            axle=self.axle.name,
            corner="left",
            loop=self.LOOPS[k].split(" ")[0],
        )

    def _step(self, qL, qR, zL, zR, u):
        """Newton at fixed inputs from (qL, qR); returns (qL, qR, res) or None if not converged."""
        res = self._eval(qL, qR, zL, zR, u)
        for _ in range(self.opts["newton_max_iter"]):
            rL, rR = res["rL"].ravel(), res["rR"].ravel()
            if max(np.abs(rL).max(), np.abs(rR).max()) < self.opts["newton_tol_m"]:
                return qL, qR, res
            try:
                qL = qL - np.linalg.solve(res["JL"], rL)
                qR = qR - np.linalg.solve(res["JR"], rR)
            except np.linalg.LinAlgError:
                return None
            if not (np.all(np.isfinite(qL)) and np.all(np.isfinite(qR))):
                return None
            res = self._eval(qL, qR, zL, zR, u)
        rL, rR = res["rL"].ravel(), res["rR"].ravel()
        if max(np.abs(rL).max(), np.abs(rR).max()) < 1e3 * self.opts["newton_tol_m"]:
            return qL, qR, res
        return None

    def _check(self, res, zL, zR, u):
        travel = {"z_left_m": float(zL), "z_right_m": float(zR), "rack_m": float(u)}
        where = f"z_left = {zL * 1e3:.2f} mm, z_right = {zR * 1e3:.2f} mm, rack = {u * 1e3:.2f} mm"
        for side, J, chir, chir0 in (
            ("left", res["JL"], res["chirL"], self.chir0L),
            ("right", res["JR"], res["chirR"], self.chir0R),
        ):
            cond = np.linalg.cond(J, 1)
            if not np.isfinite(cond) or cond > self.opts["cond_max"]:
                raise ToggleError(
                    f"{self.axle.name} axle, {side} corner: linkage near toggle at {where} (Jacobian condition "
                    f"number {cond:.3g} > cond_max {self.opts['cond_max']:.3g}); expected a sweep range "
                    "clear of dead centre",
                    axle=self.axle.name,
                    corner=side,
                    travel=travel,
                )
            flips = np.sign(np.asarray(chir).ravel()) != chir0
            if flips.any():
                loop = self.CHIRALITY[int(np.argmax(flips))]
                raise BranchFlipError(
                    f"{self.axle.name} axle, {side} corner: assembly branch flipped ({loop} chirality changed "
                    f"sign) at {where}; expected the design branch throughout the sweep",
                    axle=self.axle.name,
                    corner=side,
                    travel=travel,
                )

    def solve_path(self, z_left_m, z_right_m, rack_m) -> dict:
        """Solve along a path of inputs with continuation from the design position.

        Parameters
        ----------
        z_left_m, z_right_m : array_like
            Wheel-centre travels of the left and right wheel [m] (positive in bump).
        rack_m : array_like
            Rack travel [m] (ignored by a corner with a fixed toe link).

        Returns
        -------
        dict of numpy.ndarray
            The inputs and every output of :attr:`AxlePose.outputs`, one value per path point.

        Raises
        ------
        ToggleError, BranchFlipError, StageError
            Near-singular Jacobian, chirality change, or no convergence (names the travel).
        """
        zl, zr, uu = np.broadcast_arrays(*(np.atleast_1d(np.asarray(a, float)) for a in (z_left_m, z_right_m, rack_m)))
        qL, qR = self.q0L.copy(), self.q0R.copy()
        cur = np.zeros(3)
        rows = []
        for target in np.column_stack([zl, zr, uu]):
            qL, qR, res = self._continue(qL, qR, cur, target)
            cur = target
            rows.append(self._outputs(res, *target))
        return {k: np.array([r[k] for r in rows]) for k in rows[0]} | {
            "z_left_input": zl,
            "z_right_input": zr,
            "rack_travel": uu,
        }

    def solve(self, z_left_m: float, z_right_m: float, rack_m: float = 0.0) -> AxlePose:
        """Solve one pose (continuation from design); see :meth:`solve_path`."""
        qL, qR, res = self._continue(
            self.q0L.copy(), self.q0R.copy(), np.zeros(3), np.array([z_left_m, z_right_m, rack_m], float)
        )
        return AxlePose(qL, qR, self._outputs(res, z_left_m, z_right_m, rack_m))

    def _continue(self, qL, qR, start, target):
        span = np.abs(target - start)
        n = int(
            max(
                1,
                np.ceil(
                    max(
                        span[0] / self.opts["max_step_m"],
                        span[1] / self.opts["max_step_m"],
                        span[2] / self.opts["max_step_rack_m"],
                    )
                ),
            )
        )
        res = None
        prev = start
        for k in range(1, n + 1):
            pt = start + (target - start) * k / n
            qL, qR, res = self._substep(qL, qR, prev, pt, 0)
            prev = pt
        if res is None:
            res = self._eval(qL, qR, *target)
            self._check(res, *target)
        return qL, qR, res

    def _substep(self, qL, qR, a, b, depth):
        sol = self._step(qL, qR, *b)
        if sol is None:
            if depth >= self.opts["max_bisections"]:
                zl, zr, u = b
                raise ToggleError(
                    f"{self.axle.name} axle: Newton did not converge at z_left = {zl * 1e3:.2f} mm, "
                    f"z_right = {zr * 1e3:.2f} mm, rack = {u * 1e3:.2f} mm (linkage at or past toggle?)",
                    axle=self.axle.name,
                    travel={"z_left_m": zl, "z_right_m": zr, "rack_m": u},
                )
            mid = 0.5 * (a + b)
            qL, qR, _ = self._substep(qL, qR, a, mid, depth + 1)
            return self._substep(qL, qR, mid, b, depth + 1)
        self._check(sol[2], *b)
        return sol

    def _outputs(self, res, zL, zR, u) -> dict:
        y = res["y"].ravel()
        out = {n: float(v) for n, v in zip(OUTPUT_NAMES, y)}
        mr = motion_ratios(res)
        out.update({k: float(v) for k, v in mr.items() if not k.startswith("_")})
        out["mr_arb"] = float(self.track_m * mr["_roll_dtheta_car"] / mr["_roll_dtheta_arb"])
        out["z_avg"] = 0.5 * (out["z_wheel_left"] + out["z_wheel_right"])
        out["dz"] = out["z_wheel_left"] - out["z_wheel_right"]
        out["steer_angle"] = 0.5 * (out["steer_angle_left"] + out["steer_angle_right"])
        return out

    def corner_points(self, q: np.ndarray, side: str = "left", z: float = 0.0, u: float = 0.0) -> dict:
        """Positions [m] of the moving points of a corner at coordinates ``q``."""
        p = self.pL if side == "left" else self.pR
        f = _corner_points_function()
        return {n: np.asarray(v).ravel() for n, v in zip(f.name_out(), f(q, p, z, u))}


def _damped(J, r, lam=1e-9):
    """Levenberg-Marquardt step (J^T J + lam I)^-1 J^T r (robust at assembly)."""
    J = np.asarray(J)
    return np.linalg.solve(J.T @ J + lam * np.eye(J.shape[1]), J.T @ r)


# ------------------------------------------------------------------------------- XML reader
_LEN_UNITS = {"m": 1.0, "mm": 1e-3}


def parse_kinematics_xml(text: str, path=None) -> dict[str, AxleKinematics]:
    """Parse a ``<kinematics>`` element (or a document holding one) into axles.

    See ``docs/suspension.md`` for the element. Every problem is collected and raised once.

    Raises
    ------
    VehicleParameterError
        Missing point / axis, unknown unit, bad number (with line numbers where known).
    """
    import defusedxml.ElementTree as ET

    root = ET.fromstring(text)
    kin = root if root.tag == "kinematics" else root.find(".//kinematics")
    if kin is None:
        raise VehicleParameterError("no <kinematics> element; expected one with <axle> children", path)
    problems, axles = [], {}
    for ax in kin.findall("axle"):
        name = ax.get("name", "?")
        unit = ax.get("unit", "m")
        if unit not in _LEN_UNITS:
            problems.append(f"<axle name={name!r}> unit = {unit!r}; expected one of {sorted(_LEN_UNITS)}")
            continue
        f = _LEN_UNITS[unit]
        vals: dict = {}
        for el in ax:
            nm = el.get("name")
            try:
                if el.tag == "point":
                    vals[nm] = tuple(float(el.get(c)) * f for c in "xyz")
                elif el.tag == "axis":
                    vals[nm] = tuple(float(el.get(c)) for c in "xyz")
                elif el.tag == "link" and el.get("length") is not None:
                    vals[f"{nm}_length_m"] = float(el.get("length")) * f
            except (TypeError, ValueError):
                problems.append(f"<axle name={name!r}> <{el.tag} name={nm!r}>: {dict(el.attrib)}; expected numbers")
        missing = [n for n in POINT_NAMES + ("rocker_axis",) if n not in vals]
        if missing:
            problems.append(f"<axle name={name!r}> missing {', '.join(missing)}; expected every point of a corner")
            continue
        sw = ax.find("sweep")
        sweep = SweepRange()
        if sw is not None:
            try:
                sweep = SweepRange(
                    wheel_travel_min_m=float(sw.get("wheel_travel_min", "-30")) * f,
                    wheel_travel_max_m=float(sw.get("wheel_travel_max", "30")) * f,
                    rack_travel_min_m=float(sw.get("rack_travel_min", "0")) * f,
                    rack_travel_max_m=float(sw.get("rack_travel_max", "0")) * f,
                    steer_steps=int(sw.get("steer_steps", "1")),
                    opposite_steps=int(sw.get("opposite_steps", "5")),
                    ramp_points=int(sw.get("ramp_points", "61")),
                )
            except (ValueError, VehicleParameterError) as exc:
                problems.append(f"<axle name={name!r}> <sweep>: {exc}")
                continue
        kw = {k: v for k, v in vals.items() if k in {fl.name for fl in fields(CornerHardpoints)}}
        kw["pushrod_on"] = ax.get("pushrod_on", "upright")
        try:
            axles[name] = AxleKinematics(name, CornerHardpoints(**kw), sweep)
        except VehicleParameterError as exc:
            problems += [f"<axle name={name!r}> {p}" for p in exc.problems]
    if problems:
        raise VehicleParameterError(problems, path)
    return axles


def read_kinematics_xml(path) -> dict[str, AxleKinematics]:
    """Read the ``<kinematics>`` element of a vehicle XML file; see :func:`parse_kinematics_xml`."""
    from pathlib import Path

    return parse_kinematics_xml(Path(path).read_text(encoding="utf-8"), path)


def vehicle_kinematics(vehicle) -> dict[str, AxleKinematics]:
    """The axles of a car's ``<kinematics>``, read as its vehicle mapping's group ``kinematics``.

    Through the group (not the file) so that a build reading it records the element it baked in
    (``refcar.build``), not the whole XML.
    """
    import xml.etree.ElementTree as ET

    return parse_kinematics_xml(ET.tostring(vehicle.group("kinematics"), encoding="unicode"), vehicle.path)


def to_xml(axles: dict[str, AxleKinematics], indent: str = "  ") -> str:
    """Render axles as a ``<kinematics>`` element (hardpoints in mm, left corner)."""
    lines = [f"{indent}<kinematics>"]
    for name, ax in axles.items():
        hp, sw = ax.left, ax.sweep
        lines.append(f'{indent * 2}<axle name="{name}" unit="mm" side="left" pushrod_on="{hp.pushrod_on}">')
        for n in POINT_NAMES:
            x, y, z = (1e3 * c for c in getattr(hp, n))
            lines.append(f'{indent * 3}<point name="{n}" x="{x:.1f}" y="{y:.1f}" z="{z:.1f}"/>')
        for n in AXIS_NAMES + ("rack_axis",):
            x, y, z = getattr(hp, n)
            lines.append(f'{indent * 3}<axis name="{n}" x="{x:g}" y="{y:g}" z="{z:g}"/>')
        for n in ("pushrod", "tie_rod", "drop_link"):
            v = getattr(hp, f"{n}_length_m")
            if v is not None:
                lines.append(f'{indent * 3}<link name="{n}" length="{v * 1e3:.2f}"/>')
        lines.append(
            f'{indent * 3}<sweep wheel_travel_min="{sw.wheel_travel_min_m * 1e3:g}" '
            f'wheel_travel_max="{sw.wheel_travel_max_m * 1e3:g}" rack_travel_min="{sw.rack_travel_min_m * 1e3:g}" '
            f'rack_travel_max="{sw.rack_travel_max_m * 1e3:g}" steer_steps="{sw.steer_steps}" '
            f'opposite_steps="{sw.opposite_steps}" ramp_points="{sw.ramp_points}"/>'
        )
        lines.append(f"{indent * 2}</axle>")
    lines.append(f"{indent}</kinematics>")
    return "\n".join(lines)
