/* Table: reads "t y" rows (lines starting with '#' are comments) from resources/<file>
   when initialization ends; y(t) = y_i of the last row with t_i <= t (y_0 before t_0). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cfmu.h"

#define MAX_ROWS 256

typedef struct {
    int n;
    double t[MAX_ROWS], y[MAX_ROWS];
} Rows;

int cfmu_setup(CfmuInstance *c) {
    char path[4096];
    snprintf(path, sizeof path, "%s%s", c->resources, c->d.file ? c->d.file : "");
    FILE *f = fopen(path, "r");
    if (!f) {
        cfmu_error(c, "cannot open the table %s", path);
        return 1;
    }
    Rows *r = calloc(1, sizeof *r);
    char line[256];
    while (r && fgets(line, sizeof line, f)) {
        if (line[0] == '#' || line[0] == '\n') continue;
        if (r->n == MAX_ROWS || sscanf(line, "%lf %lf", &r->t[r->n], &r->y[r->n]) != 2) {
            cfmu_error(c, "%s: row %d is not \"t y\" (or more than %d rows)", path, r->n + 1, MAX_ROWS);
            fclose(f);
            free(r);
            return 1;
        }
        r->n++;
    }
    fclose(f);
    free(c->model);
    c->model = r;
    return r && r->n > 0 ? 0 : (cfmu_error(c, "%s holds no rows", path), 1);
}

void cfmu_calculate(CfmuInstance *c) {
    CfmuData *d = &c->d;
    const Rows *r = c->model;
    if (!r) return;  /* before initialization ends */
    int i = 0;
    while (i + 1 < r->n && r->t[i + 1] <= d->time) i++;
    d->y = r->y[i];
    d->rows = r->n;
}

int cfmu_step(CfmuInstance *c, double t, double h) { (void)c; (void)t; (void)h; return 0; }

void cfmu_event(CfmuInstance *c) { (void)c; }
