#include "refcar_model.h"

#define R(name) (m->r[VR_##name])

static void eval(ModelInstance *m) {
    const double *p = &m->r[VR_p];     /* contiguous block, row-major DIM_p_0 x DIM_p_1 */
    double *cs = &m->r[VR_col_sum];
    double w = 0.0;
    for (int j = 0; j < DIM_p_1; j++) cs[j] = 0.0;
    for (int i = 0; i < DIM_p_0; i++)
        for (int j = 0; j < DIM_p_1; j++) {
            cs[j] += R(gain) * p[i * DIM_p_1 + j];
            w += (i * DIM_p_1 + j + 1) * p[i * DIM_p_1 + j];
        }
    R(weighted) = R(gain) * w;
}

int model_setup(ModelInstance *m) { eval(m); return 0; }

int model_step(ModelInstance *m, double t, double h) { (void)t; (void)h; eval(m); return 0; }
