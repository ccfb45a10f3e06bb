"""The quasi-steady double-track model: loads, ride heights, aero and tyre usage at (v, ax, ay).

Frame and signs: ``ax`` forward, ``ay`` lateral (the model is mirror-symmetric, so only |ay| matters:
it is solved as a turn to the left, ISO axes). The aero network sees the attitude as the car meets the
air in that turn: yaw ``-beta`` (the body-slip angle, ISO, is negative with the nose into the turn),
roll ``-phi`` (the body rolls to the outside) and the mean steer ``delta``; its side forces Cyf, Cyr
and rolling moment Cmx (ISO y to the left, x forward: ``F_y = -q Cy``, ``M_x = -q Cmx`` from the map's
axes) enter the lateral, yaw and roll balances. All quantities SI.

For a requested acceleration (ax, ay) at speed v, :meth:`DoubleTrackModel.state` solves by fixed-point
iteration (``ModelOptions.iterations``):

1. aero: ``F = q C`` with ``q = rho v^2 / 2`` and C from the network at the current ride heights, body
   slip (yaw), roll and mean steer angle: drag, downforce per axle, side force per axle (acting at
   the axles, towards the turn's centre when the air meets the car from outside the turn) and the
   rolling moment;
2. axle loads: static + aero downforce -/+ longitudinal transfer ``(m ax_b + drag) h / L``: the body-x
   acceleration ``ax_b = ax cos(beta) + ay sin(beta)`` (with body slip the turn has a body-x part) and
   the drag's pitch moment, the drag acting at the CoG height;
3. ride heights: the axle's load change over its heave rate (corner springs through the corner MR,
   heave spring through the heave MR, at the current travel) in series with the two tyres gives the
   body's drop at each axle; with ``ride_height_points`` the ride heights are read at their
   reference points (the workbook's ``ride_height_x_front/rear`` behind the front axle), linear
   between the axles (a rigid body), else each moves with the axle below it;
4. lateral transfer per axle: geometric ``(m_axle ay - S_axle) h_rc / t`` through its roll centre plus elastic
   ``K_axle / (K_f + K_r) * m ay (h - h_axis) / t_axle`` from each axle's roll stiffness (corner springs
   ``k_w t^2 / 2`` + ARB ``k_arb (t / MR_arb)^2``, in series with the tyres ``k_t t^2 / 2``), ``h_axis``
   the roll axis height at the CoG (roll centres at ground level where the workbook has none), the
   aero side forces taking their share of the tyres' geometric transfer and the rolling moment
   ``M_x`` added to the elastic moment; roll angle ``(m ay (h - h_axis) + M_x + S_f h_rf + S_r h_rr) /
   (K_f + K_r)``;
5. forces: yaw and lateral balance ``a (Fyf cos(delta) + S_f) - b (Fyr + S_r) - t_f / 2 (Fy_o - Fy_i)
   sin(delta) = 0`` (the steered front wheels' unequal forces projected on the car's x axis, the aero
   side forces ``S_f``, ``S_r`` at the axles), ``Fyf cos(delta) + Fyr + S_f + S_r = m ay``; within an
   axle Fy splits by what each wheel's own Fx leaves of its ellipse; longitudinal ``Fx_tyres = m ax_b + m_rot ax + drag + rolling resistance + Fyf sin(delta)`` (``m_rot`` the
   rotating parts' equivalent mass where the workbook carries their inertias): drive on the rear
   axle, braking split by the brake-torque share (an axle whose brakes ask for more than its grip is
   held at its peak, as with ideal ABS);
6. slip angles from the inverted lateral Magic Formula at each axle's usage, its B at the axle's
   capacity-weighted wheel load (``fy_B1``: the peak slip grows with load), the usage taken against
   the lateral capacity the axle's longitudinal force leaves on the ellipse (a driving or braking
   tyre needs more slip angle for the same side force); ``delta = L ay / v^2 +
   alpha_f - alpha_r``, ``beta = alpha_r - b ay / v^2`` (small angles).

The tyre usage law (combined slip): friction ellipse per wheel, ``(Fx / (mu_x Fz))^2 + (Fy / (mu_y
Fz))^2 <= 1`` with ``mu = |D(Fz)|`` of the simple Magic Formula. Within an axle, Fy splits in
proportion to each wheel's peak ``mu_y Fz`` (both wheels at one slip angle, one shape); Fx splits
equally (open differential, one brake pressure per axle).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from carparam.model.parameters import DEFAULT_ROLLING_RESISTANCE, ModelParameters

__all__ = ["ModelOptions", "DoubleTrackModel", "VehicleState", "G"]

G = 9.80665  #: standard gravity [m/s2]


@dataclass(frozen=True)
class ModelOptions:
    """Switches and ambient values of the simplified model (defaults: the full model).

    Parameters
    ----------
    air_density_kg_m3 : float
        Air density [kg/m3]; not a car parameter, so not in the workbook.
    rolling_resistance : float or None
        Flat rolling-resistance coefficient, force / Fz [-]. None (default): each wheel's .tir law
        where the workbook has it (the tyre stage's ``rolling_resistance_qsy1/3/4_<axle>`` and
        ``longitudinal_reference_speed_<axle>``: ``My / R_l`` with ``My = R0 Fz (QSY1 + QSY3 |v /
        LONGVL| + QSY4 (v / LONGVL)^4)`` and the loaded radius under the wheel's load, as an MF5.2
        tyre model applies it), else ``DEFAULT_ROLLING_RESISTANCE`` (0.012, listed in the
        parameters' assumptions).
    aero : bool
        Aero forces on (False: no drag, no downforce).
    aero_attitude : bool
        Feed yaw (body slip), roll and steer to the network (False: zeros).
    ride_height : bool
        Vertical equilibrium under load (False: static ride heights).
    load_transfer : bool
        Longitudinal and lateral load transfer on.
    combined_slip : bool
        Friction ellipse (False: Fx and Fy limited independently).
    combined_slip_angle : bool
        The slip angle follows the same ellipse (with ``combined_slip``): an axle carrying a
        longitudinal force ``Fx`` reaches its lateral force at the pure curve's slip angle for
        ``Fy / sqrt(1 - (Fx / Fx_max)^2)``, the whole lateral curve scaled by what the ellipse leaves
        (False: the slip angle of the pure curve at ``Fy``, as if the tyre were not driving or braking).
    longitudinal_b_load : bool
        The driven tyres' longitudinal B follows their load (the workbook's ``fx_B1``): the slip ratio
        at a given force scales with ``fx_B / B(Fz)``, and so does the force a traction control's
        slip cap leaves (False: B of the static load at any load).
    steer_projection : bool
        Front tyre forces act in the steered wheel's frame: ``Fyf cos(delta)`` balances, ``Fyf sin(delta)``
        resists motion (False: delta taken as 0 in the force balance).
    yaw_balance : bool
        Per-axle lateral forces from the yaw balance (False: a point mass, one lateral capacity).
    drag_pitch : bool
        The drag's pitch moment transfers load to the rear: ``drag h / L`` with the drag acting at the
        CoG height (False: downforce alone changes the axle loads at constant speed).
    body_slip_frame : bool
        Loads and drive force in the body frame: with body slip ``beta`` (nose into the turn) the
        path-normal acceleration has a body-x part ``ay sin(beta)``, so the tyres must push the car
        forward (induced drag of the rear slip angle) and the load moves to the rear axle
        (False: body and path frames taken as one).
    track_yaw : bool
        The steered front wheels' unequal lateral forces, projected on the car's x axis at half the
        front track, give a yaw moment ``t_f / 2 (Fy_o - Fy_i) sin(delta)`` against the turn that the
        yaw balance includes (False: the single-track balance ``Fyf cos(delta) L = m ay b``).
    wheel_lateral_split : bool
        Within an axle the lateral force splits by the lateral capacity each wheel's own longitudinal
        force leaves on its ellipse, both wheels at one slip angle: with an open differential (and one
        brake pressure per axle) each wheel carries half the axle's Fx, so the lightly loaded inner
        wheel of a driven axle gives up side force to the outer one (False: by the pure peak
        capacities, both wheels at the axle's lateral usage, the inner one's longitudinal room then
        what that usage leaves).
    wheel_peak_slip : bool
        An axle's lateral capacity is the largest sum of its two wheels' forces at one slip angle, each
        wheel's curve with the B of its own load (the workbook's ``fy_B1``): a loaded outer wheel
        peaking at a larger slip angle than the inner one gives the axle less than the sum of their
        peaks (False, or no ``fy_B1``: the sum of the peaks).
    aero_side : bool
        The network's side forces ``q Cyf``, ``q Cyr`` (at the front and rear axle) and rolling
        moment ``q Cmx`` enter the lateral, yaw and roll balances (with ``aero_attitude`` the inputs
        signed as the car meets the air in the turn; False, or a network without these outputs: no
        side force, no rolling moment).
    wheel_slip : bool
        The driven wheels turn faster than the road by their slip ratio, so the traction curve is read
        at the wheel speed ``v (1 + kappa) / R_e`` (``kappa`` from the inverted longitudinal Magic
        Formula at each driven wheel's usage; False: at ``v / R_e``).
    loaded_radius : bool
        The driven wheels' torque lever (loaded radius) shrinks with the axle's load above the static
        one, ``R_l = R_l,static - (Fz - Fz,static) / k_t`` with the tyre's vertical rate (False: the
        static loaded radius at every load).
    ride_height_points : bool or None
        Read the ride heights at the workbook's reference points (``static.ride_height_x_front/rear``,
        the aero map's inputs), linear between the body's drops at the two axles (False: each ride
        height moves with the axle below it). None (default): at the points where the workbook has
        them, else at the axles (listed in ``ModelParameters.assumptions``); True: the points, an
        error without them. On f3-ref the points put the straight-line ride heights, drag and
        downforce on the reference's (0.15 mm, 1 N, 3 N at 240 km/h) and 0-250 km/h from -1.47 % to
        -0.94 %; ay_max at 240 km/h goes from +0.52 % to +1.54 %: the model's smaller body slip at the
        cornering limit, which the front downforce error had hidden, then shows
        (docs/consistency.md, "What is left at 0-250 km/h").
    combined_drive_limit : bool
        Under a traction control's slip cap (``drive_slip_limit`` or ``drive_slip_profile``) a driven
        wheel carrying side force delivers at most the MF5.2 combined-slip drive force the workbook's
        table gives (``drive_limit_share_rear``: the largest ``Fx / Fx0_peak`` with the slip ratio
        within the cap while ``|Fy|`` is the wheel's lateral usage of its pure peak; MF5.2's ``Gxa``
        shrinks Fx at a fixed slip ratio as the slip angle grows), scaled by the pure curve's share at
        the cap, ``T(kappa, u) / T(kappa, 0)``, in place of the friction ellipse's ``sqrt(1 - u^2)``
        (False, no cap, a cap at or beyond the peak slip, or a workbook without the table: the ellipse).
    drive_slip_limit : float or None
        Largest driven-wheel slip ratio a traction control allows [-]: the driven tyres then deliver at
        most ``Fx(kappa_limit) / Fx(kappa_peak)`` of their peak (None or a value at or above the
        tyre's peak slip: the peak).
    drive_slip_profile : (tuple of float, tuple of float) or None
        The traction control's slip cap against speed instead of ``drive_slip_limit``: vehicle speeds
        [m/s] (increasing) and the driven-wheel slip held there [-] (linear between, held beyond the
        ends). ``solve_acceleration`` sets it from the workbook's standing start
        (``acceleration.standing_start_slip_speed`` / ``standing_start_slip``) for a standing start.
    iterations : int
        Fixed-point iterations of the state solve.
    """

    air_density_kg_m3: float = 1.2
    rolling_resistance: float | None = None
    aero: bool = True
    aero_attitude: bool = True
    ride_height: bool = True
    load_transfer: bool = True
    combined_slip: bool = True
    combined_slip_angle: bool = True
    longitudinal_b_load: bool = True
    steer_projection: bool = True
    yaw_balance: bool = True
    drag_pitch: bool = True
    body_slip_frame: bool = True
    track_yaw: bool = True
    wheel_lateral_split: bool = True
    wheel_peak_slip: bool = True
    aero_side: bool = True
    wheel_slip: bool = True
    loaded_radius: bool = True
    combined_drive_limit: bool = True
    ride_height_points: bool | None = None
    drive_slip_limit: float | None = None
    drive_slip_profile: tuple | None = None
    iterations: int = 5

    def __post_init__(self):
        if not self.air_density_kg_m3 > 0:
            raise ValueError(f"air_density_kg_m3 = {self.air_density_kg_m3!r}; expected > 0 [kg/m3]")
        if self.rolling_resistance is not None and not 0 <= self.rolling_resistance < 0.2:
            raise ValueError(f"rolling_resistance = {self.rolling_resistance!r}; expected 0 <= c < 0.2 [-]")
        if self.drive_slip_limit is not None and not 0.0 < self.drive_slip_limit < 1.0:
            raise ValueError(f"drive_slip_limit = {self.drive_slip_limit!r}; expected 0 < kappa < 1 [-] or None")
        if self.drive_slip_profile is not None:
            speeds, slips = (np.asarray(x, dtype=float) for x in self.drive_slip_profile)
            if speeds.shape != slips.shape or speeds.size < 1 or np.any(np.diff(speeds) <= 0):
                raise ValueError("drive_slip_profile: expected equal-length speeds (increasing) and slips")
            if np.any(~((slips > 0.0) & (slips < 1.0))):
                raise ValueError(f"drive_slip_profile slips {slips.tolist()}; expected 0 < kappa < 1 [-]")
        if not (isinstance(self.iterations, int) and self.iterations >= 1):
            raise ValueError(f"iterations = {self.iterations!r}; expected an integer >= 1")

    @classmethod
    def point_mass(cls, **kw) -> ModelOptions:
        """A point-mass model of the same car: no load transfer, no yaw balance, static ride heights."""
        base: dict = dict(
            aero_attitude=False,
            ride_height=False,
            load_transfer=False,
            steer_projection=False,
            yaw_balance=False,
            drag_pitch=False,
            body_slip_frame=False,
            track_yaw=False,
        )
        base.update(kw)
        return cls(**base)


@dataclass
class VehicleState:
    """Result of :meth:`DoubleTrackModel.state` (arrays of the broadcast shape; SI).

    Attributes
    ----------
    usage : ndarray
        Largest of tyre, traction and brake usage [-]; <= 1 is feasible.
    grip_usage : ndarray
        Tyre and brake usage alone (wheel lift: inf) [-].
    power_usage : ndarray
        Drive force over the traction curve's force [-].
    fz : ndarray, shape (4, ...)
        Wheel loads front-outer, front-inner, rear-outer, rear-inner [N].
    ride_height_front, ride_height_rear, roll_rad, beta_rad, delta_rad : ndarray
        Ride heights [m], roll, body slip and mean steer angle [rad].
    drag_n, downforce_front_n, downforce_rear_n : ndarray
        Aero forces [N].
    fx_front_n, fx_rear_n, fy_front_n, fy_rear_n : ndarray
        Axle tyre forces [N].
    aero_outside : ndarray of bool
        The network was asked outside its training domain (inputs held at its edge).
    drive_slip_ratio : ndarray
        Mean slip ratio of the driven wheels [-] (0 while braking or with ``wheel_slip`` off).
    """

    usage: np.ndarray
    grip_usage: np.ndarray
    power_usage: np.ndarray
    fz: np.ndarray
    ride_height_front: np.ndarray
    ride_height_rear: np.ndarray
    roll_rad: np.ndarray
    beta_rad: np.ndarray
    delta_rad: np.ndarray
    drag_n: np.ndarray
    downforce_front_n: np.ndarray
    downforce_rear_n: np.ndarray
    fx_front_n: np.ndarray
    fx_rear_n: np.ndarray
    fy_front_n: np.ndarray
    fy_rear_n: np.ndarray
    aero_outside: np.ndarray
    drive_slip_ratio: np.ndarray


class DoubleTrackModel:
    """The simplified double-track lap-time model, filled from :class:`ModelParameters`.

    Parameters
    ----------
    params : ModelParameters
    options : ModelOptions, optional
    """

    def __init__(
        self, params: ModelParameters, options: ModelOptions | None = None, *, brake_pressure_pa: float | None = None
    ):
        self.params = params
        self.options = options or ModelOptions()
        pmax = params.max_brake_pressure_pa
        self.brake_pressure_pa = pmax if brake_pressure_pa is None else float(brake_pressure_pa)
        if not 0.0 < self.brake_pressure_pa:
            raise ValueError(f"brake_pressure_pa = {brake_pressure_pa!r}; expected > 0")
        p = params
        self.b_m = p.wheelbase_m - p.cog_x_m  # CoG to rear axle
        # inverse lateral shape per axle: usage (0..1) -> slip angle (0..peak)
        self._inv = []
        self._x_peak = tuple(t.fy_B * t.peak_slip_angle() for t in (p.tyre_front, p.tyre_rear))  # B alpha at the peak
        for tyre in (p.tyre_front, p.tyre_rear):
            peak = tyre.peak_slip_angle()
            a = np.linspace(0.0, peak, 400)
            u = tyre.lateral_shape(a) / tyre.lateral_shape(peak)
            self._inv.append((u, a))
        # driven (rear) tyre, longitudinal: usage (0..1) -> slip ratio (0..peak); traction-control cap
        rear = p.tyre_rear
        k_peak = rear.peak_slip_ratio()
        k = np.linspace(0.0, k_peak, 400)
        self._inv_x = (rear.longitudinal_shape(k) / rear.longitudinal_shape(k_peak), k)
        self._k_peak_x = k_peak
        lim = self.options.drive_slip_limit
        self.drive_grip_fraction = (
            1.0
            if lim is None or lim >= k_peak
            else float(rear.longitudinal_shape(lim) / rear.longitudinal_shape(k_peak))
        )
        # ride-height reference points as fractions of the wheelbase behind the front axle
        xf, xr = p.ride_height_x_front_m, p.ride_height_x_rear_m
        self._rh_xi = (0.0, 1.0)
        use_points = self.options.ride_height_points
        if use_points is None:  # default: the points where the workbook has them
            use_points = xf is not None and xr is not None
        if use_points:
            if xf is None or xr is None:
                raise ValueError(
                    f"{p.source or 'the workbook'}: ModelOptions.ride_height_points needs stages.static."
                    "ride_height_x_front and ride_height_x_rear (the static stage publishes them); "
                    "the workbook has not both"
                )
            self._rh_xi = (xf / p.wheelbase_m, xr / p.wheelbase_m)
        net = p.aero
        self._net_lo, self._net_hi = net.input_min, net.input_max
        self._iout = [list(net.output_names).index(n) for n in ("Cx", "Czf", "Czr")]
        side = ("Cyf", "Cyr", "Cmx")
        self._iside = [list(net.output_names).index(n) for n in side] if set(side) <= set(net.output_names) else None
        # brake force share by torque (at one pressure), per axle
        ff = p.max_brake_torque_front_nm / p.loaded_radius_front_m
        fr = p.max_brake_torque_rear_nm / p.loaded_radius_rear_m
        self.brake_share_front = ff / (ff + fr)
        # brake torque is linear in line pressure (thesis sec. 4.2)
        scale = self.brake_pressure_pa / pmax
        self._brake_force_max = (ff * scale, fr * scale)

    def with_options(self, **kw) -> DoubleTrackModel:
        """The same car with some options changed."""
        return DoubleTrackModel(self.params, replace(self.options, **kw), brake_pressure_pa=self.brake_pressure_pa)

    def with_brake_pressure(self, pressure_pa: float) -> DoubleTrackModel:
        """The same car braking at line pressure ``pressure_pa`` [Pa] (torque proportional to pressure)."""
        return DoubleTrackModel(self.params, self.options, brake_pressure_pa=pressure_pa)

    # --- building blocks -------------------------------------------------------------------------
    def traction_force(self, v_m_s, slip_ratio=0.0, loaded_radius_m=None):
        """Largest driven-axle tyre force from the traction curve at speed ``v_m_s`` [N].

        The curve is read at the wheel speed ``v (1 + slip_ratio) / R_e`` [rad/s] (``slip_ratio`` [-]
        of the driven wheels, broadcast) and its torque acts through ``loaded_radius_m`` [m] (default:
        the static loaded radius). Below the curve's first wheel speed its first torque is held
        (launch with a slipping clutch); above its last wheel speed the force is 0 (rev limit).
        """
        p = self.params
        w = np.asarray(v_m_s, dtype=float) * (1.0 + np.asarray(slip_ratio, dtype=float)) / p.rolling_radius_rear_m
        t = np.interp(w, p.traction_wheel_speed_rad_s, p.traction_wheel_torque_nm)
        t = np.where(w > p.traction_wheel_speed_rad_s[-1] * (1 + 1e-9), 0.0, t)
        return t / (p.loaded_radius_rear_m if loaded_radius_m is None else loaded_radius_m)

    def driven_loaded_radius(self, rear_axle_load_n):
        """Loaded radius of the driven (rear) wheels at axle load ``rear_axle_load_n`` [N] -> [m].

        ``R_l,static - (Fz - Fz,static) / k_t`` per wheel (the static stage's radius at its wheel load,
        the tyre's vertical rate), with ``Fz`` half the axle load.
        """
        p = self.params
        dz = (
            0.5 * np.asarray(rear_axle_load_n, dtype=float) - p.wheel_load_rear_n
        ) / p.tyre_rear.vertical_stiffness_n_per_m
        return np.maximum(p.loaded_radius_rear_m - dz, 0.5 * p.loaded_radius_rear_m)

    def gear(self, v_m_s):
        """Gear number at speed ``v_m_s`` (1 + upshifts below the wheel speed) [-]."""
        w = np.asarray(v_m_s, dtype=float) / self.params.rolling_radius_rear_m
        return 1 + np.searchsorted(self.params.shift_wheel_speed_rad_s, w, side="right")

    def rotating_mass(self, v_m_s, driving, *, driven=True):
        """Equivalent mass of the rotating parts [kg] (wheels; the engine too while ``driving``).

        ``2 I_wf / R_f^2 + 2 I_wr / R_r^2 + I_e N_g^2 / R_r^2`` with R the rolling radius and N_g the
        engine-to-wheel ratio of the gear in use; 0 for parts the workbook does not carry.
        ``driven=False``: the undriven (front) wheels alone, ``2 I_wf / R_f^2``.
        """
        p = self.params
        m = 2.0 * p.wheel_spin_inertia_front_kgm2 / p.rolling_radius_front_m**2
        if not driven:
            return m + 0.0 * np.asarray(v_m_s, dtype=float)
        m = m + 2.0 * p.wheel_spin_inertia_rear_kgm2 / p.rolling_radius_rear_m**2
        if p.overall_ratios and p.engine_inertia_kgm2 > 0:
            n = np.asarray(p.overall_ratios)[np.clip(self.gear(v_m_s) - 1, 0, len(p.overall_ratios) - 1)]
            m = m + np.where(driving, p.engine_inertia_kgm2 * n**2 / p.rolling_radius_rear_m**2, 0.0)
        return m

    def aero_coefficients(self, rh_front, rh_rear, yaw=0.0, roll=0.0, steer=0.0):
        """Cx, Czf, Czr [m2] from the network; inputs outside its domain are held at its edge.

        Returns
        -------
        cx, czf, czr : ndarray
        outside : ndarray of bool
        """
        y, outside = self._network(rh_front, rh_rear, yaw, roll, steer)
        cx, czf, czr = (y[i] for i in self._iout)
        return cx, czf, czr, outside

    def _network(self, rh_front, rh_rear, yaw, roll, steer):
        """Every output of the network (rows, the inputs' broadcast shape) and where it was asked outside its domain."""
        shape = np.broadcast(rh_front, rh_rear, yaw, roll, steer).shape
        x = np.stack(
            [np.broadcast_to(np.asarray(c, float), shape).ravel() for c in (rh_front, rh_rear, yaw, roll, steer)],
            axis=-1,
        )
        outside = np.any((x < self._net_lo - 1e-12) | (x > self._net_hi + 1e-12), axis=1)
        x = np.clip(x, self._net_lo, self._net_hi)
        y = self.params.aero.evaluate(x)
        return [y[:, i].reshape(shape) for i in range(y.shape[1])], outside.reshape(shape)

    def rolling_resistance_n(self, v_m_s, fz_n):
        """Rolling-resistance force of each axle at the contacts [N]: ``(front, rear)``.

        ``fz_n`` holds the wheel loads FO, FI, RO, RI (shape (4, ...)). A flat
        ``ModelOptions.rolling_resistance`` x Fz where set or where the workbook has no .tir law,
        else the sum of each wheel's ``AxleTyre.rolling_resistance_n``.
        """
        p, c = self.params, self.options.rolling_resistance
        fz = np.asarray(fz_n, dtype=float)
        if c is None and p.tyre_front.rolling_moment is not None and p.tyre_rear.rolling_moment is not None:
            front = p.tyre_front.rolling_resistance_n(fz[0], v_m_s) + p.tyre_front.rolling_resistance_n(fz[1], v_m_s)
            rear = p.tyre_rear.rolling_resistance_n(fz[2], v_m_s) + p.tyre_rear.rolling_resistance_n(fz[3], v_m_s)
            return front, rear
        k = DEFAULT_ROLLING_RESISTANCE if c is None else c
        return k * (fz[0] + fz[1]), k * (fz[2] + fz[3])

    def _slip_angle(self, axle: int, usage, fz_n=None):
        """Slip angle at lateral ``usage`` [rad]; with ``fz_n`` the shape's B at that wheel load."""
        u, a = self._inv[axle]
        alpha = np.interp(np.clip(usage, 0.0, 1.0), u, a)
        if fz_n is None:
            return alpha
        tyre = (self.params.tyre_front, self.params.tyre_rear)[axle]
        return alpha * tyre.fy_B / tyre.lateral_b(fz_n)

    def _drive_b_ratio(self, fz_n):
        """``B(Fz) / B`` of a driven (rear) tyre at wheel load ``fz_n`` [N] (1: B independent of load)."""
        rear = self.params.tyre_rear
        if not self.options.longitudinal_b_load or rear.fx_B1 == 0.0:
            return np.ones(np.shape(fz_n))
        return rear.longitudinal_b(fz_n) / rear.fx_B

    def drive_slip_ratio(self, usage, fz_n=None):
        """Slip ratio [-] of a driven wheel whose longitudinal force is ``usage`` x its peak (0..1).

        At wheel load ``fz_n`` [N] with the load's B (``longitudinal_b_load``): the shape is a
        function of ``B kappa``, so the static load's slip scales with ``fx_B / B(Fz)``.
        """
        u, k = self._inv_x
        kap = np.interp(np.clip(usage, 0.0, 1.0), u, k)
        return kap if fz_n is None else kap / self._drive_b_ratio(fz_n)

    def drive_grip_fraction_at(self, fz_n, v_m_s=None):
        """Share of a driven wheel's peak force its traction control's slip cap leaves, at load ``fz_n`` [N]
        (and speed ``v_m_s`` [m/s], for ``drive_slip_profile``).

        ``shape(B(Fz) kappa_cap) / shape(peak)`` (1 without a cap or with the cap beyond the peak).
        """
        lim = self.options.drive_slip_limit
        profile = self.options.drive_slip_profile
        if profile is not None and v_m_s is not None:
            lim = np.interp(v_m_s, np.asarray(profile[0], float), np.asarray(profile[1], float))
        if lim is None:
            return np.ones(np.shape(fz_n))
        rear = self.params.tyre_rear
        k_eq = lim * self._drive_b_ratio(fz_n)  # the cap on the static load's curve
        frac = rear.longitudinal_shape(np.minimum(k_eq, self._k_peak_x)) / rear.longitudinal_shape(self._k_peak_x)
        return np.where(k_eq >= self._k_peak_x, 1.0, frac)

    # --- the state ------------------------------------------------------------------------------
    def state(self, v_m_s, ax_m_s2, ay_m_s2) -> VehicleState:
        """Loads, attitude and tyre usage for a requested (ax, ay) at speed v (arrays broadcast).

        A fixed-point iteration (``ModelOptions.iterations``) over aero forces, axle loads and ride
        heights, roll and lateral transfer, lateral and longitudinal tyre forces, and the attitude
        (slip angles, steer, body slip) the next pass's aero and loads see.

        Parameters
        ----------
        v_m_s : array_like
            Speed [m/s] (>= 0).
        ax_m_s2, ay_m_s2 : array_like
            Longitudinal (forward +) and lateral acceleration [m/s2].
        """
        p, o = self.params, self.options
        v, ax, ay = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (v_m_s, ax_m_s2, ay_m_s2)))
        ay = np.abs(ay)
        m = p.mass_kg
        zero = np.zeros_like(v)
        rhf, rhr = zero + p.ride_height_front_m, zero + p.ride_height_rear_m
        roll, beta, delta = zero, zero, zero
        zf, zr = zero, zero
        m_rot = self.rotating_mass(v, ax > 0)
        m_rot_free = self.rotating_mass(v, False, driven=False)  # the undriven (front) wheels
        fyf = zero  # the front tyres' lateral force of the previous pass (its steer projection)
        for _ in range(max(1, o.iterations)):
            drag, dff, dfr, syf, syr, mx_aero, outside = self._aero_forces(v, rhf, rhr, beta, roll, delta)
            # body-x acceleration (path tangential ax, path-normal ay, body slip beta: nose inward +)
            ax_body = ax * np.cos(beta) + ay * np.sin(beta) if o.body_slip_frame else ax
            Ff, Fr, zf, zr, rhf, rhr, krf, krr = self._axle_loads(ax_body, drag, dff, dfr, zf, zr, rhf, rhr)
            roll, dlat_f, dlat_r = self._roll_transfer(ay, krf, krr, zero, (syf, syr, mx_aero))
            fz = np.stack([Ff / 2 + dlat_f, Ff / 2 - dlat_f, Fr / 2 + dlat_r, Fr / 2 - dlat_r])
            fzc = np.maximum(fz, 1e-3)
            mux, muy = self._friction_coefficients(fzc)
            capy = muy * fzc
            # longitudinal force the tyres must deliver
            roll_f, roll_r = self.rolling_resistance_n(v, fz)
            fx_base = m * ax_body + m_rot * ax + drag + roll_f + roll_r
            fx_est = fx_base + fyf * np.sin(delta) if o.steer_projection else fx_base
            left = self._lateral_room(self._axle_fx_estimate(fx_est, ax, roll_r, m_rot - m_rot_free), mux, fzc)
            caps = (
                self._axle_lateral_capacity(0, capy[:2] * left[:2], fzc[:2]),
                self._axle_lateral_capacity(1, capy[2:] * left[2:], fzc[2:]),
            )
            fyf, fyr, uyf, uyr = self._lateral_forces(ay, capy * left, delta, syf, syr, caps)
            uy = np.stack([uyf, uyf, uyr, uyr]) * left  # each wheel's own lateral usage
            fx_need = fx_base + fyf * np.sin(delta) if o.steer_projection else fx_base
            # per-wheel longitudinal capacity left by the lateral usage
            capx = mux * fzc * (np.sqrt(np.clip(1.0 - uy**2, 0.0, None)) if o.combined_slip else 1.0)
            fd_tyre, u_grip_drive, kap, u_power = self._drive(
                v, ax, fx_need, roll_r, capx, fzc, Fr, m_rot - m_rot_free, mux, uy
            )
            u_brake, fx_front, fx_rear = self._brake_split(fx_need, fd_tyre, capx)
            delta, beta = self._attitude(v, ay, (uyf, uyr), (fx_front, fx_rear), mux, fzc, capy, left)
        u_lat = np.maximum(uyf, uyr)
        # with the ellipse the lateral usage alone must stay <= 1; longitudinal usage against what is left
        lift = np.min(fz, axis=0) <= 0.0
        grip_usage = np.where(lift, np.inf, np.maximum(u_lat, np.maximum(u_grip_drive, u_brake)))
        usage = np.maximum(grip_usage, u_power)
        return VehicleState(
            usage=usage,
            grip_usage=grip_usage,
            power_usage=u_power,
            fz=fz,
            ride_height_front=rhf,
            ride_height_rear=rhr,
            roll_rad=roll,
            beta_rad=beta,
            delta_rad=delta,
            drag_n=drag,
            downforce_front_n=dff,
            downforce_rear_n=dfr,
            fx_front_n=fx_front,
            fx_rear_n=fx_rear,
            fy_front_n=fyf,
            fy_rear_n=fyr,
            aero_outside=outside,
            drive_slip_ratio=np.broadcast_to(kap, v.shape),
        )

    def _aero_forces(self, v, rhf, rhr, beta, roll, delta):
        """Aero forces [N] and rolling moment [N.m] at speed ``v`` [m/s], ride heights [m] and attitude [rad].

        The attitude as the turn to the left meets the air: the network's yaw input ``-beta``, roll
        ``-roll``, steer ``delta`` (model signs: body slip nose-in +, roll to the outside +).

        Returns ``(drag, downforce_front, downforce_rear, side_front, side_rear, roll_moment, outside)``:
        side forces towards the turn's centre (``-q Cyf``, ``-q Cyr``), the rolling moment in the sense
        of the turn's own (``-q Cmx``), zeros without ``aero_side`` or where the network lacks them;
        ``outside`` where the network was asked outside its domain (zeros and False with ``aero`` off).
        """
        o = self.options
        q = 0.5 * o.air_density_kg_m3 * v**2
        zero = np.zeros_like(v)
        if not o.aero:
            return zero, zero, zero, zero, zero, zero, np.zeros(v.shape, dtype=bool)
        att = (-beta, -roll, delta) if o.aero_attitude else (0.0, 0.0, 0.0)
        y, outside = self._network(rhf, rhr, *att)
        cx, czf, czr = (y[i] for i in self._iout)
        if o.aero_side and self._iside is not None:
            syf, syr, mx = (-q * y[i] for i in self._iside)
        else:
            syf, syr, mx = zero, zero, zero
        return q * cx, q * czf, q * czr, syf, syr, mx, outside

    def _axle_loads(self, ax_body, drag, dff, dfr, zf, zr, rhf, rhr):
        """Axle loads [N] with aero and pitch transfer, the heave travel [m] and the ride heights [m] they give.

        Returns ``(Ff, Fr, zf, zr, rhf, rhr, roll_rate_front, roll_rate_rear)``: the wheel travels and
        ride heights unchanged with ``ride_height`` off; the axles' roll rates [N.m/rad] at the
        travels the pass started from.
        """
        p, o = self.params, self.options
        m, h, L = p.mass_kg, p.cog_height_m, p.wheelbase_m
        Wf, Wr = 2.0 * p.wheel_load_front_n, 2.0 * p.wheel_load_rear_n  # static axle loads
        zero = np.zeros_like(ax_body)
        # the inertial force at the height the car's pitch transfer acts at in drive (measured), else the CoG's
        h_in = h if p.drive_transfer_height_m is None else np.where(ax_body > 0, p.drive_transfer_height_m, h)
        dlong = (m * ax_body * h_in + (drag * h if o.drag_pitch else 0.0)) / L if o.load_transfer else zero
        Ff, Fr = Wf + dff - dlong, Wr + dfr + dlong
        kwf, khf, krf = p.suspension_front.wheel_rates(zf)
        kwr, khr, krr = p.suspension_rear.wheel_rates(zr)
        if o.ride_height:
            ktf, ktr = p.tyre_front.vertical_stiffness_n_per_m, p.tyre_rear.vertical_stiffness_n_per_m
            kf_heave, kr_heave = 2.0 * (kwf + khf), 2.0 * (kwr + khr)
            zf = (Ff - Wf) / kf_heave
            zr = (Fr - Wr) / kr_heave
            # the body's drop at each axle (springs and tyres), then at the reference points
            sf = zf + (Ff - Wf) / (2.0 * ktf)
            sr = zr + (Fr - Wr) / (2.0 * ktr)
            rhf = p.ride_height_front_m - sf - (sr - sf) * self._rh_xi[0]
            rhr = p.ride_height_rear_m - sf - (sr - sf) * self._rh_xi[1]
        return Ff, Fr, zf, zr, rhf, rhr, krf, krr

    def _roll_transfer(self, ay, krf, krr, zero, aero_side=(0.0, 0.0, 0.0)):
        """Roll angle [rad] and lateral load transfer per axle [N] at lateral acceleration ``ay`` [m/s2].

        Each axle's springs and anti-roll bar (roll rates ``krf``, ``krr`` [N.m/rad]) in series with
        its tyres; the roll axis through the roll centres, the geometric transfer through them (of the
        tyres' share of the lateral force: the aero side forces ``aero_side[:2]`` [N] act on the body),
        the elastic one about the axis with the aero rolling moment ``aero_side[2]`` [N.m] (``zero``
        for the transfer with ``load_transfer`` off).
        """
        p, o = self.params, self.options
        m, h, L, a, b = p.mass_kg, p.cog_height_m, p.wheelbase_m, p.cog_x_m, self.b_m
        tf, tr = p.track_front_m, p.track_rear_m
        ktf, ktr = p.tyre_front.vertical_stiffness_n_per_m, p.tyre_rear.vertical_stiffness_n_per_m
        kf = 1.0 / (1.0 / krf + 1.0 / (ktf * tf**2 / 2.0))
        kr = 1.0 / (1.0 / krr + 1.0 / (ktr * tr**2 / 2.0))
        hrf, hrr = p.roll_centre_height_front_m, p.roll_centre_height_rear_m
        syf, syr, mx = aero_side
        mroll = m * ay * (h - (hrf + (hrr - hrf) * a / L)) + mx + syf * hrf + syr * hrr
        roll = mroll / (kf + kr)
        if not o.load_transfer:
            return roll, zero, zero
        dlat_f = kf / (kf + kr) * mroll / tf + (m * ay * b / L - syf) * hrf / tf
        dlat_r = kr / (kf + kr) * mroll / tr + (m * ay * a / L - syr) * hrr / tr
        return roll, dlat_f, dlat_r

    def _friction_coefficients(self, fzc):
        """Peak friction coefficients ``(mu_x, mu_y)`` [-] of the four wheels at loads ``fzc`` [N] (FL, FR, RL, RR rows)."""
        p = self.params
        tyres = (p.tyre_front, p.tyre_front, p.tyre_rear, p.tyre_rear)
        mux = np.stack([tyre.mu_x(fzc[i]) for i, tyre in enumerate(tyres)])
        muy = np.stack([tyre.mu_y(fzc[i]) for i, tyre in enumerate(tyres)])
        return mux, muy

    def _axle_fx_estimate(self, fx_need, ax, roll_r, m_rot_driven):
        """The axles' longitudinal tyre forces ``(front, rear)`` [N] a need ``fx_need`` [N] gives before the grip checks.

        Driving: the driven (rear) tyres' force as :meth:`_drive` takes it (less what spins up the
        driveline, ``m_rot_driven`` [kg], and the driven wheels' rolling moment ``roll_r`` [N]);
        braking: the brakes' torque share (an axle held at its grip is not redistributed here).
        """
        drive = fx_need >= 0
        fb = np.where(drive, 0.0, -fx_need)
        rear = np.where(drive, fx_need - m_rot_driven * ax - roll_r, -(1.0 - self.brake_share_front) * fb)
        return -self.brake_share_front * fb, rear

    def _lateral_room(self, fx_axles, mux, fzc):
        """Share of each wheel's lateral peak its own longitudinal force leaves on the ellipse [-] (shape (4, ...)).

        With ``wheel_lateral_split`` (and ``combined_slip``): ``sqrt(1 - (Fx_i / (mu_x Fz_i))^2)`` with
        each axle's force ``fx_axles = (front, rear)`` [N] shared equally by its two wheels (open
        differential, one brake pressure per axle), so that at one slip angle a lightly loaded wheel
        carrying half the drive gives up lateral force to its partner; else ones.
        """
        o = self.options
        if not (o.wheel_lateral_split and o.combined_slip):
            return np.ones_like(fzc)
        fx_front, fx_rear = fx_axles
        fx_w = 0.5 * np.stack([fx_front, fx_front, fx_rear, fx_rear])
        ux = np.abs(fx_w) / np.maximum(mux * fzc, 1e-9)
        return np.sqrt(np.clip(1.0 - ux**2, 1e-6, None))

    def _axle_lateral_capacity(self, axle, peaks, fz):
        """Largest lateral force [N] of axle ``axle`` (0 front, 1 rear) with both wheels at one slip angle.

        ``peaks`` are the two wheels' peak forces [N] (what their longitudinal forces leave), ``fz``
        their loads [N]. With ``wheel_peak_slip`` and a load-dependent B (``fy_B1``) each wheel's
        curve ``peak sin(C atan(B(Fz) a - E (B(Fz) a - atan(B(Fz) a))))`` peaks at its own slip angle;
        the sum's maximum lies between the two and is found on a grid between them refined by a
        parabola through the best three points. Else the sum of the peaks.
        """
        tyre = (self.params.tyre_front, self.params.tyre_rear)[axle]
        total = peaks[0] + peaks[1]
        if not self.options.wheel_peak_slip or tyre.fy_B1 == 0.0:
            return total
        b = np.broadcast_to(tyre.lateral_b(fz), np.shape(peaks))
        # only where the two wheels' B differ (a turn): on a straight the sum of the peaks is exact
        sel = np.abs(b[0] - b[1]) > 1e-9 * np.abs(b[0])
        if not np.any(sel):
            return total
        w, b = np.broadcast_to(peaks, b.shape)[:, sel], b[:, sel]
        a_pk = self._x_peak[axle] / b
        lo, hi = np.minimum(a_pk[0], a_pk[1]), np.maximum(a_pk[0], a_pk[1])
        alpha = lo + (hi - lo) * np.linspace(0.0, 1.0, 9)[:, None]

        def shape(bw):
            x = bw * alpha
            return np.sin(tyre.fy_C * np.arctan(x - tyre.fy_E * (x - np.arctan(x))))

        f = w[0] * shape(b[0]) + w[1] * shape(b[1])
        k = np.clip(np.argmax(f, axis=0), 1, len(alpha) - 2)
        f0, f1, f2 = (np.take_along_axis(f, (k + j)[None], axis=0)[0] for j in (-1, 0, 1))
        curv = f0 - 2.0 * f1 + f2
        vertex = f1 - np.where(curv < 0.0, (f2 - f0) ** 2 / (8.0 * np.where(curv < 0.0, curv, -1.0)), 0.0)
        out = np.array(total, dtype=float, copy=True)
        out[sel] = np.minimum(np.maximum(vertex, np.max(f, axis=0)), total[sel])
        return out

    def _lateral_forces(self, ay, capy, delta, syf=0.0, syr=0.0, caps=None):
        """Axle lateral forces [N] and usages [-] ``(fyf, fyr, uyf, uyr)`` for ``ay`` [m/s2] at steer ``delta`` [rad].

        With ``yaw_balance``, yaw about the CoG: ``a (Fyf cos(d) + S_f) - b (Fyr + S_r) - t_f/2 (Fy_o -
        Fy_i) sin(d) = 0`` with the aero side forces ``syf``, ``syr`` [N] at the axles, the front force
        split outer/inner by the wheels' lateral capacities ``capy`` [N] (share ``s``); without, a point
        mass against the four wheels' capacity. The usages are against the axles' capacities ``caps``
        [N] (:meth:`_axle_lateral_capacity`; default: the sums of ``capy``).
        """
        p, o = self.params, self.options
        m, L, a, b, tf = p.mass_kg, p.wheelbase_m, p.cog_x_m, self.b_m, p.track_front_m
        cap_f, cap_r = (capy[0] + capy[1], capy[2] + capy[3]) if caps is None else caps
        if not o.yaw_balance:
            uy = (m * ay - syf - syr) / (cap_f + cap_r)
            return m * ay * b / L - syf, m * ay * a / L - syr, uy, uy
        cos_d = np.cos(delta) if o.steer_projection else 1.0
        s_f = (capy[0] - capy[1]) / (capy[0] + capy[1]) if o.track_yaw and o.steer_projection else 0.0
        fyf = (m * ay * b - L * syf) / (L * cos_d - 0.5 * tf * s_f * np.sin(delta))
        fyr = m * ay - syf - syr - fyf * cos_d
        return fyf, fyr, fyf / cap_f, fyr / cap_r

    def capped_drive_share(self, fz_n, uy, v_m_s):
        """Share of a driven wheel's pure peak ``mu_x Fz`` its slip cap leaves at lateral usage ``uy`` [-], or None.

        The workbook's MF5.2 table ``T(kappa_cap, u)`` (bilinear, held at its edges) at the cap mapped
        onto the static load's curve (``kappa_cap B(Fz) / B``, as :meth:`drive_grip_fraction_at`), as
        ``T(kappa, u) / T(kappa, 0)`` times the simple curve's share at the cap; where the cap lies at
        or beyond the peak slip, the ellipse's ``sqrt(1 - u^2)``. None where the option is off, there
        is no cap or no table.
        """
        o = self.options
        table = self.params.tyre_rear.drive_limit
        if not (o.combined_drive_limit and o.combined_slip) or table is None:
            return None
        lim = o.drive_slip_limit
        if o.drive_slip_profile is not None and v_m_s is not None:
            lim = np.interp(
                v_m_s, np.asarray(o.drive_slip_profile[0], float), np.asarray(o.drive_slip_profile[1], float)
            )
        if lim is None:
            return None
        caps, usages, share = table
        k_eq = np.broadcast_to(lim * self._drive_b_ratio(fz_n), np.shape(uy))
        u = np.clip(uy, usages[0], usages[-1])
        kc = np.clip(k_eq, caps[0], caps[-1])
        i = np.clip(np.searchsorted(caps, kc) - 1, 0, caps.size - 2)
        j = np.clip(np.searchsorted(usages, u) - 1, 0, usages.size - 2)
        wi = (kc - caps[i]) / (caps[i + 1] - caps[i])
        wj = (u - usages[j]) / (usages[j + 1] - usages[j])

        def along_caps(jj):
            return (1.0 - wi) * share[i, jj] + wi * share[i + 1, jj]

        t_u = (1.0 - wj) * along_caps(j) + wj * along_caps(j + 1)
        t_0 = along_caps(0)
        ellipse = np.sqrt(np.clip(1.0 - np.asarray(uy) ** 2, 0.0, None))
        capped = self.drive_grip_fraction_at(fz_n, v_m_s) * t_u / np.maximum(t_0, 1e-9)
        return np.where(k_eq >= self._k_peak_x, ellipse, capped)

    def _drive(self, v, ax, fx_need, roll_r, capx, fzc, Fr, m_rot_driven, mux=None, uy=None):
        """The rear axle's drive against its grip (a traction control's slip cap) and the traction curve.

        Returns ``(fd_tyre, u_grip_drive, kap, u_power)``: the driven tyres' force [N] (the driveline's
        torque, less what spins up the driven wheels and the engine, ``m_rot_driven`` [kg], whose
        inertia torque comes from the engine, not through the road, and less the driven wheels'
        rolling-resistance moment ``roll_r`` [N]); their grip usage [-] with an open differential
        (each wheel half the force, against what its slip cap leaves); the driven wheels' mean slip
        ratio [-] (the carrier turns at the wheels' mean); the usage of the traction curve [-].
        """
        o = self.options
        drive = fx_need >= 0
        fd = np.where(drive, fx_need, 0.0)
        fd_tyre = np.where(drive, fx_need - m_rot_driven * ax - roll_r, 0.0)
        shares = None if uy is None else [self.capped_drive_share(fzc[i], uy[i], v) for i in (2, 3)]
        if shares is None or shares[0] is None:
            cap_drive = 2.0 * np.minimum(
                capx[2] * self.drive_grip_fraction_at(fzc[2], v), capx[3] * self.drive_grip_fraction_at(fzc[3], v)
            )
        else:
            cap_drive = 2.0 * np.minimum(mux[2] * fzc[2] * shares[0], mux[3] * fzc[3] * shares[1])
        u_grip_drive = fd_tyre / np.maximum(cap_drive, 1e-9)
        if o.wheel_slip:
            kap = 0.5 * sum(self.drive_slip_ratio(0.5 * fd_tyre / np.maximum(capx[i], 1e-9), fzc[i]) for i in (2, 3))
        else:
            kap = np.zeros_like(v)
        trac = self.traction_force(v, kap, self.driven_loaded_radius(Fr) if o.loaded_radius else None)
        u_power = fd / np.maximum(trac, 1e-9)
        return fd_tyre, u_grip_drive, kap, u_power

    def _brake_split(self, fx_need, fd_tyre, capx):
        """Brake usage [-] and the axles' longitudinal forces [N] ``(u_brake, fx_front, fx_rear)``.

        Braking: each axle up to the smaller of its brakes and its grip (per-wheel capacities ``capx``
        [N]), shared by the brakes' torque share; driving: the driven tyres' force ``fd_tyre`` [N].
        """
        drive = fx_need >= 0
        bf_max, br_max = self._brake_force_max
        cap_axle_f = 2.0 * np.minimum(capx[0], capx[1])
        cap_axle_r = 2.0 * np.minimum(capx[2], capx[3])
        cf, cr = np.minimum(cap_axle_f, bf_max), np.minimum(cap_axle_r, br_max)
        fb = np.where(drive, 0.0, -fx_need)
        u_brake = fb / np.maximum(cf + cr, 1e-9)
        fxf_b = np.minimum(self.brake_share_front * fb, cf)
        fxr_b = np.minimum(fb - fxf_b, cr)
        fxf_b = fb - fxr_b
        return u_brake, np.where(drive, 0.0, -fxf_b), np.where(drive, fd_tyre, -fxr_b)

    def _attitude(self, v, ay, usages, fx_axles, mux, fzc, capy, left):
        """Mean steer and body slip ``(delta, beta)`` [rad] from the axles' slip angles.

        ``usages`` are the axles' lateral usages against ``capy * left`` (the wheels' pure peaks
        ``capy`` [N] times the share ``left`` their own Fx leave, :meth:`_lateral_room`), ``fx_axles``
        the axles' longitudinal forces [N]. Each axle's slip angle at its capacity-weighted wheel load
        (the loaded wheel sets the peak); with ``combined_slip_angle`` the lateral curve scaled by what
        the longitudinal force leaves of the ellipse (per wheel with ``wheel_lateral_split``: the
        usage as it is; else the axle's), without it the pure curve's angle at the same force.
        """
        o = self.options
        L, b = self.params.wheelbase_m, self.b_m
        uyf, uyr = usages
        fx_front, fx_rear = fx_axles
        v2 = np.maximum(v**2, 1e-6)
        cap = capy * left
        fz_eff_f = (cap[0] * fzc[0] + cap[1] * fzc[1]) / (cap[0] + cap[1])
        fz_eff_r = (cap[2] * fzc[2] + cap[3] * fzc[3]) / (cap[2] + cap[3])
        if o.wheel_lateral_split and o.combined_slip:
            # the usages are against what each wheel's own Fx leaves; the pure curve's usage is smaller
            combined = o.combined_slip_angle
            scale_f = 1.0 if combined else (capy[0] + capy[1]) / (cap[0] + cap[1])
            scale_r = 1.0 if combined else (capy[2] + capy[3]) / (cap[2] + cap[3])
        elif o.combined_slip and o.combined_slip_angle:
            uxf = np.abs(fx_front) / np.maximum(mux[0] * fzc[0] + mux[1] * fzc[1], 1e-9)
            uxr = np.abs(fx_rear) / np.maximum(mux[2] * fzc[2] + mux[3] * fzc[3], 1e-9)
            scale_f = np.sqrt(np.clip(1.0 - uxf**2, 1e-6, None))
            scale_r = np.sqrt(np.clip(1.0 - uxr**2, 1e-6, None))
        else:
            scale_f = scale_r = 1.0
        alpha_f = self._slip_angle(0, uyf / scale_f, fz_eff_f)
        alpha_r = self._slip_angle(1, uyr / scale_r, fz_eff_r)
        delta = np.clip(L * ay / v2 + alpha_f - alpha_r, -0.6, 0.6)
        beta = np.clip(alpha_r - b * ay / v2, -0.6, 0.6)
        return delta, beta
