/* refcar_sample.c: model exchange of a reference-car model without continuous states (a sampled,
 * discrete-time model), shared by the FMI 2.0 and FMI 3.0 wrappers.
 *
 * The model is stepped at time events t_k = start_time + k MODEL_SAMPLE_PERIOD. At t_k it steps from
 * t_(k-1) by the sample period with the inputs it held since t_(k-1), then holds the inputs of t_k:
 * the zero-order hold of co-simulation, so outputs at the sample times equal the co-simulation
 * FMU's at the same communication points.
 */
#include "refcar_model.h"

void refcar_hold_inputs(ModelInstance *m) {
    for (int i = 0; i < NUM_REALS; i++)
        if (VAR_IS_INPUT[i]) m->held[i] = m->r[i];
}

double refcar_next_sample(const ModelInstance *m) {
    return m->start_time + (double)(m->sample_count + 1) * MODEL_SAMPLE_PERIOD;
}

int refcar_sample(ModelInstance *m) {
#if NUM_STATES == 0
    double next = refcar_next_sample(m);
    if (!(m->time >= next - 1e-9 * MODEL_SAMPLE_PERIOD)) return 0;
    double now[NUM_REALS];
    for (int i = 0; i < NUM_REALS; i++) {
        now[i] = m->r[i];
        if (VAR_IS_INPUT[i]) m->r[i] = m->held[i];
    }
    double t = m->last_sample, h = m->time - m->last_sample;
    int rc = model_step(m, t, h);
    for (int i = 0; i < NUM_REALS; i++)
        if (VAR_IS_INPUT[i]) m->r[i] = now[i];
    if (rc != 0) return rc;
    m->last_sample = m->time;
    while (refcar_next_sample(m) <= m->time + 1e-9 * MODEL_SAMPLE_PERIOD) m->sample_count++;
    refcar_hold_inputs(m);
#else
    (void)m;
#endif
    return 0;
}
