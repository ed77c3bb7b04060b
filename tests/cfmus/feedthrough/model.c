/* Feedthrough: out_<type> = in_<type> for every scalar type (the FMI 2.0 build has Float64,
   Int32, Boolean and String); out_string_length = strlen(in_string). */
#include <string.h>

#include "cfmu.h"

int cfmu_setup(CfmuInstance *c) { (void)c; return 0; }

void cfmu_calculate(CfmuInstance *c) {
    CfmuData *d = &c->d;
    d->out_float64 = d->in_float64;
    d->out_float32 = d->in_float32;
    d->out_int8 = d->in_int8;
    d->out_uint8 = d->in_uint8;
    d->out_int16 = d->in_int16;
    d->out_uint16 = d->in_uint16;
    d->out_int32 = d->in_int32;
    d->out_uint32 = d->in_uint32;
    d->out_int64 = d->in_int64;
    d->out_uint64 = d->in_uint64;
    d->out_boolean = d->in_boolean;
    cfmu_copy_string(&d->out_string, d->in_string);
    d->out_string_length = (int32_t)strlen(d->out_string);
}

int cfmu_step(CfmuInstance *c, double t, double h) { (void)c; (void)t; (void)h; return 0; }

void cfmu_event(CfmuInstance *c) { (void)c; }
