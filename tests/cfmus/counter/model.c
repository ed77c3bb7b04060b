/* Counter: at each step count += increment while enable; odd = count is odd. */
#include "cfmu.h"

int cfmu_setup(CfmuInstance *c) { (void)c; return 0; }

void cfmu_calculate(CfmuInstance *c) { c->d.odd = c->d.count % 2 != 0; }

int cfmu_step(CfmuInstance *c, double t, double h) {
    (void)t; (void)h;
    if (c->d.enable) c->d.count += c->d.increment;
    return 0;
}

void cfmu_event(CfmuInstance *c) { (void)c; }
