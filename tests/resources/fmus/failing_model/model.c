#include "refcar_model.h"

#define R(name) (m->r[VR_##name])

int model_setup(ModelInstance *m) {
    if (!(R(p) > 0)) { model_log(m, "parameter p = %g; expected > 0 (test model refuses)", R(p)); return 1; }
    R(y) = R(p) * m->time;
    return 0;
}

int model_step(ModelInstance *m, double t, double h) {
    if (t + h > R(fail_at) + 1e-12) {
        model_log(m, "solver blew up at t = %g s (test model)", t);
        return 1;
    }
    R(y) = R(p) * (t + h);
    return 0;
}
