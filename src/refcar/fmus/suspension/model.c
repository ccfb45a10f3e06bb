/* model.c: quasi-static kinematic sweep of one double-wishbone pushrod-rocker axle.

   Inputs z_left, z_right (wheel-centre travel) and rack_travel; each step solves the closure of both
   corners by Newton's method with continuation from the last solved pose (from the design position at
   initialisation), then reports element displacements and the EXACT motion ratios by the
   implicit-function theorem: J dq/dz = -dr/dz, ds/dz = grad_q(s) . dq/dz.
   Residuals, Jacobians and outputs come from kinematics_gen.c (CasADi-generated from
   refcar.kinematics; do not edit it). Mirrors refcar.kinematics.AxleModel. */
#include <string.h>
#include "refcar_model.h"
#include "kinematics_gen.h"

#define NQ 5
#define NY SUSP_N_OUT

typedef struct {
    double r[2][NQ], J[2][NQ * NQ], rz[2][NQ], ru[2][NQ], y[NY], Y[2][NY * NQ], chir[2][3];
} Eval;

static int evaluate(ModelInstance *m, const double *qL, const double *qR, const double *in, Eval *e) {
    const double *arg[SUSP_SZ_ARG] = {qL, qR, &m->r[VR_hp_left], &m->r[VR_hp_right], &in[0], &in[1], &in[2]};
    double *res[SUSP_SZ_RES] = {e->r[0], e->r[1], e->J[0], e->J[1], e->rz[0], e->rz[1], e->ru[0], e->ru[1],
                                e->y, e->Y[0], e->Y[1], e->chir[0], e->chir[1]};
    long long int iw[SUSP_SZ_IW + 1];
    double w[SUSP_SZ_W + 1];
    return susp_axle(arg, res, iw, w, 0);
}

/* LU with partial pivoting of a column-major n x n matrix a (in place); piv: row permutation. */
static int lu(double *a, int *piv, int n) {
    for (int k = 0; k < n; k++) {
        int p = k;
        double best = fabs(a[k + n * k]);
        for (int i = k + 1; i < n; i++)
            if (fabs(a[i + n * k]) > best) { best = fabs(a[i + n * k]); p = i; }
        if (!(best > 0.0)) return -1;
        piv[k] = p;
        if (p != k)
            for (int j = 0; j < n; j++) { double t = a[k + n * j]; a[k + n * j] = a[p + n * j]; a[p + n * j] = t; }
        for (int i = k + 1; i < n; i++) {
            a[i + n * k] /= a[k + n * k];
            for (int j = k + 1; j < n; j++) a[i + n * j] -= a[i + n * k] * a[k + n * j];
        }
    }
    return 0;
}

static void lu_solve(const double *a, const int *piv, int n, double *b) {
    for (int k = 0; k < n; k++) { double t = b[k]; b[k] = b[piv[k]]; b[piv[k]] = t; }
    for (int i = 0; i < n; i++) for (int j = 0; j < i; j++) b[i] -= a[i + n * j] * b[j];
    for (int i = n - 1; i >= 0; i--) {
        for (int j = i + 1; j < n; j++) b[i] -= a[i + n * j] * b[j];
        b[i] /= a[i + n * i];
    }
}

/* Solve J x = b (x overwrites b); returns the 1-norm condition number of J, or -1 if singular. */
static double solve_cond(const double *J, double *b) {
    double a[NQ * NQ], e[NQ], norm = 0.0, inorm = 0.0;
    int piv[NQ];
    memcpy(a, J, sizeof a);
    for (int j = 0; j < NQ; j++) {
        double s = 0.0;
        for (int i = 0; i < NQ; i++) s += fabs(J[i + NQ * j]);
        if (s > norm) norm = s;
    }
    if (lu(a, piv, NQ) != 0) return -1.0;
    lu_solve(a, piv, NQ, b);
    for (int j = 0; j < NQ; j++) {
        double s = 0.0;
        for (int i = 0; i < NQ; i++) e[i] = (i == j);
        lu_solve(a, piv, NQ, e);
        for (int i = 0; i < NQ; i++) s += fabs(e[i]);
        if (s > inorm) inorm = s;
    }
    return norm * inorm;
}

static double maxabs(const double *v, int n) {
    double s = 0.0;
    for (int i = 0; i < n; i++) if (fabs(v[i]) > s || v[i] != v[i]) s = (v[i] != v[i]) ? INFINITY : fabs(v[i]);
    return s;
}

/* Newton at fixed inputs; q_left/q_right updated in place. 0 converged, 1 not. e = eval at solution. */
static int newton(ModelInstance *m, double *qL, double *qR, const double *in, Eval *e, double tol) {
    for (int it = 0; it < 40; it++) {
        if (evaluate(m, qL, qR, in, e)) return 1;
        double res = fmax(maxabs(e->r[0], NQ), maxabs(e->r[1], NQ));
        if (res < tol) return 0;
        if (!(res < 1.0)) return 1;
        double dL[NQ], dR[NQ];
        memcpy(dL, e->r[0], sizeof dL);
        memcpy(dR, e->r[1], sizeof dR);
        if (solve_cond(e->J[0], dL) < 0 || solve_cond(e->J[1], dR) < 0) return 1;
        for (int i = 0; i < NQ; i++) { qL[i] -= dL[i]; qR[i] -= dR[i]; }
    }
    return (fmax(maxabs(e->r[0], NQ), maxabs(e->r[1], NQ)) < 1e3 * tol) ? 0 : 1;
}

static const char *CHIR_NAMES[3] = {"upright (wishbones/tie rod)", "pushrod-rocker", "drop link-ARB arm"};

/* toggle / branch-flip checks at a converged pose */
static int check_pose(ModelInstance *m, Eval *e, const double *in) {
    for (int s = 0; s < 2; s++) {
        double b[NQ] = {0};
        double cond = solve_cond(e->J[s], b);
        if (cond < 0 || cond > m->r[VR_cond_max] || cond != cond) {
            model_log(m, "%s corner: linkage near toggle at z_left = %.2f mm, z_right = %.2f mm, rack = %.2f mm "
                      "(Jacobian condition number %.3g > cond_max %.3g)", s ? "right" : "left",
                      in[0] * 1e3, in[1] * 1e3, in[2] * 1e3, cond, m->r[VR_cond_max]);
            return 1;
        }
        for (int k = 0; k < 3; k++) {
            double sg = (e->chir[s][k] > 0) - (e->chir[s][k] < 0);
            if (sg != m->r[VR_chir0 + 3 * s + k]) {
                model_log(m, "%s corner: assembly branch flipped (%s chirality changed sign) at z_left = %.2f mm, "
                          "z_right = %.2f mm, rack = %.2f mm", s ? "right" : "left", CHIR_NAMES[k],
                          in[0] * 1e3, in[1] * 1e3, in[2] * 1e3);
                return 1;
            }
        }
    }
    return 0;
}

/* substep from a to b with bisection on failure */
static int substep(ModelInstance *m, const double *a, const double *b, int depth, Eval *e) {
    double qL[NQ], qR[NQ];
    memcpy(qL, &m->r[VR_q_left], sizeof qL);
    memcpy(qR, &m->r[VR_q_right], sizeof qR);
    if (newton(m, qL, qR, b, e, m->r[VR_newton_tol]) == 0) {
        if (check_pose(m, e, b)) return 1;
        memcpy(&m->r[VR_q_left], qL, sizeof qL);
        memcpy(&m->r[VR_q_right], qR, sizeof qR);
        return 0;
    }
    if (depth >= 8) {
        model_log(m, "Newton did not converge at z_left = %.2f mm, z_right = %.2f mm, rack = %.2f mm "
                  "(linkage at or past toggle?)", b[0] * 1e3, b[1] * 1e3, b[2] * 1e3);
        return 1;
    }
    double mid[3];
    for (int i = 0; i < 3; i++) mid[i] = 0.5 * (a[i] + b[i]);
    if (substep(m, a, mid, depth + 1, e)) return 1;
    return substep(m, mid, b, depth + 1, e);
}

static void outputs(ModelInstance *m, Eval *e) {
    double *r = m->r;
    double dq[2][NQ], dy[2][NY];
    for (int s = 0; s < 2; s++) {
        for (int i = 0; i < NQ; i++) dq[s][i] = -e->rz[s][i];
        solve_cond(e->J[s], dq[s]);
        for (int i = 0; i < NY; i++) {
            dy[s][i] = 0.0;
            for (int j = 0; j < NQ; j++) dy[s][i] += e->Y[s][i + NY * j] * dq[s][j];
        }
        double b[NQ] = {0};
        r[s ? VR_cond_right : VR_cond_left] = solve_cond(e->J[s], b);
    }
    r[VR_z_wheel_left] = e->y[SY_z_wheel_left];
    r[VR_z_wheel_right] = e->y[SY_z_wheel_right];
    r[VR_z_avg] = 0.5 * (e->y[SY_z_wheel_left] + e->y[SY_z_wheel_right]);
    r[VR_dz] = e->y[SY_z_wheel_left] - e->y[SY_z_wheel_right];
    r[VR_rack_travel_used] = r[VR_state_in + 2];
    r[VR_y_wheel_left] = e->y[SY_y_wheel_left];
    r[VR_y_wheel_right] = e->y[SY_y_wheel_right];
    r[VR_damper_compression_left] = e->y[SY_damper_compression_left];
    r[VR_damper_compression_right] = e->y[SY_damper_compression_right];
    r[VR_rocker_angle_left] = e->y[SY_rocker_angle_left];
    r[VR_rocker_angle_right] = e->y[SY_rocker_angle_right];
    r[VR_heave_spring_compression] = e->y[SY_heave_spring_compression];
    r[VR_heave_damper_compression] = e->y[SY_heave_damper_compression];
    r[VR_arb_twist] = e->y[SY_arb_twist];
    r[VR_roll_angle] = e->y[SY_roll_angle];
    r[VR_steer_angle_left] = e->y[SY_steer_angle_left];
    r[VR_steer_angle_right] = e->y[SY_steer_angle_right];
    r[VR_steer_angle] = 0.5 * (e->y[SY_steer_angle_left] + e->y[SY_steer_angle_right]);
    r[VR_camber_left] = e->y[SY_camber_left];
    r[VR_camber_right] = e->y[SY_camber_right];
    /* exact motion ratios: own wheel, heave direction (dz_L = dz_R), roll direction (dz_L = -dz_R = 1/2) */
    r[VR_mr_damper_left] = 1.0 / dy[0][SY_damper_compression_left];
    r[VR_mr_damper_right] = 1.0 / dy[1][SY_damper_compression_right];
    r[VR_mr_torsion_left] = 1.0 / dy[0][SY_rocker_angle_left];
    r[VR_mr_torsion_right] = 1.0 / dy[1][SY_rocker_angle_right];
    r[VR_mr_heave_spring] = 2.0 / (dy[0][SY_heave_spring_compression] + dy[1][SY_heave_spring_compression]);
    r[VR_mr_heave_damper] = 2.0 / (dy[0][SY_heave_damper_compression] + dy[1][SY_heave_damper_compression]);
    double dcar = 0.5 * (dy[0][SY_roll_angle] - dy[1][SY_roll_angle]);
    double darb = 0.5 * (dy[0][SY_arb_twist] - dy[1][SY_arb_twist]);
    r[VR_mr_arb] = r[VR_track] * dcar / darb;
}

/* continue from the last solved inputs (state_in) to the current inputs */
static int solve_to_inputs(ModelInstance *m) {
    double a[3], b[3] = {m->r[VR_z_left], m->r[VR_z_right], m->r[VR_rack_travel]};
    memcpy(a, &m->r[VR_state_in], sizeof a);
    double n1 = fabs(b[0] - a[0]) / m->r[VR_max_step], n2 = fabs(b[1] - a[1]) / m->r[VR_max_step];
    double n3 = fabs(b[2] - a[2]) / m->r[VR_max_step_rack];
    int n = (int)ceil(fmax(fmax(n1, n2), n3));
    if (n < 1) n = 1;
    Eval e;
    double prev[3];
    memcpy(prev, a, sizeof prev);
    for (int k = 1; k <= n; k++) {
        double pt[3];
        for (int i = 0; i < 3; i++) pt[i] = a[i] + (b[i] - a[i]) * (double)k / n;
        if (substep(m, prev, pt, 0, &e)) return 1;
        memcpy(prev, pt, sizeof prev);
    }
    memcpy(&m->r[VR_state_in], b, sizeof b);
    outputs(m, &e);
    return 0;
}

static const char *LOOP_NAMES[NQ] = {"kingpin (upper/lower wishbone)", "tie rod", "pushrod", "drop link",
                                     "wheel-centre height"};

int model_setup(ModelInstance *m) {
    double *r = m->r;
    if (!(r[VR_max_step] > 0) || !(r[VR_max_step_rack] > 0) || !(r[VR_cond_max] > 1) || !(r[VR_newton_tol] > 0)) {
        model_log(m, "max_step, max_step_rack, newton_tol must be > 0 and cond_max > 1");
        return 1;
    }
    for (int i = 0; i < SUSP_N_PARAM; i++) r[VR_hp_right + i] = r[VR_hp_left + i];
    for (int i = 0; i < SUSP_N_MIRROR; i++) r[VR_hp_right + SUSP_MIRROR_Y[i]] *= -1.0;
    for (int i = 0; i < NQ; i++) r[VR_q_left + i] = r[VR_q_right + i] = 0.0;
    for (int i = 0; i < 3; i++) r[VR_state_in + i] = 0.0;
    /* assemble at the design position */
    Eval e;
    double zero[3] = {0.0, 0.0, 0.0};
    if (newton(m, &r[VR_q_left], &r[VR_q_right], zero, &e, r[VR_newton_tol])) {
        int k = 0;
        for (int i = 1; i < NQ; i++) if (fabs(e.r[0][i]) > fabs(e.r[0][k])) k = i;
        model_log(m, "left corner: cannot assemble at design position: %s loop does not close (residual %.4g m)",
                  LOOP_NAMES[k], e.r[0][k]);
        return 1;
    }
    for (int s = 0; s < 2; s++)
        for (int k = 0; k < 3; k++) r[VR_chir0 + 3 * s + k] = (e.chir[s][k] > 0) - (e.chir[s][k] < 0);
    return solve_to_inputs(m);
}

int model_step(ModelInstance *m, double t, double h) {
    (void)t;
    (void)h;
    return solve_to_inputs(m);
}
