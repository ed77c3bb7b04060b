/* Ticker: ticks += 1 at each event in which the input clock tick is active. */
#include "cfmu.h"

int cfmu_setup(CfmuInstance *c) { (void)c; return 0; }

void cfmu_calculate(CfmuInstance *c) { (void)c; }

int cfmu_step(CfmuInstance *c, double t, double h) { (void)c; (void)t; (void)h; return 0; }

void cfmu_event(CfmuInstance *c) {
    for (size_t i = 0; i < CFMU_N_VARS; i++) {
        if (CFMU_VARS[i].type == CFMU_CLOCK && c->clock_active[i]) c->d.ticks++;
    }
}
