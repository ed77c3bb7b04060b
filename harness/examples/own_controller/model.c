/* JointPID: per joint i, e_i = theta_i* - theta_i,
       dp_i = Kp_i e_i + Kd_i (dtheta_i* - dtheta_i) + Ki_i z_i + Ka_i ddtheta_i*,  |dp_i| <= dp_max,
   z_i the integral of e_i (a co-simulation step adds e_i h, e_i held over the step).
   The outputs depend directly on the inputs (direct feedthrough), as the sliding-mode
   controller's do: run it before the plant (Gauss-Seidel) or one step late (Jacobi). */
#include "cfmu.h"

static double limit(double x, double bound) { return x > bound ? bound : x < -bound ? -bound : x; }

int cfmu_setup(CfmuInstance *c) {
    if (!(c->d.dp_max >= 0)) {
        cfmu_error(c, "dp_max must be >= 0 kPa, got %g", c->d.dp_max);
        return 1;
    }
    return 0;
}

void cfmu_calculate(CfmuInstance *c) {
    CfmuData *d = &c->d;
    double e1 = d->theta1_ref - d->theta1, e2 = d->theta2_ref - d->theta2;
    double de1 = d->dtheta1_ref - d->dtheta1, de2 = d->dtheta2_ref - d->dtheta2;
    d->dp_s = limit(d->Kp1 * e1 + d->Kd1 * de1 + d->Ki1 * d->z1 + d->Ka1 * d->ddtheta1_ref, d->dp_max);
    d->dp_e = limit(d->Kp2 * e2 + d->Kd2 * de2 + d->Ki2 * d->z2 + d->Ka2 * d->ddtheta2_ref, d->dp_max);
}

int cfmu_step(CfmuInstance *c, double t, double h) {
    (void)t;
    CfmuData *d = &c->d;
    d->z1 += (d->theta1_ref - d->theta1) * h;
    d->z2 += (d->theta2_ref - d->theta2) * h;
    return 0;
}

void cfmu_event(CfmuInstance *c) { (void)c; }
