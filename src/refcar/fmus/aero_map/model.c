/* Aero map FMU of the reference car: multilinear interpolation on a regular 5-D grid.

   The same scheme as scipy's RegularGridInterpolator(method="linear"): per axis, the cell
   [a_i, a_i+1] holding x and the weight t = (x - a_i) / (a_i+1 - a_i); the result is the sum over
   the cell's 32 corners of the corner value times the product of t or (1 - t) per axis.
   Inputs outside an axis are clamped to its bounds and flagged (out_of_range = 1), or make the
   step fail when fail_out_of_range = 1. Nothing is extrapolated. */
#include "refcar_model.h"
#include "aero_table.h"

static const int VR_IN[AERO_NUM_AXES] = {
    VR_front_ride_height, VR_rear_ride_height, VR_yaw_angle, VR_roll_angle, VR_steer_angle};
static const char *const IN_NAME[AERO_NUM_AXES] = {
    "front_ride_height", "rear_ride_height", "yaw_angle", "roll_angle", "steer_angle"};
static const int VR_OUT[AERO_NUM_OUTPUTS] = {VR_Cx, VR_Czf, VR_Czr, VR_Cyf, VR_Cyr, VR_Cmx};

static int evaluate(ModelInstance *m, double t)
{
    int idx[AERO_NUM_AXES];
    double w[AERO_NUM_AXES];
    long stride[AERO_NUM_AXES];
    double out[AERO_NUM_OUTPUTS] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    int flag = 0;

    for (int a = 0; a < AERO_NUM_AXES; a++) {
        const double *ax = AERO_AXIS[a];
        const int n = AERO_AXIS_LEN[a];
        double x = m->r[VR_IN[a]];
        const double tol = 1e-12 * fmax(1.0, fmax(fabs(ax[0]), fabs(ax[n - 1])));
        if (!isfinite(x)) {
            model_log(m, "aero_map: input %s = %g at t = %g s; expected a finite number", IN_NAME[a], x, t);
            return 1;
        }
        if (x < ax[0] - tol || x > ax[n - 1] + tol) {
            if (m->r[VR_fail_out_of_range] != 0.0) {
                model_log(m, "aero_map: input %s = %g at t = %g s is outside the map axis [%g, %g]",
                          IN_NAME[a], x, t, ax[0], ax[n - 1]);
                return 1;
            }
            flag = 1;
        }
        if (x < ax[0]) x = ax[0];
        if (x > ax[n - 1]) x = ax[n - 1];
        int i = 0;
        while (i < n - 2 && x > ax[i + 1]) i++;
        idx[a] = i;
        w[a] = (x - ax[i]) / (ax[i + 1] - ax[i]);
    }
    stride[AERO_NUM_AXES - 1] = 1;
    for (int a = AERO_NUM_AXES - 2; a >= 0; a--) stride[a] = stride[a + 1] * AERO_AXIS_LEN[a + 1];

    for (int c = 0; c < (1 << AERO_NUM_AXES); c++) {
        double weight = 1.0;
        long node = 0;
        for (int a = 0; a < AERO_NUM_AXES; a++) {
            const int hi = (c >> (AERO_NUM_AXES - 1 - a)) & 1;
            weight *= hi ? w[a] : 1.0 - w[a];
            node += (long)(idx[a] + hi) * stride[a];
        }
        const double *v = &AERO_TABLE[node * AERO_NUM_OUTPUTS];
        for (int k = 0; k < AERO_NUM_OUTPUTS; k++) out[k] += weight * v[k];
    }
    for (int k = 0; k < AERO_NUM_OUTPUTS; k++) m->r[VR_OUT[k]] = out[k];
    m->r[VR_out_of_range] = (double)flag;
    return 0;
}

int model_setup(ModelInstance *m)
{
    for (int a = 0; a < AERO_NUM_AXES; a++) {
        if (AERO_AXIS_LEN[a] < 2) {
            model_log(m, "aero_map: axis %s has %d values; expected >= 2", IN_NAME[a], AERO_AXIS_LEN[a]);
            return 1;
        }
    }
    return evaluate(m, m->time);
}

int model_step(ModelInstance *m, double t, double h)
{
    (void)h;
    return evaluate(m, t);
}
