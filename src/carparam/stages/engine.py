"""Engine analysis: wheel-torque envelope of a combustion powertrain from its engine map.

Method 1 of the acceleration analysis (thesis, sec. 4.1.1). The full-throttle curve of the 2-D
engine map (torque versus engine speed and throttle) is taken to the driven wheels through every
gear; the ideal upshift from gear i to gear i+1 is the exact crossing of the two wheel-torque
curves, and the envelope follows each gear between its shift points.

Formulas (per gear g, overall ratio ``N_g = i_g * i_final * i_primary``)::

    wheel speed  omega_w = omega_e / N_g          [rad/s]   (omega_e = n_e * pi / 30)
    wheel torque tau_w   = tau_e * N_g * eta      [N m]     (eta acts on torque only)

Both gear curves are piecewise linear in wheel speed (linear between the map's speed points).
Their difference is piecewise linear on the merged breakpoints of the two curves, so its root is
solved exactly on the segment where it changes sign (no grid search as ``min |f_i - f_i+1|``).

Shift rules, for consecutive gears i and i+1 (1-based) over the overlap of their speed ranges:

* the first point where ``f_i - f_i+1`` goes from positive to zero or negative is the shift:
  the envelope is continuous there (both gears give the same torque);
* if gear i stays above gear i+1 over the whole overlap (they never cross), gear i is held to the
  map's last speed and the shift happens there: the envelope jumps down to gear i+1's torque at
  that wheel speed (``wheel_speed`` then holds that speed twice, gear i's value first);
* if gear i+1 is already above gear i where the overlap starts (a very close ratio step and a
  falling low-speed torque), the shift is at gear i+1's first speed and the envelope jumps up.

References
----------
OpenLAP / OpenVEHICLE (M. Halkiopoulos, github.com/mc12027/OpenLAP-Lap-Time-Simulator) builds the
same envelope as the maximum of the gear curves on a speed grid; here the crossings are exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from carparam.errors import InputFileError, VehicleParameterError
from carparam.results import Curve, ParameterValue, StageResult
from carparam.stage import Stage, StageInputs
from carparam.units import from_si, to_si

__all__ = [
    "DEFAULTS",
    "EngineCurve",
    "WheelTorqueEnvelope",
    "full_throttle_curve",
    "wheel_torque_envelope",
    "plot_wheel_torque_per_gear",
]

RPM_TO_RAD_S = to_si(1.0, "rpm")  # the one rpm factor: carparam.units (pint)

#: Defaults of the engine analysis (one place).
DEFAULTS: dict = {
    "full_throttle": 1.0,  # throttle position taken as "full" [1]
    "throttle_tolerance": 1e-9,  # a map column within this of full throttle is taken as is [1]
    "plot_dpi": 120,
}


@dataclass(frozen=True)
class EngineCurve:
    """Full-throttle engine torque curve.

    Attributes
    ----------
    engine_speed_rpm : numpy.ndarray
        Engine speed, strictly increasing [rpm].
    engine_torque_nm : numpy.ndarray
        Engine torque at full throttle [N m].
    """

    engine_speed_rpm: np.ndarray
    engine_torque_nm: np.ndarray


@dataclass(frozen=True)
class WheelTorqueEnvelope:
    """Wheel-torque envelope over all gears with ideal (crossing) shifts.

    Attributes
    ----------
    wheel_speed : numpy.ndarray
        Wheel speed of the envelope points, non-decreasing; a speed appears twice at a shift
        where the envelope jumps [rad/s].
    wheel_torque : numpy.ndarray
        Envelope wheel torque (driven axle, both wheels together) [N m].
    gear : numpy.ndarray
        Gear of each envelope point (int, 1-based); a crossing point belongs to the higher gear.
    shift_wheel_speed : numpy.ndarray
        Wheel speed of each upshift i -> i+1, length n_gears - 1 [rad/s].
    shift_engine_speed : numpy.ndarray
        Engine speed of the gear being left at each upshift, length n_gears - 1 [rpm].
    shift_crossed : numpy.ndarray
        True where the upshift is a crossing of the two curves (envelope continuous), False where
        the curves never cross and the shift is at a range end (envelope jumps).
    gear_wheel_speed : numpy.ndarray
        Per-gear wheel speed curves, shape (n_gears, n_points) [rad/s].
    gear_wheel_torque : numpy.ndarray
        Per-gear wheel torque curves, shape (n_gears, n_points) [N m].
    gear_ratios : numpy.ndarray
        Gear ratios used [1].
    overall_ratios : numpy.ndarray
        gear x final drive x primary ratio per gear [1].
    """

    wheel_speed: np.ndarray
    wheel_torque: np.ndarray
    gear: np.ndarray
    shift_wheel_speed: np.ndarray
    shift_engine_speed: np.ndarray
    shift_crossed: np.ndarray
    gear_wheel_speed: np.ndarray
    gear_wheel_torque: np.ndarray
    gear_ratios: np.ndarray
    overall_ratios: np.ndarray

    @property
    def n_gears(self) -> int:
        """Number of gears."""
        return int(self.gear_ratios.size)

    def gear_at(self, wheel_speed_rad_s) -> np.ndarray:
        """Gear engaged by the envelope at given wheel speeds (1-based, int).

        At a shift speed itself the higher gear is returned.
        """
        w = np.asarray(wheel_speed_rad_s, dtype=float)
        return np.searchsorted(self.shift_wheel_speed, w, side="right") + 1

    def torque_at(self, wheel_speed_rad_s) -> np.ndarray:
        """Envelope wheel torque at given wheel speeds [N m].

        Interpolates the curve of the gear engaged at each speed (higher gear at a shift speed);
        outside the envelope's speed range the end values of the first/last gear are held.
        """
        w = np.asarray(wheel_speed_rad_s, dtype=float)
        g = self.gear_at(w)
        out = np.empty(w.shape, dtype=float)
        for k in range(self.n_gears):
            sel = g == k + 1
            if np.any(sel):
                out[sel] = np.interp(w[sel], self.gear_wheel_speed[k], self.gear_wheel_torque[k])
        return out


def _as_1d(name: str, value) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 1:
        raise InputFileError(f"{name}: shape {arr.shape}; expected a 1-D array")
    return arr


def _check_strictly_increasing(name: str, arr: np.ndarray, unit: str) -> None:
    if arr.size < 2:
        raise InputFileError(f"{name}: {arr.size} point(s); expected at least 2")
    if not np.all(np.isfinite(arr)):
        k = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise InputFileError(f"{name}[{k}] = {arr[k]} {unit}; expected a finite number")
    bad = np.flatnonzero(np.diff(arr) <= 0)
    if bad.size:
        k = int(bad[0])
        raise InputFileError(
            f"{name} not strictly increasing: {name}[{k}] = {arr[k]:g} {unit}, "
            f"{name}[{k + 1}] = {arr[k + 1]:g} {unit}; expected strictly increasing values"
        )


def full_throttle_curve(speed_rpm, throttle, torque_map, *, full_throttle: float | None = None) -> EngineCurve:
    """Take the full-throttle torque curve out of a 2-D engine map.

    Parameters
    ----------
    speed_rpm : array_like, shape (n,)
        Engine speed breakpoints, strictly increasing [rpm].
    throttle : array_like, shape (m,)
        Throttle breakpoints, strictly increasing [1] (0 closed, 1 full).
    torque_map : array_like, shape (n, m)
        Engine torque at each (speed, throttle) [N m].
    full_throttle : float, optional
        Throttle taken as full (default ``DEFAULTS["full_throttle"]`` = 1); linearly
        interpolated between the two neighbouring throttle columns if not a breakpoint.

    Returns
    -------
    EngineCurve

    Raises
    ------
    InputFileError
        Speed or throttle not strictly increasing, shape mismatch, NaN in the map, or full
        throttle outside the throttle range.
    """
    full = DEFAULTS["full_throttle"] if full_throttle is None else float(full_throttle)
    speed = _as_1d("engine map speed", speed_rpm)
    thr = _as_1d("engine map throttle", throttle)
    _check_strictly_increasing("engine map speed", speed, "rpm")
    if thr.size == 1:
        if not np.isfinite(thr[0]):
            raise InputFileError(f"engine map throttle[0] = {thr[0]}; expected a finite number")
    else:
        _check_strictly_increasing("engine map throttle", thr, "")
    tmap = np.asarray(torque_map, dtype=float)
    if tmap.shape != (speed.size, thr.size):
        raise InputFileError(
            f"engine map torque: shape {tmap.shape}; expected ({speed.size}, {thr.size}) (speed x throttle)"
        )
    if not np.all(np.isfinite(tmap)):
        i, j = (int(x[0]) for x in np.nonzero(~np.isfinite(tmap)))
        raise InputFileError(
            f"engine map torque[{i}, {j}] = {tmap[i, j]} N m (speed {speed[i]:g} rpm, "
            f"throttle {thr[j]:g}); expected a finite number"
        )
    tol = DEFAULTS["throttle_tolerance"]
    if full < thr[0] - tol or full > thr[-1] + tol:
        raise InputFileError(
            f"engine map throttle range [{thr[0]:g}, {thr[-1]:g}] does not contain full "
            f"throttle {full:g}; expected it to"
        )
    j = int(np.argmin(np.abs(thr - full)))
    if abs(thr[j] - full) <= tol:
        torque = tmap[:, j].copy()
    else:
        k = int(np.clip(np.searchsorted(thr, full) - 1, 0, thr.size - 2))
        a = (full - thr[k]) / (thr[k + 1] - thr[k])
        torque = (1 - a) * tmap[:, k] + a * tmap[:, k + 1]
    return EngineCurve(speed.copy(), torque)


#: Relative wheel-speed offset of the first point of a gear whose torque steps at the upshift (no
#: crossing): 1e-9 keeps the speeds strictly increasing through 15 significant digits (Excel) [1].
ENVELOPE_STEP_REL = 1e-9


def _first_crossing(wa, ta, wb, tb):
    """First root of f_a - f_b (from > 0 to <= 0) on the overlap of two piecewise-linear curves.

    Returns ``(speed, kind)`` with kind ``"cross"``, ``"none"`` (f_a > f_b over the overlap) or
    ``"start"`` (f_a <= f_b already at the overlap start).
    """
    lo, hi = max(wa[0], wb[0]), min(wa[-1], wb[-1])
    # merged breakpoints inside the overlap: the difference is linear between consecutive ones
    x = np.concatenate(([lo], wa[(wa > lo) & (wa < hi)], wb[(wb > lo) & (wb < hi)], [hi]))
    x = np.unique(x)
    d = np.interp(x, wa, ta) - np.interp(x, wb, tb)
    if d[0] <= 0.0:
        return lo, "start"
    nonpos = np.flatnonzero(d <= 0.0)
    if nonpos.size == 0:
        return wa[-1], "none"
    k = int(nonpos[0])  # d[k-1] > 0 >= d[k]: exact root of the linear piece
    x0, x1, d0, d1 = x[k - 1], x[k], d[k - 1], d[k]
    return x0 + (x1 - x0) * d0 / (d0 - d1), "cross"


def wheel_torque_envelope(
    engine_speed_rpm, engine_torque_nm, gear_ratios, final_drive, primary_ratio=1.0, efficiency=1.0
) -> WheelTorqueEnvelope:
    """Wheel-torque envelope over all gears with shifts at the exact curve crossings.

    Parameters
    ----------
    engine_speed_rpm : array_like, shape (n,)
        Engine speed of the full-throttle curve, strictly increasing [rpm].
    engine_torque_nm : array_like, shape (n,)
        Full-throttle engine torque [N m].
    gear_ratios : array_like, shape (n_gears,)
        Gearbox ratios, first gear first, strictly decreasing, at least 2 [1].
    final_drive : float
        Final-drive ratio, > 0 [1].
    primary_ratio : float, optional
        Primary (engine to gearbox) ratio, > 0 [1].
    efficiency : float, optional
        Driveline efficiency on torque, in (0, 1] [1].

    Returns
    -------
    WheelTorqueEnvelope

    Raises
    ------
    InputFileError
        Engine speed not strictly increasing or NaN in the curve.
    VehicleParameterError
        Fewer than 2 gears, gear ratios not strictly decreasing or not positive, final drive or
        primary ratio not positive, efficiency outside (0, 1], or consecutive gears whose speed
        ranges do not overlap.
    """
    speed, torque = _engine_curve(engine_speed_rpm, engine_torque_nm)
    ratios, eta = _driveline(gear_ratios, final_drive, primary_ratio, efficiency)
    overall = ratios * float(final_drive) * float(primary_ratio)
    omega_e = speed * RPM_TO_RAD_S
    gw = omega_e[None, :] / overall[:, None]  # (n_gears, n)
    gt = torque[None, :] * overall[:, None] * eta  # (n_gears, n)
    shift_w, crossed = _shift_points(gw, gt, ratios, speed)
    shift_e = shift_w * overall[:-1] / RPM_TO_RAD_S
    wheel_speed, wheel_torque, gear = _assemble_envelope(gw, gt, shift_w, crossed)
    return WheelTorqueEnvelope(
        wheel_speed, wheel_torque, gear, shift_w, shift_e, crossed, gw, gt, ratios.copy(), overall
    )


def _engine_curve(engine_speed_rpm, engine_torque_nm) -> tuple[np.ndarray, np.ndarray]:
    """The full-throttle curve as arrays ``(speed [rpm], torque [N m])``, checked.

    Raises InputFileError for a speed not strictly increasing, a torque of another length or a
    torque that is not finite.
    """
    speed = _as_1d("engine map speed", engine_speed_rpm)
    torque = _as_1d("engine map torque", engine_torque_nm)
    _check_strictly_increasing("engine map speed", speed, "rpm")
    if torque.shape != speed.shape:
        raise InputFileError(f"engine map torque: {torque.size} points; expected {speed.size} (one per speed)")
    if not np.all(np.isfinite(torque)):
        k = int(np.flatnonzero(~np.isfinite(torque))[0])
        raise InputFileError(
            f"engine map torque[{k}] = {torque[k]} N m (speed {speed[k]:g} rpm); expected a finite number"
        )
    return speed, torque


def _driveline(gear_ratios, final_drive, primary_ratio, efficiency) -> tuple[np.ndarray, float]:
    """The gear ratios [1] as an array and the driveline efficiency [1], checked.

    Raises VehicleParameterError for fewer than 2 gears, ratios not finite, not positive or not
    strictly decreasing, a final drive or primary ratio not > 0, an efficiency outside (0, 1].
    """
    ratios = np.atleast_1d(np.asarray(gear_ratios, dtype=float))
    if ratios.ndim != 1 or ratios.size < 2:
        raise VehicleParameterError(f"gear ratios: {ratios.size} gear(s) given; expected at least 2")
    if not np.all(np.isfinite(ratios)) or np.any(ratios <= 0):
        k = int(np.flatnonzero(~(np.isfinite(ratios) & (ratios > 0)))[0])
        raise VehicleParameterError(f"gear ratio of gear {k + 1} = {ratios[k]}; expected a finite number > 0")
    bad = np.flatnonzero(np.diff(ratios) >= 0)
    if bad.size:
        k = int(bad[0])
        raise VehicleParameterError(
            f"gear ratios not strictly decreasing: gear {k + 1} = {ratios[k]:g}, gear {k + 2} = "
            f"{ratios[k + 1]:g}; expected each gear's ratio below the previous one"
        )
    for name, value in (("final drive", final_drive), ("primary ratio", primary_ratio)):
        v = float(value)
        if not np.isfinite(v) or v <= 0:
            raise VehicleParameterError(f"{name} = {v:g}; expected a finite number > 0")
    eta = float(efficiency)
    if not np.isfinite(eta) or eta <= 0 or eta > 1:
        raise VehicleParameterError(f"driveline efficiency = {eta:g}; expected 0 < efficiency <= 1")
    return ratios, eta


def _shift_points(
    gw: np.ndarray, gt: np.ndarray, ratios: np.ndarray, speed: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Upshift wheel speeds [rad/s] and whether each is a crossing of the two gears' curves.

    ``gw``, ``gt``: wheel speed [rad/s] and torque [N m] per gear (rows) along the engine curve
    ``speed`` [rpm]. Raises VehicleParameterError when consecutive gears do not overlap in wheel
    speed or a gear is never the best one (shift speeds not increasing).
    """
    n_gears = ratios.size
    shift_w = np.empty(n_gears - 1)
    crossed = np.zeros(n_gears - 1, dtype=bool)
    for i in range(n_gears - 1):
        if gw[i + 1, 0] >= gw[i, -1]:
            raise VehicleParameterError(
                f"gears {i + 1} and {i + 2} do not overlap in wheel speed (gear {i + 1} ends at "
                f"{gw[i, -1]:.4g} rad/s, gear {i + 2} starts at {gw[i + 1, 0]:.4g} rad/s): ratio step "
                f"{ratios[i] / ratios[i + 1]:.4g}; expected below the engine speed span "
                f"{speed[-1] / speed[0]:.4g}"
            )
        w, kind = _first_crossing(gw[i], gt[i], gw[i + 1], gt[i + 1])
        shift_w[i] = w
        crossed[i] = kind == "cross"
    if np.any(np.diff(shift_w) <= 0):
        k = int(np.flatnonzero(np.diff(shift_w) <= 0)[0])
        raise VehicleParameterError(
            f"gear {k + 2} is never the best gear: shift {k + 1}->{k + 2} at {shift_w[k]:.4g} rad/s is not "
            f"below shift {k + 2}->{k + 3} at {shift_w[k + 1]:.4g} rad/s; expected increasing shift speeds "
            "(check the gear ratios)"
        )
    return shift_w, crossed


def _assemble_envelope(
    gw: np.ndarray, gt: np.ndarray, shift_w: np.ndarray, crossed: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The envelope ``(wheel speed [rad/s], wheel torque [N m], gear)``: each gear from its start to its end.

    A gear runs from the previous shift to the next. Where the curves do not cross (an upshift on
    the rev limit, or at the start of the overlap), the wheel torque steps at the shift: gear k+1's
    first point lies ``ENVELOPE_STEP_REL`` above the shift speed, so the published curve keeps
    strictly increasing wheel speeds and interpolates as the step it is.
    """
    n_gears = gw.shape[0]
    ws, ts, gs = [], [], []
    for k in range(n_gears):
        start = gw[k, 0] if k == 0 else shift_w[k - 1]
        end = gw[k, -1] if k == n_gears - 1 else shift_w[k]
        inner = gw[k][(gw[k] > start) & (gw[k] < end)]
        first = start if k == 0 or crossed[k - 1] else start * (1.0 + ENVELOPE_STEP_REL)
        pts = np.concatenate(([first], inner, [end]))
        tq = np.interp(pts, gw[k], gt[k])
        if k < n_gears - 1 and crossed[k]:
            pts, tq = pts[:-1], tq[:-1]  # the crossing point is emitted by gear k+1
        ws.append(pts)
        ts.append(tq)
        gs.append(np.full(pts.size, k + 1, dtype=int))
    return np.concatenate(ws), np.concatenate(ts), np.concatenate(gs)


def plot_wheel_torque_per_gear(result: WheelTorqueEnvelope, path, *, title: str | None = None):
    """Plot wheel torque per gear, the shift points and the envelope on top.

    Parameters
    ----------
    result : WheelTorqueEnvelope
        Output of :func:`wheel_torque_envelope`.
    path : str or os.PathLike
        Image file to write (format from the suffix, e.g. ``.png``).
    title : str, optional
        Figure title.

    Returns
    -------
    pathlib.Path
        The file written.
    """
    from carparam.io.figures import new_figure, save_figure

    fig = new_figure(figsize=(8, 5))
    ax = fig.subplots()
    for k in range(result.n_gears):
        ax.plot(result.gear_wheel_speed[k], result.gear_wheel_torque[k], lw=1.0, alpha=0.7, label=f"gear {k + 1}")
    ax.plot(result.wheel_speed, result.wheel_torque, color="k", lw=2.2, label="envelope")
    st = result.torque_at(result.shift_wheel_speed)
    before = np.array(
        [
            np.interp(w, result.gear_wheel_speed[k], result.gear_wheel_torque[k])
            for k, w in enumerate(result.shift_wheel_speed)
        ]
    )
    ax.plot(result.shift_wheel_speed, before, "o", mfc="none", mec="r", ms=8, label="upshift")
    ax.plot(result.shift_wheel_speed, st, "r.", ms=5)
    for k, (w, n) in enumerate(zip(result.shift_wheel_speed, result.shift_engine_speed)):
        ax.annotate(
            f"{k + 1}-{k + 2}\n{n:.0f} rpm", (w, before[k]), textcoords="offset points", xytext=(4, 6), fontsize=7
        )
    ax.set_xlabel("wheel speed [rad/s]")
    ax.set_ylabel("wheel torque [N m]")
    ax.set_title(title or "Wheel torque per gear and envelope")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    return save_figure(fig, path, dpi=DEFAULTS["plot_dpi"])


# ----------------------------------------------------------------------------- stage


#: the vehicle parameters :func:`envelope_from_vehicle` reads
ENVELOPE_PARAMETERS = (
    "engine.speed",
    "engine.throttle",
    "engine.torque",
    "drivetrain.gear_ratios",
    "drivetrain.final_drive",
    "drivetrain.primary_ratio",
    "drivetrain.efficiency",
)


def envelope_from_vehicle(vehicle) -> WheelTorqueEnvelope:
    """The wheel-torque envelope of a vehicle's engine map, gears, final drive and efficiency.

    Parameters
    ----------
    vehicle : carparam.io.vehicle.VehicleParameters
        ``engine.speed`` [rad/s], ``engine.throttle``, ``engine.torque`` [N m], ``drivetrain.*``.
    """
    curve = full_throttle_curve(
        from_si(vehicle["engine.speed"], "rpm"), vehicle["engine.throttle"], vehicle["engine.torque"]
    )
    return wheel_torque_envelope(
        curve.engine_speed_rpm,
        curve.engine_torque_nm,
        vehicle["drivetrain.gear_ratios"],
        vehicle["drivetrain.final_drive"],
        vehicle["drivetrain.primary_ratio"],
        vehicle["drivetrain.efficiency"],
    )


#: a hybrid's driven-axle motor and its deployment rule (vehicle XML / car.toml overrides)
HYBRID_MOTOR = (
    "hybrid.motor_max_torque",
    "hybrid.motor_max_power",
    "hybrid.motor_energy_max",
    "hybrid.motor_speed_min",
    "hybrid.motor_speed_max",
)
_MOTOR_KEYS = (
    ("motor_max_torque", "N.m", "electric motor: largest torque at the driven wheels"),
    ("motor_max_power", "W", "electric motor: deployment power limit at the driven wheels"),
    ("motor_energy_max", "J", "electric motor: energy budget per lap, counted at the driven wheels"),
    ("motor_speed_min", "m/s", "electric motor: lowest vehicle speed it deploys at"),
    ("motor_speed_max", "m/s", "electric motor: highest vehicle speed it deploys at"),
)


def motor_parameters(vehicle, source: str) -> dict:
    """The published motor keys of a car with a motor (``hybrid.motor_max_torque`` and ``_power`` > 0); else none.

    The vehicle reader has already refused a motor without its energy budget or speed window
    (:func:`carparam.io.vehicle.read_vehicle`).
    """
    if not (
        float(vehicle.get("hybrid.motor_max_torque") or 0.0) > 0
        and float(vehicle.get("hybrid.motor_max_power") or 0.0) > 0
    ):
        return {}
    return {
        key: ParameterValue(float(vehicle[name]), unit, text, source)
        for name, (key, unit, text) in zip(HYBRID_MOTOR, _MOTOR_KEYS)
    }


def closed_throttle_wheel_torque(vehicle, env: WheelTorqueEnvelope) -> np.ndarray | None:
    """The engine's drag at closed throttle at the driven wheels, at each envelope point [N m] (< 0: drag).

    ``eta N_g T_e(w N_g, 0)`` with ``N_g`` the overall ratio of the envelope's gear at that point,
    ``T_e(., 0)`` the XML engine map's throttle-0 column (``engine.throttle`` must start at 0;
    None otherwise) and ``eta`` the drivetrain efficiency, as the wheel-torque curve carries it.
    """
    thr = np.atleast_1d(np.asarray(vehicle["engine.throttle"], dtype=float))
    if thr[0] != 0.0:
        return None
    t0 = np.asarray(vehicle["engine.torque"], dtype=float)[:, 0]
    ratios = (
        np.asarray(vehicle["drivetrain.gear_ratios"], dtype=float)
        * float(vehicle["drivetrain.final_drive"])
        * float(vehicle["drivetrain.primary_ratio"])
    )
    n = ratios[np.asarray(env.gear, dtype=int) - 1]
    engine_speed = np.asarray(env.wheel_speed, dtype=float) * n  # [rad/s]
    return (
        float(vehicle["drivetrain.efficiency"])
        * n
        * np.interp(engine_speed, np.asarray(vehicle["engine.speed"], dtype=float), t0)
    )


class EngineStage(Stage):
    """Full-throttle wheel-torque envelope with exact shift points, from the XML's engine map."""

    name = "engine"
    description = "vehicle XML engine map, gears, final drive -> wheel-torque envelope, ideal shifts"
    files = ("vehicle_xml", "vehicle_mapping")
    vehicle_values = (*ENVELOPE_PARAMETERS, "engine.inertia", "drivetrain.shift_time", *HYBRID_MOTOR)

    def run(self, inputs: StageInputs, options) -> StageResult:
        env = envelope_from_vehicle(inputs.car.vehicle)
        src = "engine map x gear x final drive x primary x efficiency; exact crossings"
        w = env.wheel_speed.tolist()

        def curve(y, unit, text):
            return Curve(
                "wheel_speed", w, "rad/s", y, unit, text, src, x_description="wheel speed of the traction envelope"
            )

        v = inputs.car.vehicle
        xml = "vehicle XML"
        params = {
            "shift_engine_speed": ParameterValue(
                env.shift_engine_speed.tolist(), "rpm", "engine speed at each ideal upshift", src
            ),
            "shift_wheel_speed": ParameterValue(
                env.shift_wheel_speed.tolist(), "rad/s", "wheel speed at each ideal upshift", src
            ),
            # the drivetrain as the lap-time model needs it (rotating inertia, shift losses)
            "gear_ratios": ParameterValue(
                [float(g) for g in v["drivetrain.gear_ratios"]],
                "1",
                "gearbox ratio of each gear (engine over gearbox output speed)",
                xml,
            ),
            "final_drive": ParameterValue(float(v["drivetrain.final_drive"]), "1", "final drive ratio", xml),
            "primary_ratio": ParameterValue(float(v["drivetrain.primary_ratio"]), "1", "primary reduction ratio", xml),
            "drivetrain_efficiency": ParameterValue(
                float(v["drivetrain.efficiency"]), "1", "drivetrain efficiency (acts on torque)", xml
            ),
        }
        for key, name, unit, text in (
            ("engine.inertia", "engine_inertia", "kg.m2", "engine rotating inertia at the crankshaft"),
            ("drivetrain.shift_time", "shift_time", "s", "time of one upshift (no drive)"),
        ):
            value = v.get(key)
            if value is not None:  # optional in the XML: published when given
                params[name] = ParameterValue(float(value), unit, text, xml)
        params.update(motor_parameters(v, "vehicle XML hybrid.* (or car.toml [vehicle_overrides])"))
        return StageResult(
            "engine",
            parameters=params,
            curves={
                "wheel_torque": curve(
                    env.wheel_torque.tolist(), "N.m", "maximum driven-axle wheel torque (ideal shifts)"
                ),
                "gear": curve(env.gear.astype(float).tolist(), "1", "gear in use at each envelope point"),
                **self._drag_curve(v, env, curve),
            },
            metrics={"n_shifts": int(env.shift_engine_speed.size)},
            detail=env,
        )

    @staticmethod
    def _drag_curve(vehicle, env, curve) -> dict:
        """A hybrid's closed-throttle drag curve: it sets the motor's share of a part-load drive."""
        drag = closed_throttle_wheel_torque(vehicle, env) if motor_parameters(vehicle, "") else None
        if drag is None:
            return {}
        text = "engine drag at closed throttle at the driven wheels (envelope gear; the motor's part-load share)"
        return {"closed_throttle_wheel_torque": curve(drag.tolist(), "N.m", text)}

    def figures(self, result: StageResult, folder) -> list:
        from pathlib import Path

        return [
            plot_wheel_torque_per_gear(
                result.detail, Path(folder) / "wheel_torque_per_gear.png", title="wheel torque per gear"
            )
        ]


STAGE = EngineStage()
