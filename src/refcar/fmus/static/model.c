/* Static-equilibrium experiment of the reference car (7 DOF), settling under gravity.
 *
 * Frame: origin on the ground below the front axle centre at design; x rearward, y right, z up.
 * DOF q: [0] sprung heave at the sprung CoG from design [m], [1] pitch (nose up +) [rad],
 *        [2] roll (right side up +) [rad], [3..6] absolute wheel-centre heights FL FR RL RR [m].
 * Small-angle body kinematics: a body point (x, y) moves up by q0 + (x_s - x) q1 + y q2.
 * Suspension deflection d (bump +) = (z_wheel - z_wheel_design) - body displacement at the corner.
 * Elements act through their motion ratios by virtual work:
 *   corner spring/damper (MR = dz_w/ds):   F_wheel = -(k d + c d') / MR^2
 *   heave spring/damper (MR = 2 dz_avg/ds): F_L = F_R = -(k (d_L + d_R) + c (d_L' + d_R')) / MR^2
 *   anti-roll bar (MR = t dtheta_car/dtheta_arb [m]): F_L = -k (d_L - d_R)/MR^2, F_R = -F_L
 * Tyre: linear vertical spring and damper, no tension (lift-off gives Fz = 0).
 * Effective rolling radius (MF-Tyre 5.2): Re = R0 - rhoFz0 (DREFF atan(BREFF rho_d) + FREFF rho_d),
 *   rhoFz0 = Fz0/Cz, rho_d = deflection / rhoFz0.
 * Co-simulation integrates by semi-implicit Euler sub-steps (substep); model exchange exposes the
 * states q, qd and their derivatives qd, qdd (model_derivatives) to the importer's solver.
 */
#include "refcar_model.h"

#define R(name) (m->r[VR_##name])

typedef struct {
    double ms, xs, ys, zs;           /* sprung mass and CoG at design */
    double ixx, iyy, izz;            /* sprung inertia about sprung CoG */
    double x[4], y[4], mu[4], r0[4], cz[4], cd[4], fz0[4], breff[4], dreff[4], freff[4];
    double kc[4], cc[4], kh[2], ch[2], ka[2];
} Car;

static void car_from(ModelInstance *m, Car *c) {
    double mc = R(m_chassis), md = R(m_driver), mb = R(m_ballast);
    c->ms = mc + md + mb;
    c->xs = (mc * R(chassis_cog_x) + md * R(driver_x) + mb * R(ballast_x)) / c->ms;
    c->ys = (mc * R(chassis_cog_y) + md * R(driver_y) + mb * R(ballast_y)) / c->ms;
    c->zs = (mc * R(chassis_cog_z) + md * R(driver_z) + mb * R(ballast_z)) / c->ms;
    const double px[3] = {R(chassis_cog_x), R(driver_x), R(ballast_x)};
    const double py[3] = {R(chassis_cog_y), R(driver_y), R(ballast_y)};
    const double pz[3] = {R(chassis_cog_z), R(driver_z), R(ballast_z)};
    const double pm[3] = {mc, md, mb};
    c->ixx = R(chassis_ixx); c->iyy = R(chassis_iyy); c->izz = R(chassis_izz);
    for (int i = 0; i < 3; i++) {
        double dx = px[i] - c->xs, dy = py[i] - c->ys, dz = pz[i] - c->zs;
        c->ixx += pm[i] * (dy * dy + dz * dz);
        c->iyy += pm[i] * (dx * dx + dz * dz);
        c->izz += pm[i] * (dx * dx + dy * dy);
    }
    for (int i = 0; i < 4; i++) {
        int f = i < 2;
        double sgn = (i % 2 == 0) ? -1.0 : 1.0; /* left wheels at -y */
        c->x[i] = f ? R(f_wheel_x) : R(r_wheel_x);
        c->y[i] = sgn * (f ? R(f_half_track) : R(r_half_track));
        c->mu[i] = f ? R(f_m_unsprung) : R(r_m_unsprung);
        c->r0[i] = f ? R(f_tyre_r0) : R(r_tyre_r0);
        c->cz[i] = f ? R(f_tyre_cz) : R(r_tyre_cz);
        c->cd[i] = f ? R(f_tyre_damping) : R(r_tyre_damping);
        c->fz0[i] = f ? R(f_tyre_fz0) : R(r_tyre_fz0);
        c->breff[i] = f ? R(f_tyre_breff) : R(r_tyre_breff);
        c->dreff[i] = f ? R(f_tyre_dreff) : R(r_tyre_dreff);
        c->freff[i] = f ? R(f_tyre_freff) : R(r_tyre_freff);
        double mr = f ? R(f_mr_spring) : R(r_mr_spring);
        c->kc[i] = (f ? R(f_k_spring) : R(r_k_spring)) / (mr * mr);
        c->cc[i] = (f ? R(f_c_damper) : R(r_c_damper)) / (mr * mr);
    }
    c->kh[0] = R(f_k_heave) / (R(f_mr_heave) * R(f_mr_heave));
    c->kh[1] = R(r_k_heave) / (R(r_mr_heave) * R(r_mr_heave));
    c->ch[0] = R(f_c_heave) / (R(f_mr_heave) * R(f_mr_heave));
    c->ch[1] = R(r_c_heave) / (R(r_mr_heave) * R(r_mr_heave));
    c->ka[0] = R(f_k_arb) / (R(f_mr_arb) * R(f_mr_arb));
    c->ka[1] = R(r_k_arb) / (R(r_mr_arb) * R(r_mr_arb));
}

static int check_params(ModelInstance *m, const Car *c) {
    if (!(c->ms > 0)) { model_log(m, "sprung mass %g kg; expected > 0", c->ms); return 1; }
    for (int i = 0; i < 4; i++) {
        if (!(c->mu[i] > 0)) { model_log(m, "unsprung mass %g kg; expected > 0", c->mu[i]); return 1; }
        if (!(c->cz[i] > 0)) { model_log(m, "tyre vertical stiffness %g N/m; expected > 0", c->cz[i]); return 1; }
        if (!(c->r0[i] > 0)) { model_log(m, "tyre unloaded radius %g m; expected > 0", c->r0[i]); return 1; }
    }
    if (!(c->ixx > 0 && c->iyy > 0)) { model_log(m, "sprung inertia not positive"); return 1; }
    if (!(R(substep) > 0)) { model_log(m, "substep %g s; expected > 0", R(substep)); return 1; }
    return 0;
}

/* accelerations qdd from state q, qd; also tyre loads fz */
static void dynamics(const Car *c, double g, const double *q, const double *qd, double *qdd, double *fz) {
    double d[4], dd[4], fw[4];
    for (int i = 0; i < 4; i++) {
        double lever = c->xs - c->x[i];
        double zb = q[0] + lever * q[1] + c->y[i] * q[2];
        double vb = qd[0] + lever * qd[1] + c->y[i] * qd[2];
        d[i] = (q[3 + i] - c->r0[i]) - zb;
        dd[i] = qd[3 + i] - vb;
    }
    for (int i = 0; i < 4; i++) {
        int a = i < 2 ? 0 : 1, l = 2 * a, r = 2 * a + 1;
        double f = -(c->kc[i] * d[i] + c->cc[i] * dd[i]);
        f -= c->kh[a] * (d[l] + d[r]) + c->ch[a] * (dd[l] + dd[r]);
        double arb = c->ka[a] * (d[l] - d[r]);
        f += (i == l) ? -arb : arb;
        fw[i] = f;
    }
    double fb = -c->ms * g, mp = 0.0, mr = 0.0;
    for (int i = 0; i < 4; i++) {
        fb -= fw[i];
        mp -= fw[i] * (c->xs - c->x[i]);
        mr -= fw[i] * c->y[i];
        double defl = c->r0[i] - q[3 + i];
        double ft = defl > 0.0 ? c->cz[i] * defl - c->cd[i] * qd[3 + i] : 0.0;
        if (ft < 0.0) ft = 0.0;
        fz[i] = ft;
        qdd[3 + i] = (ft + fw[i]) / c->mu[i] - g;
    }
    qdd[0] = fb / c->ms;
    qdd[1] = mp / c->iyy;
    qdd[2] = mr / c->ixx;
}

static void outputs(ModelInstance *m, const Car *c) {
    double *q = &m->r[VR_q], *qd = &m->r[VR_qd];
    double qdd[7], fz[4];
    dynamics(c, R(g), q, qd, qdd, fz);
    double mu_total = c->mu[0] + c->mu[1] + c->mu[2] + c->mu[3];
    double M = c->ms + mu_total;
    R(total_mass) = M;
    R(sprung_mass) = c->ms;
    R(unsprung_mass_front) = c->mu[0];
    R(unsprung_mass_rear) = c->mu[2];
    R(sprung_ixx) = c->ixx; R(sprung_iyy) = c->iyy; R(sprung_izz) = c->izz;
    double zs = c->zs + q[0];
    double cx = c->ms * c->xs, cy = c->ms * c->ys, czz = c->ms * zs;
    for (int i = 0; i < 4; i++) { cx += c->mu[i] * c->x[i]; cy += c->mu[i] * c->y[i]; czz += c->mu[i] * q[3 + i]; }
    cx /= M; cy /= M; czz /= M;
    R(cog_x) = cx; R(cog_y) = cy; R(cog_z) = czz; R(sprung_cog_z) = zs;
    double ixx = c->ixx + c->ms * ((c->ys - cy) * (c->ys - cy) + (zs - czz) * (zs - czz));
    double iyy = c->iyy + c->ms * ((c->xs - cx) * (c->xs - cx) + (zs - czz) * (zs - czz));
    double izz = c->izz + c->ms * ((c->xs - cx) * (c->xs - cx) + (c->ys - cy) * (c->ys - cy));
    for (int i = 0; i < 4; i++) {
        double dx = c->x[i] - cx, dy = c->y[i] - cy, dz = q[3 + i] - czz;
        ixx += c->mu[i] * (dy * dy + dz * dz);
        iyy += c->mu[i] * (dx * dx + dz * dz);
        izz += c->mu[i] * (dx * dx + dy * dy);
    }
    R(total_ixx) = ixx; R(total_iyy) = iyy; R(total_izz) = izz;
    double re[4];
    for (int i = 0; i < 4; i++) {
        double defl = c->r0[i] - q[3 + i];
        if (defl < 0.0) defl = 0.0;
        double rho_fz0 = c->fz0[i] / c->cz[i];
        double rho_d = defl / rho_fz0;
        re[i] = c->r0[i] - rho_fz0 * (c->dreff[i] * atan(c->breff[i] * rho_d) + c->freff[i] * rho_d);
    }
    R(wc_fl_x) = c->x[0]; R(wc_fl_y) = c->y[0]; R(wc_fl_z) = q[3]; R(fz_fl) = fz[0]; R(re_fl) = re[0];
    R(wc_fr_x) = c->x[1]; R(wc_fr_y) = c->y[1]; R(wc_fr_z) = q[4]; R(fz_fr) = fz[1]; R(re_fr) = re[1];
    R(wc_rl_x) = c->x[2]; R(wc_rl_y) = c->y[2]; R(wc_rl_z) = q[5]; R(fz_rl) = fz[2]; R(re_rl) = re[2];
    R(wc_rr_x) = c->x[3]; R(wc_rr_y) = c->y[3]; R(wc_rr_z) = q[6]; R(fz_rr) = fz[3]; R(re_rr) = re[3];
    R(ride_height_front) = R(rh_front_z) + q[0] + (c->xs - R(rh_front_x)) * q[1];
    R(ride_height_rear) = R(rh_rear_z) + q[0] + (c->xs - R(rh_rear_x)) * q[1];
    R(body_heave) = q[0]; R(body_pitch) = q[1]; R(body_roll) = q[2];
    double vmax = 0.0;
    for (int i = 0; i < 7; i++) {
        double v = fabs(qd[i]);
        if (i == 1 || i == 2) v *= 1.0; /* angular rates [rad/s] compared as they are */
        if (v > vmax) vmax = v;
    }
    R(max_speed_residual) = vmax;
}

int model_setup(ModelInstance *m) {
    Car c;
    car_from(m, &c);
    if (check_params(m, &c)) return 1;
    double *q = &m->r[VR_q], *qd = &m->r[VR_qd];
    for (int i = 0; i < 7; i++) { q[i] = 0.0; qd[i] = 0.0; }
    for (int i = 0; i < 4; i++) q[3 + i] = c.r0[i]; /* design: tyres just touching */
    outputs(m, &c);
    return 0;
}

int model_step(ModelInstance *m, double t, double h) {
    (void)t;
    Car c;
    car_from(m, &c);
    double *q = &m->r[VR_q], *qd = &m->r[VR_qd];
    int n = (int)ceil(h / R(substep) - 1e-9);
    if (n < 1) n = 1;
    double dt = h / n, qdd[7], fz[4];
    for (int k = 0; k < n; k++) {
        dynamics(&c, R(g), q, qd, qdd, fz);
        for (int i = 0; i < 7; i++) {
            qd[i] += qdd[i] * dt;   /* semi-implicit (symplectic) Euler */
            q[i] += qd[i] * dt;
        }
        for (int i = 0; i < 7; i++) {
            if (!isfinite(q[i])) { model_log(m, "state %d diverged at t = %g s", i, t + k * dt); return 1; }
        }
    }
    outputs(m, &c);
    return 0;
}

int model_derivatives(ModelInstance *m, double t, double *der) {
    (void)t;
    Car c;
    car_from(m, &c);
    const double *q = &m->r[VR_q], *qd = &m->r[VR_qd];
    double qdd[7], fz[4];
    dynamics(&c, R(g), q, qd, qdd, fz);
    for (int i = 0; i < 7; i++) {
        der[i] = qd[i];
        der[7 + i] = qdd[i];
    }
    outputs(m, &c);
    return 0;
}
