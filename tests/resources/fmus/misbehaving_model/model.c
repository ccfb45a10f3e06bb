/* Test model that misbehaves on purpose: y = t, and from hang_at / crash_at / abort_at on a step
   never returns / segfaults / aborts; model exchange: der(x) = blowup_rate x^3, which blows up
   in finite time (x = 1 / sqrt(1 - 2 blowup_rate t)). */
#include <signal.h>
#include <stdlib.h>
#include "refcar_model.h"

#define R(name) (m->r[VR_##name])

static volatile double sink;

static int misbehave(ModelInstance *m, double t) {
    if (t >= R(abort_at)) abort();
    if (t >= R(crash_at)) {
        volatile double *p = NULL;
        sink = *p;
    }
    if (t >= R(hang_at)) {
        for (;;) sink += 1.0;
    }
    return 0;
}

int model_setup(ModelInstance *m) {
    R(y) = m->time;
    R(xo) = R(x);
    return 0;
}

int model_step(ModelInstance *m, double t, double h) {
    misbehave(m, t);
    R(y) = t + h;
    R(xo) = R(x);
    return 0;
}

int model_derivatives(ModelInstance *m, double t, double *der) {
    misbehave(m, t);
    der[0] = R(blowup_rate) * R(x) * R(x) * R(x);
    R(y) = t;
    R(xo) = R(x);
    return 0;
}
