/* refcar_common.h: helpers shared by the reference car's models (acceleration, vehicle).
 * Copied into each FMU's sources at build time (refcar.acceleration.common_sources); include it
 * after the generated engine-map header (acceleration_tables.h). */
#ifndef REFCAR_COMMON_H
#define REFCAR_COMMON_H
#include <math.h>

static inline double sgn1(double x) { return x < 0.0 ? -1.0 : 1.0; } /* sgn(0) := 1 (MFeval) */

static inline double clamp(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

/* interval of a strictly increasing axis holding x and the weight in it; clamped at the ends */
static inline int bracket(const double *xs, int n, double x, double *frac) {
    if (n < 2 || x <= xs[0]) { *frac = 0.0; return 0; }
    if (x >= xs[n - 1]) { *frac = 1.0; return n - 2; }
    int lo = 0, hi = n - 1;
    while (hi - lo > 1) {
        int mid = (lo + hi) / 2;
        if (xs[mid] <= x) lo = mid; else hi = mid;
    }
    *frac = (x - xs[lo]) / (xs[lo + 1] - xs[lo]);
    return lo;
}

#ifdef ENGINE_MAP_N_SPEED
/* bilinear engine map, clamped at its edges [N m] */
static inline double engine_torque(double rpm, double throttle) {
    double fs, ft;
    int i = bracket(ENGINE_MAP_SPEED_RPM, ENGINE_MAP_N_SPEED, rpm, &fs);
    if (ENGINE_MAP_N_THROTTLE == 1) {
        return (1 - fs) * ENGINE_MAP_TORQUE_NM[i] + fs * ENGINE_MAP_TORQUE_NM[i + 1];
    }
    int j = bracket(ENGINE_MAP_THROTTLE, ENGINE_MAP_N_THROTTLE, throttle, &ft);
    const int nt = ENGINE_MAP_N_THROTTLE;
    double t00 = ENGINE_MAP_TORQUE_NM[i * nt + j], t01 = ENGINE_MAP_TORQUE_NM[i * nt + j + 1];
    double t10 = ENGINE_MAP_TORQUE_NM[(i + 1) * nt + j], t11 = ENGINE_MAP_TORQUE_NM[(i + 1) * nt + j + 1];
    return (1 - fs) * ((1 - ft) * t00 + ft * t01) + fs * ((1 - ft) * t10 + ft * t11);
}
#endif

#endif
