/* 1-DOF mass-spring-damper m x'' + c x' + k x = u: co-simulation by RK4 sub-steps (u held over the step);
   model exchange: states x, v and their derivatives (model_derivatives). */
#include "refcar_model.h"

#define R(name) (m->r[VR_##name])

static void outputs(ModelInstance *m) {
    R(pos) = R(x);
    R(pos_mm) = 1000.0 * R(x);
    R(vel) = R(v);
}

int model_setup(ModelInstance *m) {
    if (!(R(m) > 0)) { model_log(m, "mass m = %g kg; expected > 0", R(m)); return 1; }
    if (!(R(substep) > 0)) { model_log(m, "substep = %g s; expected > 0", R(substep)); return 1; }
    R(x) = R(x0);
    R(v) = R(v0);
    outputs(m);
    return 0;
}

static void f(const ModelInstance *m, double x, double v, double *dx, double *dv) {
    *dx = v;
    *dv = (R(u) - R(c) * v - R(k) * x) / R(m);
}

int model_step(ModelInstance *m, double t, double h) {
    (void)t;
    int n = (int)ceil(h / R(substep) - 1e-9);
    if (n < 1) n = 1;
    double dt = h / n, x = R(x), v = R(v);
    for (int i = 0; i < n; i++) {
        double k1x, k1v, k2x, k2v, k3x, k3v, k4x, k4v;
        f(m, x, v, &k1x, &k1v);
        f(m, x + 0.5 * dt * k1x, v + 0.5 * dt * k1v, &k2x, &k2v);
        f(m, x + 0.5 * dt * k2x, v + 0.5 * dt * k2v, &k3x, &k3v);
        f(m, x + dt * k3x, v + dt * k3v, &k4x, &k4v);
        x += dt / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
        v += dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
    }
    R(x) = x;
    R(v) = v;
    outputs(m);
    return 0;
}

int model_derivatives(ModelInstance *m, double t, double *der) {
    (void)t;
    f(m, R(x), R(v), &der[0], &der[1]);
    outputs(m);
    return 0;
}
