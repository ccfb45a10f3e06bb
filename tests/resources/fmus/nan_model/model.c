#include "refcar_model.h"

#define R(name) (m->r[VR_##name])

static void eval(ModelInstance *m, double t) {
    R(y) = (t < R(t_nan) - 1e-12) ? sin(t) : NAN;
    R(z) = (t < R(t_nan_local) - 1e-12) ? cos(t) : NAN;
}

int model_setup(ModelInstance *m) { eval(m, m->time); return 0; }

int model_step(ModelInstance *m, double t, double h) { eval(m, t + h); return 0; }
