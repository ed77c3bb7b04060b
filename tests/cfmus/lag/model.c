/* Lag: T dx/dt = k u - x, y = x. A co-simulation step holds u and is exact:
   x(t + h) = k u + (x(t) - k u) exp(-h / T). */
#include <math.h>

#include "cfmu.h"

int cfmu_setup(CfmuInstance *c) {
    if (!(c->d.T > 0)) {
        cfmu_error(c, "T must be > 0, got %g", c->d.T);
        return 1;
    }
    return 0;
}

void cfmu_calculate(CfmuInstance *c) {
    CfmuData *d = &c->d;
    d->y = d->x;
    d->der_x = (d->k * d->u - d->x) / d->T;
}

int cfmu_step(CfmuInstance *c, double t, double h) {
    (void)t;
    CfmuData *d = &c->d;
    double target = d->k * d->u;
    d->x = target + (d->x - target) * exp(-h / d->T);
    return 0;
}

void cfmu_event(CfmuInstance *c) { (void)c; }
