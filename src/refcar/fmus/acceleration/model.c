/* model.c: straight-line full-throttle acceleration experiment of the reference car.
 *
 * States (locals st_*): vehicle speed v, driven-wheel speed ww, engine speed we, distance x,
 * motor energy used; discrete: gear, shift phase + its timer, clutch locked flag, last
 * acceleration (for the load transfer). Integrated with fixed-step RK4 sub-steps of at most
 * max_substep inside each communication step; discrete modes are updated between sub-steps.
 *
 * Driveline (N = gear ratio x final drive x primary ratio, eta = efficiency on torque):
 *   clutch locked : we = N ww,   (I_w + eta N^2 I_e) dww/dt = eta N T_e + T_m - R Fx
 *                   T_cl = T_e - I_e N dww/dt  (unlocks when |T_cl| > c T_cap)
 *   clutch slipping: T_cl = c T_cap sgn(we - N ww)
 *                   I_e dwe/dt = T_e - T_cl,  I_w dww/dt = eta N T_cl + T_m - R Fx
 *                   (locks when the slip speed changes sign and the locked torque fits)
 *   vehicle       : (m + I_f / R_f^2) dv/dt = Fx - F_drag - F_roll
 * Rolling resistance (tyre_rolling_law = 0): F_roll = rolling_resistance (m g + downforce) on the
 * body; tyre_rolling_law = 1, the full-vehicle model's law: each axle's MF-Tyre moment
 * My = R0 Fz (QSY1 + QSY3 |v / LONGVL| + QSY4 (v / LONGVL)^4) on its wheels (the rear's in the
 * driven-axle equation, the front's as My_f / R_l,f on the body), the loaded radius
 * R_l = R0 - Fz / Cz as the lever of Fx (R Fx above) and the effective rolling radius at the wheel
 * load as the slip radius (R in kappa), the front inertia I_f / (R_e,f R_l,f).
 * Tyre: MF5.2 pure longitudinal Fx0 per driven tyre (see ../shared/reference/MF52_EQUATIONS.md),
 * at the static inclination tyre_inclination (0: zero camber), E clipped to <= 1, Fz = half the rear axle load:
 *   Fz_r = m g lf / L + m a h / L + 0.5 rho ClA_r v^2   (a = acceleration of the previous sub-step)
 * Upshift when the engaged gear's engine speed N ww (the engine speed once the clutch is locked; not the
 * engine of a clutch still slipping after the last shift) >= upshift_rpm[gear]: clutch opens (ramp, throttle cut), gear changes
 * with the clutch open, clutch re-engages (ramp, full throttle) and slips until synchronised.
 * Motor (hybrid_enabled = 1): T_m = min(T_max_wheel, P_max / ww) while v is inside the speed window
 * and the used energy is below motor_energy_max.
 *
 * Standing start (standing_start = 1; 0, the default, is the rolling start above, unchanged): the
 * launch control of the full-vehicle model (../vehicle/model.c, same law and defaults). From
 * standstill in gear 1 with the clutch open and the engine at launch_rpm; while the launch lasts the
 * throttle holds the engine at launch_rpm, thr = clamp(0.5 + (launch_rpm - rpm) / 500, 0, 1), and
 * the clutch command ramps c = clamp(t / launch_clutch_time, 0, 1) u_tc. The traction control is
 * an integrator on the driven-wheel slip, du_tc/dt = tc_gain (tc_slip_target - kappa), anti-windup
 * at 0 and 1; it scales the clutch during the launch and the throttle (and the motor) after it. The
 * launch ends when the clutch locks (locked torque within the full capacity); with
 * launch_tc_bumpless = 1 the factor restarts at the throttle the launch control applied. No upshift
 * during the launch; the engine does not fall below idle_rpm while the clutch slips; at standstill
 * the resistances do not push the car backwards. vehicle_speed_start is not used.
 */
#include "refcar_model.h"
#include "acceleration_tables.h"
#include "refcar_common.h"      /* bracket, engine map, clamp, sgn1 (shared with the vehicle model) */

#define R(name) (m->r[VR_##name])
#define RPM_TO_RAD_S (3.14159265358979323846 / 30.0)
#define EPS_MF 1e-6
#define MAX_GEARS 8

/* continuous states: v, ww, we, x, energy, traction-control factor, then (body_pitch = 1) the
   sprung body's heave z, dz/dt, pitch theta, dtheta/dt and the front and rear unsprung masses'
   wheel-centre heights zu_f, dzu_f/dt, zu_r, dzu_r/dt */
#define NY 14
enum { Y_V, Y_WW, Y_WE, Y_X, Y_E, Y_TC, Y_Z, Y_ZD, Y_TH, Y_THD, Y_ZUF, Y_ZUFD, Y_ZUR, Y_ZURD };

typedef struct {
    double T_e, T_m, T_cl, T_wheel, Fx, Fz_r, Fz_f, F_drag, F_roll, kappa, throttle, c, u_tc;
    double dv, dww, dwe, dx, denergy, dtc;
    double dbody[8]; /* derivatives of the body states Y_Z.. (body_pitch = 1) */
} Eval;

/* MF5.2 pure longitudinal force of one tyre [N] (ISO-W, kappa > 0 driving, at the inclination
   tyre_inclination: its peak mu_x (1 - PDX3 gamma^2), as ../vehicle/model.c) */
static double mf52_fx0(const ModelInstance *m, double kappa, double fz) {
    if (fz <= 0.0) return 0.0;
    double fz0 = R(tyre_LFZO) * R(tyre_FNOMIN);
    double dfz = (fz - fz0) / fz0;
    double shx = (R(tyre_PHX1) + R(tyre_PHX2) * dfz) * R(tyre_LHX);
    double kx = kappa + shx;
    double cx = R(tyre_PCX1) * R(tyre_LCX);
    double gx = R(tyre_inclination) * R(tyre_LGAX);
    double mux = (R(tyre_PDX1) + R(tyre_PDX2) * dfz) * (1.0 - R(tyre_PDX3) * gx * gx) * R(tyre_LMUX);
    double dx = mux * fz;
    double ex = (R(tyre_PEX1) + R(tyre_PEX2) * dfz + R(tyre_PEX3) * dfz * dfz) * (1.0 - R(tyre_PEX4) * sgn1(kx))
                * R(tyre_LEX);
    if (ex > 1.0) ex = 1.0;
    double kxk = fz * (R(tyre_PKX1) + R(tyre_PKX2) * dfz) * exp(R(tyre_PKX3) * dfz) * R(tyre_LKX);
    double bx = kxk / (cx * dx + EPS_MF * sgn1(dx));
    double svx = fz * (R(tyre_PVX1) + R(tyre_PVX2) * dfz) * R(tyre_LVX) * R(tyre_LMUX);
    double bk = bx * kx;
    return dx * sin(cx * atan(bk - ex * (bk - atan(bk)))) + svx;
}

/* tyre rolling law (tyre_rolling_law = 1, as ../vehicle/model.c): effective rolling radius at the
   wheel load fz [m] (MF-Tyre 5.2, deflection fz / Cz) */
#define TYRE(axle, name) (axle ? R(rear_tyre_##name) : R(front_tyre_##name))
static double effective_radius_at(const ModelInstance *m, int rear, double defl) {
    if (defl < 0.0) defl = 0.0;
    if (TYRE(rear, has_reff) > 0.5) {
        double rho0 = TYRE(rear, fnomin) / TYRE(rear, vertical_stiffness), rd = defl / rho0;
        return TYRE(rear, unloaded_radius) - rho0 * (TYRE(rear, dreff) * atan(TYRE(rear, breff) * rd) + TYRE(rear, freff) * rd);
    }
    return TYRE(rear, unloaded_radius) - defl / 3.0;
}

static double effective_radius(const ModelInstance *m, int rear, double fz) {
    return effective_radius_at(m, rear, fz > 0.0 ? fz / TYRE(rear, vertical_stiffness) : 0.0);
}

/* body_pitch = 1, the pitch plane of ../vehicle/model.c with both wheels of an axle together:
 * axle a at x_a from the sprung CoG (x_f = sprung_cog_to_front_axle, x_r = x_f - wheelbase),
 * suspension travel d_a = (zu_a - R0_a) - (z - x_a theta) from the design position (wheel centre at
 * R0 from the ground, springs at free length: the vehicle FMU's default), force on the body
 * F_a = K_a d_a + C_a dd_a (K_a, C_a: heave rate and damping at the static sag),
 * tyres Fzt_a = 2 (kt_a (R0_a - zu_a) + ct_a (-dzu_a/dt)) >= 0, wheel loads
 * Fz_a = Fzt_a -+ (m_uf h_uf + m_ur h_ur) a / L (the unsprung masses' own transfer, a of the
 * previous sub-step), and
 *   ms d2z/dt2      = F_f + F_r - ms g - DF_f - DF_r
 *   Iyy d2theta/dt2 = -(x_f F_f + x_r F_r) - ms hs (a - g theta) + x_f DF_f + x_r DF_r - hs D
 *   mu_a d2zu_a/dt2 = Fzt_a - F_a - mu_a g
 * with the downforces DF_a = q ClA_a on the body at the axles and the drag D at the CoG height. */
typedef struct { double Fz[2], Fs[2], Ft[2], defl[2], zu[2]; } Body;

static void body_loads(const ModelInstance *m, const double *y, double accel_prev, Body *b) {
    double L = R(wheelbase);
    double x[2] = {R(sprung_cog_to_front_axle), R(sprung_cog_to_front_axle) - L};
    double K[2] = {R(suspension_rate_front), R(suspension_rate_rear)};
    double C[2] = {R(suspension_damping_front), R(suspension_damping_rear)};
    double mhu = R(unsprung_mass_front) * R(unsprung_cog_height_front) + R(unsprung_mass_rear) * R(unsprung_cog_height_rear);
    for (int a = 0; a < 2; a++) {
        double zu = y[a ? Y_ZUR : Y_ZUF], zud = y[a ? Y_ZURD : Y_ZUFD];
        double d = (zu - TYRE(a, unloaded_radius)) - (y[Y_Z] - x[a] * y[Y_TH]);
        double dd = zud - (y[Y_ZD] - x[a] * y[Y_THD]);
        b->Fs[a] = K[a] * d + C[a] * dd;
        double defl = TYRE(a, unloaded_radius) - zu;
        double ft = 2.0 * (TYRE(a, vertical_stiffness) * defl - TYRE(a, vertical_damping) * zud);
        b->Ft[a] = (defl > 0.0 && ft > 0.0) ? ft : 0.0;
        b->defl[a] = defl > 0.0 ? defl : 0.0;
        b->zu[a] = zu;
        double fz = b->Ft[a] + (a ? 1.0 : -1.0) * mhu * accel_prev / L;
        b->Fz[a] = fz > 0.0 ? fz : 0.0;
    }
}

static void body_derivatives(const ModelInstance *m, const double *y, const Body *b, double ax, double q,
                             double drag, double *dy) {
    double L = R(wheelbase), g = R(gravity), ms = R(sprung_mass), hs = R(sprung_cog_height);
    double x[2] = {R(sprung_cog_to_front_axle), R(sprung_cog_to_front_axle) - L};
    double df[2] = {q * R(cla_front), q * R(cla_rear)};
    double mu[2] = {R(unsprung_mass_front), R(unsprung_mass_rear)};
    dy[0] = y[Y_ZD];
    dy[1] = (b->Fs[0] + b->Fs[1] - ms * g - df[0] - df[1]) / ms;
    dy[2] = y[Y_THD];
    dy[3] = (-(x[0] * b->Fs[0] + x[1] * b->Fs[1]) - ms * hs * (ax - g * y[Y_TH]) + x[0] * df[0] + x[1] * df[1]
             - hs * drag) / R(sprung_iyy);
    for (int a = 0; a < 2; a++) {
        dy[4 + 2 * a] = y[a ? Y_ZURD : Y_ZUFD];
        dy[5 + 2 * a] = (b->Ft[a] - b->Fs[a]) / mu[a] - g;
    }
}

/* loaded radius (wheel-centre height) at the wheel load fz [m]: the lever of the tyre's Fx */
static double loaded_radius(const ModelInstance *m, int rear, double fz) {
    return TYRE(rear, unloaded_radius) - (fz > 0.0 ? fz / TYRE(rear, vertical_stiffness) : 0.0);
}

/* MF-Tyre rolling-resistance moment of one axle (both tyres, axle load fz) at speed v [N m] */
static double rolling_moment(const ModelInstance *m, int rear, double fz, double v, double w) {
    double vr = v / TYRE(rear, longvl);
    double qsy = TYRE(rear, qsy1) + TYRE(rear, qsy3) * fabs(vr) + TYRE(rear, qsy4) * pow(vr, 4.0);
    return TYRE(rear, unloaded_radius) * fz * qsy * tanh(w / 1.0);
}

static double overall_ratio(const ModelInstance *m, int gear) {
    return m->r[VR_gear_ratio + gear - 1] * R(final_drive) * R(primary_ratio);
}

static double clutch_command(const ModelInstance *m, int phase, double tp) {
    switch (phase) {
    case 1: return clamp(1.0 - tp / R(shift_open_time), 0.0, 1.0);
    case 2: return 0.0;
    case 3: return clamp(tp / R(shift_close_time), 0.0, 1.0);
    default: return 1.0;
    }
}

/* right-hand side for the continuous states y = {v, ww, we, x, energy, u_tc} in the current modes;
   launch: the standing start's launch control is active (tp is then the time since the start);
   settling: only the body's vertical states move (speed, wheel and engine held) */
static void evaluate(const ModelInstance *m, const double *y, int gear, int phase, double tp, int locked,
                     int launch, double slip_sign, double accel_prev, int settling, Eval *e) {
    double v = y[0], ww = y[1], we = y[2], energy = y[4];
    double N = overall_ratio(m, gear), eta = R(driveline_efficiency);
    double Iw = R(rear_axle_inertia), Ie = R(engine_inertia);
    double rho = R(air_density), Rr = R(rear_rolling_radius), g = R(gravity), M = R(mass);
    double rpm = we / RPM_TO_RAD_S;
    int standing = R(standing_start) > 0.5;
    double u_tc = standing ? clamp(y[5], 0.0, 1.0) : 1.0; /* rolling start: no traction control */
    e->u_tc = u_tc;

    double thr;
    if (launch) thr = clamp(0.5 + (R(launch_rpm) - rpm) / 500.0, 0.0, 1.0);
    else thr = ((phase == 1 || phase == 2) ? R(shift_throttle) : R(throttle_demand)) * u_tc;
    double lim = R(rev_limit_rpm);
    thr *= clamp((lim + 100.0 - rpm) / 100.0, 0.0, 1.0); /* rev limiter: ramp to 0 over 100 rpm above it */
    e->throttle = thr;
    e->T_e = engine_torque(rpm, thr);
    e->c = launch ? clamp(tp / R(launch_clutch_time), 0.0, 1.0) * u_tc : clutch_command(m, phase, tp);

    double T_m = 0.0;
    if (R(hybrid_enabled) > 0.5 && v >= R(motor_speed_min) && v <= R(motor_speed_max)
        && energy < R(motor_energy_max)) {
        T_m = R(motor_torque_max_wheel);
        if (ww > 1e-6 && R(motor_power_max) / ww < T_m) T_m = R(motor_power_max) / ww;
        if (standing) T_m *= R(throttle_demand) * u_tc; /* as the vehicle model: demand x TC factor */
        if (T_m < 0.0) T_m = 0.0;
    }
    e->T_m = T_m;

    double q = 0.5 * rho * v * v;
    e->F_drag = q * R(cda) * (v >= 0 ? 1.0 : -1.0);
    int pitch = R(body_pitch) > 0.5;
    Body b;
    double Fz_f;
    if (pitch) {
        body_loads(m, y, accel_prev, &b);
        e->Fz_r = b.Fz[1];
        Fz_f = b.Fz[0];
    } else {
        e->Fz_r = M * g * R(cog_to_front_axle) / R(wheelbase) + M * accel_prev * R(cog_height) / R(wheelbase)
                  + q * R(cla_rear);
        Fz_f = M * g - M * g * R(cog_to_front_axle) / R(wheelbase) - M * accel_prev * R(cog_height) / R(wheelbase)
               + q * R(cla_front);
        if (Fz_f < 0.0) Fz_f = 0.0;
    }
    e->Fz_f = Fz_f;
    double Rf = R(front_rolling_radius), lever = Rr, My_r = 0.0, m_front = R(front_axle_inertia) / (Rf * Rf);
    if (R(tyre_rolling_law) > 0.5) {
        /* as the full-vehicle model: rolling resistance is each tyre's moment on its wheel, the rear's
           on the driven axle, the front's through the front wheels' loaded radius on the body; with
           body_pitch the radii follow the tyres' deflection and the wheel-centre heights */
        double re_f = effective_radius(m, 0, 0.5 * Fz_f), rl_f = loaded_radius(m, 0, 0.5 * Fz_f);
        Rr = effective_radius(m, 1, 0.5 * e->Fz_r);
        lever = loaded_radius(m, 1, 0.5 * e->Fz_r);
        if (pitch) {
            re_f = effective_radius_at(m, 0, b.defl[0]);
            rl_f = b.zu[0];
            Rr = effective_radius_at(m, 1, b.defl[1]);
            lever = b.zu[1];
        }
        My_r = rolling_moment(m, 1, e->Fz_r, v, ww);
        e->F_roll = rolling_moment(m, 0, Fz_f, v, v / re_f) / rl_f;
        m_front = R(front_axle_inertia) / (re_f * rl_f);
    } else {
        e->F_roll = R(rolling_resistance) * (M * g + q * (R(cla_front) + R(cla_rear))) * (v >= 0 ? 1.0 : -1.0);
    }
    double vref = fabs(v) > R(slip_speed_min) ? fabs(v) : R(slip_speed_min);
    e->kappa = (ww * Rr - v) / vref;
    e->Fx = 2.0 * mf52_fx0(m, e->kappa, 0.5 * e->Fz_r);

    if (locked) {
        e->dww = (eta * N * e->T_e + T_m - lever * e->Fx - My_r) / (Iw + eta * N * N * Ie);
        e->dwe = N * e->dww;
        e->T_cl = e->T_e - Ie * e->dwe;
    } else {
        /* friction direction held over the sub-step (a sign change inside it is the lock event) */
        e->T_cl = e->c * R(clutch_capacity) * slip_sign;
        if (e->c <= 0.0) e->T_cl = 0.0;
        e->dwe = (e->T_e - e->T_cl) / Ie;
        if (standing && we <= R(idle_rpm) * RPM_TO_RAD_S && e->dwe < 0.0) e->dwe = 0.0; /* idle held */
        e->dww = (eta * N * e->T_cl + T_m - lever * e->Fx - My_r) / Iw;
    }
    e->T_wheel = eta * N * e->T_cl + T_m;
    e->dv = (e->Fx - e->F_drag - e->F_roll) / (M + m_front);
    if (standing && v <= 0.0 && e->dv < 0.0) e->dv = 0.0; /* standstill: resistances hold, not reverse */
    e->dx = v;
    e->denergy = T_m * ww;
    /* traction control: integrator on the driven-wheel slip, anti-windup at 0 and 1 */
    double dtc = standing ? R(tc_gain) * (R(tc_slip_target) - e->kappa) : 0.0;
    if ((u_tc >= 1.0 && dtc > 0.0) || (u_tc <= 0.0 && dtc < 0.0)) dtc = 0.0;
    e->dtc = dtc;
    for (int i = 0; i < 8; i++) e->dbody[i] = 0.0;
    if (pitch) body_derivatives(m, y, &b, settling ? 0.0 : e->dv, q, e->F_drag, e->dbody);
    if (settling) e->dv = e->dww = e->dwe = e->dx = e->denergy = e->dtc = 0.0;
}

static void write_outputs(ModelInstance *m, const Eval *e) {
    int gear = (int)R(st_gear);
    R(vehicle_speed) = R(st_v);
    R(wheel_speed) = R(st_ww);
    R(driven_axle_wheel_torque) = e->T_wheel;
    R(clutch_engagement) = e->c;
    R(gear) = gear;
    R(engine_speed) = R(st_we) / RPM_TO_RAD_S;
    R(motor_torque_wheel) = e->T_m;
    R(engine_torque) = e->T_e;
    R(clutch_torque) = e->T_cl;
    R(clutch_slip_speed) = R(st_we) - overall_ratio(m, gear) * R(st_ww);
    R(clutch_locked) = R(st_locked);
    R(throttle) = e->throttle;
    R(longitudinal_acceleration) = e->dv;
    R(slip_ratio) = e->kappa;
    R(tyre_force_x) = e->Fx;
    R(rear_axle_load) = e->Fz_r;
    R(front_axle_load) = e->Fz_f;
    R(pitch_angle) = R(st_th);
    R(drag_force) = e->F_drag;
    R(distance) = R(st_x);
    R(motor_energy_used) = R(st_energy);
    R(shift_phase) = R(st_phase);
    R(traction_control) = e->u_tc;
    R(launch_active) = R(st_launch);
}

static void load_state(const ModelInstance *m, double *y) {
    y[Y_V] = R(st_v); y[Y_WW] = R(st_ww); y[Y_WE] = R(st_we); y[Y_X] = R(st_x); y[Y_E] = R(st_energy); y[Y_TC] = R(st_tc);
    y[Y_Z] = R(st_z); y[Y_ZD] = R(st_zd); y[Y_TH] = R(st_th); y[Y_THD] = R(st_thd);
    y[Y_ZUF] = R(st_zuf); y[Y_ZUFD] = R(st_zufd); y[Y_ZUR] = R(st_zur); y[Y_ZURD] = R(st_zurd);
}

static void store_state(ModelInstance *m, const double *y) {
    R(st_v) = y[Y_V]; R(st_ww) = y[Y_WW]; R(st_we) = y[Y_WE]; R(st_x) = y[Y_X]; R(st_energy) = y[Y_E]; R(st_tc) = y[Y_TC];
    R(st_z) = y[Y_Z]; R(st_zd) = y[Y_ZD]; R(st_th) = y[Y_TH]; R(st_thd) = y[Y_THD];
    R(st_zuf) = y[Y_ZUF]; R(st_zufd) = y[Y_ZUFD]; R(st_zur) = y[Y_ZUR]; R(st_zurd) = y[Y_ZURD];
}

typedef struct { int gear, phase, locked, launch, settling; double tp, sgn, ap; } Modes;

static void derivatives(const ModelInstance *m, const double *y, const Modes *md, double tp, Eval *e, double *k) {
    evaluate(m, y, md->gear, md->phase, tp, md->locked, md->launch, md->sgn, md->ap, md->settling, e);
    k[Y_V] = e->dv; k[Y_WW] = e->dww; k[Y_WE] = e->dwe; k[Y_X] = e->dx; k[Y_E] = e->denergy; k[Y_TC] = e->dtc;
    for (int i = 0; i < 8; i++) k[Y_Z + i] = e->dbody[i];
}

/* one RK4 step of dt in the modes md; returns the acceleration averaged over the step [m/s2] */
static double rk4_step(const ModelInstance *m, double *y, const Modes *md, double dt) {
    double yt[NY], k1[NY], k2[NY], k3[NY], k4[NY];
    Eval e;
    derivatives(m, y, md, md->tp, &e, k1);
    for (int i = 0; i < NY; i++) yt[i] = y[i] + 0.5 * dt * k1[i];
    derivatives(m, yt, md, md->tp + 0.5 * dt, &e, k2);
    for (int i = 0; i < NY; i++) yt[i] = y[i] + 0.5 * dt * k2[i];
    derivatives(m, yt, md, md->tp + 0.5 * dt, &e, k3);
    for (int i = 0; i < NY; i++) yt[i] = y[i] + dt * k3[i];
    derivatives(m, yt, md, md->tp + dt, &e, k4);
    for (int i = 0; i < NY; i++) y[i] += dt / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
    return k1[Y_V] / 6.0 + k2[Y_V] / 3.0 + k3[Y_V] / 3.0 + k4[Y_V] / 6.0;
}

/* direction of the clutch friction torque while slipping: sign of the slip speed, or at zero slip
   the sign of the torque the locked clutch would have to carry */
static double slip_direction(const ModelInstance *m) {
    double N = overall_ratio(m, (int)R(st_gear));
    double slip = R(st_we) - N * R(st_ww);
    if (slip > 1e-12) return 1.0;
    if (slip < -1e-12) return -1.0;
    double y[NY];
    Eval e;
    load_state(m, y);
    evaluate(m, y, (int)R(st_gear), (int)R(st_phase), R(st_phase_time), 1, R(st_launch) > 0.5, 1.0, R(st_accel), 0, &e);
    return e.T_cl >= 0.0 ? 1.0 : -1.0;
}

static void current(const ModelInstance *m, Eval *e) {
    double y[NY];
    int locked = R(st_locked) > 0.5;
    load_state(m, y);
    evaluate(m, y, (int)R(st_gear), (int)R(st_phase), R(st_phase_time), locked, R(st_launch) > 0.5,
             locked ? 1.0 : slip_direction(m), R(st_accel), 0, e);
}

#define CHECK(cond, ...) do { if (!(cond)) { model_log(m, __VA_ARGS__); return 1; } } while (0)

/* body_pitch = 1: the body's vertical states at rest (the tyres' static deflections, the springs'
   static sag W_a / K_a of the sprung weight share), then settle_time of vertical motion alone at
   the start speed */
static int settle_body(ModelInstance *m, double *y, int gear, int standing) {
    double L = R(wheelbase), g = R(gravity), ms = R(sprung_mass), xf = R(sprung_cog_to_front_axle);
    CHECK(ms > 0 && R(sprung_iyy) > 0 && R(unsprung_mass_front) > 0 && R(unsprung_mass_rear) > 0,
          "sprung_mass/sprung_iyy/unsprung_mass_front/unsprung_mass_rear = %g kg/%g kg m2/%g kg/%g kg; expected > 0 "
          "with body_pitch = 1", ms, R(sprung_iyy), R(unsprung_mass_front), R(unsprung_mass_rear));
    double mt = ms + R(unsprung_mass_front) + R(unsprung_mass_rear);
    CHECK(fabs(mt - R(mass)) <= 1e-4 * R(mass), "sprung_mass + unsprung_mass_front + unsprung_mass_rear = %g kg; "
          "expected mass = %g kg with body_pitch = 1", mt, R(mass));
    CHECK(R(tyre_rolling_law) > 0.5, "body_pitch = 1 with tyre_rolling_law = %g; expected tyre_rolling_law = 1 "
          "(the tyres' vertical stiffness and radii)", R(tyre_rolling_law));
    CHECK(R(suspension_rate_front) > 0 && R(suspension_rate_rear) > 0 && R(suspension_damping_front) >= 0
          && R(suspension_damping_rear) >= 0 && R(settle_time) >= 0,
          "suspension_rate_front/rear = %g/%g N/m, suspension_damping_front/rear = %g/%g N s/m, settle_time = %g s; "
          "expected > 0, >= 0, >= 0 with body_pitch = 1", R(suspension_rate_front), R(suspension_rate_rear),
          R(suspension_damping_front), R(suspension_damping_rear), R(settle_time));
    double W[2] = {ms * g * (L - xf) / L, ms * g * xf / L}, mu[2] = {R(unsprung_mass_front), R(unsprung_mass_rear)};
    double zc[2];
    for (int a = 0; a < 2; a++) {
        double defl = (W[a] + mu[a] * g) / (2.0 * TYRE(a, vertical_stiffness));
        y[a ? Y_ZUR : Y_ZUF] = TYRE(a, unloaded_radius) - defl;
        zc[a] = -defl - W[a] / (a ? R(suspension_rate_rear) : R(suspension_rate_front));
    }
    y[Y_TH] = (zc[1] - zc[0]) / L;
    y[Y_Z] = zc[0] + xf * y[Y_TH];
    Modes md = {gear, 0, !standing, standing, 1, 0.0, 1.0, 0.0};
    int n = (int)ceil(R(settle_time) / R(max_substep) - 1e-9);
    for (int k = 0; k < n; k++) {
        rk4_step(m, y, &md, R(max_substep));
        for (int i = Y_Z; i < NY; i++) CHECK(isfinite(y[i]), "state %d became %g while settling (step %d)", i, y[i], k);
    }
    for (int i = Y_ZD; i < NY; i += 2) y[i] = 0.0;
    return 0;
}

int model_setup(ModelInstance *m) {
    int ng = (int)R(n_gears);
    CHECK(R(n_gears) >= 1 && R(n_gears) <= MAX_GEARS && R(n_gears) == ng,
          "n_gears = %g; expected an integer 1..%d", R(n_gears), MAX_GEARS);
    for (int k = 0; k < ng; k++) {
        CHECK(m->r[VR_gear_ratio + k] > 0, "gear_ratio[%d] = %g; expected > 0", k + 1, m->r[VR_gear_ratio + k]);
    }
    CHECK(R(final_drive) > 0, "final_drive = %g; expected > 0", R(final_drive));
    CHECK(R(primary_ratio) > 0, "primary_ratio = %g; expected > 0", R(primary_ratio));
    CHECK(R(driveline_efficiency) > 0 && R(driveline_efficiency) <= 1,
          "driveline_efficiency = %g; expected in (0, 1]", R(driveline_efficiency));
    CHECK(R(mass) > 0, "mass = %g kg; expected > 0", R(mass));
    CHECK(R(wheelbase) > 0, "wheelbase = %g m; expected > 0", R(wheelbase));
    CHECK(R(rear_rolling_radius) > 0, "rear_rolling_radius = %g m; expected > 0", R(rear_rolling_radius));
    CHECK(R(front_rolling_radius) > 0, "front_rolling_radius = %g m; expected > 0", R(front_rolling_radius));
    CHECK(R(engine_inertia) > 0, "engine_inertia = %g kg m2; expected > 0", R(engine_inertia));
    CHECK(R(rear_axle_inertia) > 0, "rear_axle_inertia = %g kg m2; expected > 0", R(rear_axle_inertia));
    CHECK(R(front_axle_inertia) >= 0, "front_axle_inertia = %g kg m2; expected >= 0", R(front_axle_inertia));
    CHECK(R(clutch_capacity) > 0, "clutch_capacity = %g N m; expected > 0", R(clutch_capacity));
    CHECK(R(shift_open_time) > 0 && R(shift_close_time) > 0 && R(shift_gap_time) >= 0,
          "shift times open/gap/close = %g/%g/%g s; expected > 0, >= 0, > 0",
          R(shift_open_time), R(shift_gap_time), R(shift_close_time));
    int standing = R(standing_start) > 0.5;
    CHECK(R(standing_start) == 0.0 || R(standing_start) == 1.0, "standing_start = %g; expected 0 or 1",
          R(standing_start));
    CHECK(standing || R(vehicle_speed_start) > 0, "vehicle_speed_start = %g m/s; expected > 0",
          R(vehicle_speed_start));
    if (standing) {
        CHECK(R(launch_clutch_time) > 0, "launch_clutch_time = %g s; expected > 0", R(launch_clutch_time));
        CHECK(R(launch_rpm) > R(idle_rpm) && R(idle_rpm) > 0, "launch_rpm = %g rpm, idle_rpm = %g rpm; expected "
              "0 < idle_rpm < launch_rpm", R(launch_rpm), R(idle_rpm));
        CHECK(R(tc_gain) >= 0 && R(tc_slip_target) > 0, "tc_gain = %g 1/s, tc_slip_target = %g; expected >= 0, > 0",
              R(tc_gain), R(tc_slip_target));
    }
    CHECK(R(slip_speed_min) > 0, "slip_speed_min = %g m/s; expected > 0", R(slip_speed_min));
    CHECK(R(max_substep) > 0, "max_substep = %g s; expected > 0", R(max_substep));
    CHECK(R(tyre_FNOMIN) > 0 && R(tyre_LFZO) > 0, "tyre FNOMIN*LFZO = %g N; expected > 0",
          R(tyre_FNOMIN) * R(tyre_LFZO));

    int tyre_law = R(tyre_rolling_law) > 0.5;
    CHECK(R(tyre_rolling_law) == 0.0 || R(tyre_rolling_law) == 1.0, "tyre_rolling_law = %g; expected 0 or 1",
          R(tyre_rolling_law));
    if (tyre_law) {
        for (int a = 0; a < 2; a++) {
            CHECK(TYRE(a, unloaded_radius) > 0 && TYRE(a, vertical_stiffness) > 0 && TYRE(a, longvl) > 0
                  && TYRE(a, fnomin) > 0, "%s_tyre_unloaded_radius/vertical_stiffness/longvl/fnomin = %g m/%g N/m/"
                  "%g m/s/%g N; expected > 0 with tyre_rolling_law = 1", a ? "rear" : "front",
                  TYRE(a, unloaded_radius), TYRE(a, vertical_stiffness), TYRE(a, longvl), TYRE(a, fnomin));
        }
    }
    double v0 = standing ? 0.0 : R(vehicle_speed_start);
    double fz_r0 = R(mass) * R(gravity) * R(cog_to_front_axle) / R(wheelbase) + 0.5 * R(air_density) * v0 * v0 * R(cla_rear);
    double ww0 = v0 / (tyre_law ? effective_radius(m, 1, 0.5 * fz_r0) : R(rear_rolling_radius));
    int gear = 1;
    while (gear < ng && overall_ratio(m, gear) * ww0 >= m->r[VR_upshift_rpm + gear - 1] * RPM_TO_RAD_S) gear++;
    R(st_v) = v0;
    R(st_ww) = ww0;
    R(st_we) = standing ? R(launch_rpm) * RPM_TO_RAD_S : overall_ratio(m, gear) * ww0;
    R(st_x) = 0.0;
    R(st_energy) = 0.0;
    R(st_tc) = 1.0;
    R(st_gear) = gear;
    R(st_phase) = 0;
    R(st_phase_time) = 0.0;
    R(st_locked) = standing ? 0.0 : 1.0;
    R(st_launch) = standing ? 1.0 : 0.0;
    R(st_accel) = 0.0;
    double y[NY];
    load_state(m, y);
    for (int i = Y_Z; i < NY; i++) y[i] = 0.0;
    if (R(body_pitch) > 0.5) {
        int rc = settle_body(m, y, gear, standing);
        if (rc) return rc;
        if (!standing) {
            y[Y_WW] = v0 / effective_radius_at(m, 1, TYRE(1, unloaded_radius) - y[Y_ZUR]);
            y[Y_WE] = overall_ratio(m, gear) * y[Y_WW];
        }
    }
    store_state(m, y);
    Eval e;
    current(m, &e);
    write_outputs(m, &e);
    return 0;
}

/* discrete updates between sub-steps: shift sequence, clutch lock/unlock */
static void update_modes(ModelInstance *m) {
    int gear = (int)R(st_gear), phase = (int)R(st_phase), ng = (int)R(n_gears);
    double tp = R(st_phase_time);
    /* the upshift is requested on the speed the engaged gear gives the engine, N ww (the engine speed
       itself once the clutch is locked): while the clutch still slips after a shift the engine flares
       above it, and a next gear whose upshift speed lies below that flare would be shifted into at once */
    double gear_speed = overall_ratio(m, gear) * R(st_ww);
    if (phase == 0 && R(st_launch) < 0.5 && gear < ng && gear_speed >= m->r[VR_upshift_rpm + gear - 1] * RPM_TO_RAD_S) {
        phase = 1; tp = 0.0;
    } else if (phase == 1 && tp >= R(shift_open_time)) {
        phase = 2; tp = 0.0; gear += 1;
        R(st_locked) = 0.0;
    } else if (phase == 2 && tp >= R(shift_gap_time)) {
        phase = 3; tp = 0.0;
    } else if (phase == 3 && tp >= R(shift_close_time)) {
        phase = 0; tp = 0.0;
    }
    R(st_gear) = gear; R(st_phase) = phase; R(st_phase_time) = tp;

    Eval e;
    if (R(st_locked) > 0.5) {
        current(m, &e);
        if (fabs(e.T_cl) > e.c * R(clutch_capacity)) R(st_locked) = 0.0;
    }
}

static void try_lock(ModelInstance *m, double slip_sign) {
    if (R(st_locked) > 0.5 || (int)R(st_phase) == 2) return;
    double N = overall_ratio(m, (int)R(st_gear));
    double slip = R(st_we) - N * R(st_ww);
    if (slip * slip_sign > 0.0) return; /* the slip has not reached zero */
    R(st_locked) = 1.0;
    Eval e;
    current(m, &e);
    int launch = R(st_launch) > 0.5;
    if (fabs(e.T_cl) > (launch ? 1.0 : e.c) * R(clutch_capacity)) { R(st_locked) = 0.0; return; }
    /* stick: put both sides on the common speed (momentum-weighted) */
    double Ie = R(engine_inertia), Iw = R(rear_axle_inertia), eta = R(driveline_efficiency);
    double ww = (Iw * R(st_ww) + eta * N * Ie * R(st_we)) / (Iw + eta * N * N * Ie);
    R(st_ww) = ww;
    R(st_we) = N * ww;
    /* launch over: the traction-control factor has scaled the clutch so far and scales the throttle
     * from now on; bumpless, it restarts at the throttle the launch control applied */
    double cmd = R(throttle_demand);
    if (launch && R(launch_tc_bumpless) > 0.5 && cmd > 1e-9) R(st_tc) = clamp(e.throttle / clamp(cmd, 1e-9, 1.0), 0.0, 1.0);
    R(st_launch) = 0.0;
}

int model_step(ModelInstance *m, double t, double h) {
    if (h <= 0.0) return 0;
    int n = (int)ceil(h / R(max_substep) - 1e-9);
    if (n < 1) n = 1;
    double dt = h / n;
    for (int s = 0; s < n; s++) {
        update_modes(m);
        Modes md = {(int)R(st_gear), (int)R(st_phase), R(st_locked) > 0.5, R(st_launch) > 0.5, 0,
                    R(st_phase_time), 1.0, R(st_accel)};
        double y[NY];
        load_state(m, y);
        md.sgn = md.locked ? 1.0 : slip_direction(m);
        double accel = rk4_step(m, y, &md, dt);
        if (md.locked) y[Y_WE] = overall_ratio(m, md.gear) * y[Y_WW];
        for (int i = 0; i < NY; i++) {
            if (!isfinite(y[i])) {
                model_log(m, "state %d became %g at t = %g s (gear %d, phase %d)", i, y[i], t + s * dt, md.gear, md.phase);
                return 1;
            }
        }
        store_state(m, y);
        R(st_phase_time) = md.tp + dt;
        R(st_accel) = accel;
        if (!md.locked) try_lock(m, md.sgn);
    }
    Eval e;
    current(m, &e);
    write_outputs(m, &e);
    return 0;
}
