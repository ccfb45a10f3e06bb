/* aero_table.h: the baked aero map (defined in aero_table.c, generated at build time by
   refcar.aeromap.fmu_build_inputs from the vehicle XML's <aero> element). */
#ifndef AERO_TABLE_H
#define AERO_TABLE_H

#define AERO_NUM_AXES 5    /* front_ride_height, rear_ride_height, yaw_angle, roll_angle, steer_angle */
#define AERO_NUM_OUTPUTS 6 /* Cx, Czf, Czr, Cyf, Cyr, Cmx */

extern const int AERO_AXIS_LEN[AERO_NUM_AXES];
extern const double *const AERO_AXIS[AERO_NUM_AXES]; /* SI: m, m, rad, rad, rad; strictly increasing */
/* Node-major: AERO_TABLE[node * AERO_NUM_OUTPUTS + k], node = row-major index over the axes
   (the last axis, steer_angle, varies fastest). */
extern const double AERO_TABLE[];

#endif
