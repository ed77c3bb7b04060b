/* GainArray: y[i] = k u[i], i = 0..2. */
#include "cfmu.h"

int cfmu_setup(CfmuInstance *c) { (void)c; return 0; }

void cfmu_calculate(CfmuInstance *c) {
    for (int i = 0; i < 3; i++) c->d.y[i] = c->d.k * c->d.u[i];
}

int cfmu_step(CfmuInstance *c, double t, double h) { (void)c; (void)t; (void)h; return 0; }

void cfmu_event(CfmuInstance *c) { (void)c; }
