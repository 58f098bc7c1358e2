/*
 * A plain C reference of quadtrack's closed loop, for the speed benchmark only.
 *
 * The paper's study (Xuan-Mung & Hong 2019, Section 6) with RAS-BSC under quadtrack's `matched`
 * preset: plant (2) with RK4 x 4 substeps per 400 Hz period, the ESO (8) integrated by RK4 with
 * the applied input, the backstepping law (23)-(46) with the algebraic loops solved, the
 * per-channel saturation (3)-(4), the disturbance (60) from t = 50 s. No recording.
 * It follows quadtrack's compiled kernels operation by operation so that both give the same
 * trajectory; the benchmark prints the difference of the final states.
 *
 * Build: cc -O2 -o rasbsc_loop rasbsc_loop.c -lm.   Run: ./rasbsc_loop REPEATS
 * Prints: the median and minimum wall time per run [s] and the final plant state.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "rasbsc_params.h"

static double wrap(double a) { return a - 2.0 * M_PI * floor((a + M_PI) / (2.0 * M_PI)); }

static void b1(double f, double t, double p, double *o) {
    double sf = sin(f), cf = cos(f), st = sin(t), ct = cos(t), sp = sin(p), cp = cos(p);
    o[0] = cf * st * cp + sf * sp;
    o[1] = cf * st * sp - sf * cp;
    o[2] = cf * ct;
}

static void plant_deriv(const double *x, const double *u, const double *d, double *out) {
    double b[3];
    b1(x[6], x[7], x[8], b);
    for (int i = 0; i < 3; i++) out[i] = x[3 + i];
    for (int i = 0; i < 3; i++) out[3 + i] = (b[i] * u[0] - L1[i] * x[3 + i] + d[i]) / M;
    out[5] -= G;
    for (int i = 0; i < 3; i++) out[6 + i] = x[9 + i];
    for (int i = 0; i < 3; i++) {
        double b2 = i == 2 ? CD : ARM;
        double mom = b2 * u[1 + i] - L2[i] * x[9 + i];
        mom += J[i] * d[3 + i]; /* d2 as angular acceleration */
        out[9 + i] = mom / J[i];
    }
}

static void ph_value(double t, const double *ph, double *d) {
    if (t < ONSET) { for (int i = 0; i < 6; i++) d[i] = 0.0; return; }
    for (int i = 0; i < 6; i++) d[i] = 0.0 + DAMP[i] * ph[i];
}
static void ph_advance(const double *rot, double *ph) {
    for (int i = 0; i < 6; i++) {
        double s = ph[i], c = ph[6 + i];
        ph[i] = s * rot[6 + i] + c * rot[i];
        ph[6 + i] = c * rot[6 + i] - s * rot[i];
    }
}

static void rk4_plant(double t, double h, double *x, const double *u, const double *rot, double *ph) {
    double k1[12], k2[12], k3[12], k4[12], xt[12], d[6];
    ph_value(t, ph, d);
    plant_deriv(x, u, d, k1);
    ph_advance(rot, ph);
    ph_value(t + 0.5 * h, ph, d);
    for (int i = 0; i < 12; i++) xt[i] = x[i] + 0.5 * h * k1[i];
    plant_deriv(xt, u, d, k2);
    for (int i = 0; i < 12; i++) xt[i] = x[i] + 0.5 * h * k2[i];
    plant_deriv(xt, u, d, k3);
    ph_advance(rot, ph);
    ph_value(t + h, ph, d);
    for (int i = 0; i < 12; i++) xt[i] = x[i] + h * k3[i];
    plant_deriv(xt, u, d, k4);
    for (int i = 0; i < 12; i++) x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

static void eso_deriv(const double *xh, const double *y, const double *u, double *out) {
    double b[3];
    b1(xh[9], xh[10], xh[11], b);
    for (int i = 0; i < 3; i++) {
        double e = y[i] - xh[i];
        out[i] = xh[3 + i] + 3.0 * W1 * e;
        double acc = xh[6 + i] - L1[i] * xh[3 + i] / M + b[i] * u[0] / M;
        if (i == 2) acc -= G;
        out[3 + i] = acc + 3.0 * W1 * W1 * e;
        out[6 + i] = W1 * W1 * W1 * e;
    }
    for (int i = 0; i < 3; i++) {
        double e = y[3 + i] - xh[9 + i];
        if (i == 2) e = wrap(e);
        double b5 = (i == 2 ? CD : ARM) / J[i];
        out[9 + i] = xh[12 + i] + 3.0 * W2 * e;
        out[12 + i] = (xh[15 + i] - L2[i] * xh[12 + i] / J[i] + b5 * u[1 + i] + 3.0 * W2 * W2 * e);
        out[15 + i] = W2 * W2 * W2 * e;
    }
}

static void eso_rk4(double *xh, const double *y, const double *u, double dt) {
    double k1[18], k2[18], k3[18], k4[18], xt[18];
    eso_deriv(xh, y, u, k1);
    for (int i = 0; i < 18; i++) xt[i] = xh[i] + 0.5 * dt * k1[i];
    eso_deriv(xt, y, u, k2);
    for (int i = 0; i < 18; i++) xt[i] = xh[i] + 0.5 * dt * k2[i];
    eso_deriv(xt, y, u, k3);
    for (int i = 0; i < 18; i++) xt[i] = xh[i] + dt * k3[i];
    eso_deriv(xt, y, u, k4);
    for (int i = 0; i < 18; i++) xh[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

typedef struct { double x2f[3], x5f[3], z1[3], z2[3]; int started; } ctrl_t;

/* RAS-BSC, matched preset (solve, thrust, rate units, attitude_rate zero, filter_init zero) */
static void control(const double *y, const double *xh, double t, ctrl_t *c, double *ucmd,
                    double *x2fdot, double *x5fdot, double *dir) {
    double x2bar[3], r[3], w[3];
    double pd[3] = {20.0 * sin(0.1 * t), 10.0 * sin(0.05 * t), 0.1 * t};
    double vd[3] = {20.0 * 0.1 * cos(0.1 * t), 10.0 * 0.05 * cos(0.05 * t), 0.1};
    for (int i = 0; i < 3; i++) {
        x2bar[i] = -K1[i] * (y[i] - pd[i]) + vd[i];
        double x2f = c->started ? c->x2f[i] : 0.0;
        x2fdot[i] = (x2bar[i] - x2f) / TAU2;
    }
    for (int i = 0; i < 3; i++) {
        double v = xh[3 + i], z1 = c->z1[i];
        r[i] = L1[i] * v / M - K2[i] * (v - x2bar[i] - z1) - xh[6 + i] + x2fdot[i] - K3[i] * z1;
    }
    w[0] = r[0]; w[1] = r[1]; w[2] = r[2] + G;
    {   /* thrust-mode algebraic loop */
        double a = UMAX[0] / M, nc = sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
        double s = (nc <= a || nc < 1e-12) ? 1.0 : 0.5 * (nc + a) / nc;
        w[0] *= s; w[1] *= s; w[2] *= s;
    }
    double nw = sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
    double u1 = M * nw, psid = 0.0, sp = sin(psid), cp = cos(psid), phid;
    if (nw > 1e-12) {
        double arg = (w[0] * sp - w[1] * cp) / nw;
        phid = asin(fmin(1.0, fmax(-1.0, arg)));
        dir[0] = w[0] / nw; dir[1] = w[1] / nw; dir[2] = w[2] / nw;
    } else { phid = 0.0; dir[0] = 0; dir[1] = 0; dir[2] = 1; }
    double thetad = atan2(w[0] * cp + w[1] * sp, w[2]);
    double x4bar[3] = {phid, thetad, psid};
    ucmd[0] = u1;
    for (int i = 0; i < 3; i++) {
        double e4 = xh[9 + i] - x4bar[i];
        if (i == 2) e4 = wrap(e4);
        double x5bar = -K4[i] * e4 + 0.0;
        double x5f = c->started ? c->x5f[i] : 0.0;
        x5fdot[i] = (x5bar - x5f) / TAU5;
        double Ji = J[i], b5 = (i == 2 ? CD : ARM) / Ji, wr = xh[12 + i], z2 = c->z2[i];
        double q = (L2[i] * wr / Ji - K5[i] * (wr - x5bar - z2) - xh[15 + i] + x5fdot[i] - K6[i] * z2);
        double u;
        if (fabs(q) <= b5 * UMAX[1 + i]) u = q / b5;
        else u = (q + b5 * copysign(UMAX[1 + i], q)) / (b5 + b5);
        ucmd[1 + i] = u;
    }
}

static void fly(double *x) {
    const double dt = 0.0025;
    const int nsteps = 60000, nsub = 4;
    const double h = dt / nsub;
    double xh[18] = {0}, y[6], ucmd[4], uapp[4], x2fdot[3], x5fdot[3], dir[3];
    double ph[12] = {0}, rot[12];
    ctrl_t c;
    memset(&c, 0, sizeof c);
    for (int i = 0; i < 6; i++) { rot[i] = sin(DFREQ[i] * 0.5 * h); rot[6 + i] = cos(DFREQ[i] * 0.5 * h); }
    double x0[12] = {-5, 3, 0, 0, 0, 0, 0, 0, 6.0 * M_PI / 180.0, 0, 0, 0};
    memcpy(x, x0, sizeof x0);
    for (int k = 0; k <= nsteps; k++) {
        double t = k * dt;
        if (t + dt >= ONSET)
            for (int i = 0; i < 6; i++) { double a = DFREQ[i] * t + DPHASE[i]; ph[i] = sin(a); ph[6 + i] = cos(a); }
        for (int i = 0; i < 3; i++) { y[i] = x[i]; y[3 + i] = x[6 + i]; }
        control(y, xh, t, &c, ucmd, x2fdot, x5fdot, dir);
        for (int i = 0; i < 4; i++) uapp[i] = fmin(UMAX[i], fmax(-UMAX[i], ucmd[i]));
        /* commit: zeta with the applied input, filters */
        double sc = (uapp[0] - ucmd[0]) / M;
        for (int i = 0; i < 3; i++) {
            double df = sc * dir[i], du2 = uapp[1 + i] - ucmd[1 + i];
            double b5 = (i == 2 ? CD : ARM) / J[i];
            c.z1[i] += dt * (-K3[i] * c.z1[i] + df);
            c.z2[i] += dt * (-K6[i] * c.z2[i] + b5 * du2);
            if (!c.started) { c.x2f[i] = 0.0; c.x5f[i] = 0.0; }
            c.x2f[i] += dt * x2fdot[i];
            c.x5f[i] += dt * x5fdot[i];
        }
        c.started = 1;
        if (k == nsteps) break;
        eso_rk4(xh, y, uapp, dt);
        for (int j = 0; j < nsub; j++) rk4_plant(t + j * h, h, x, uapp, rot, ph);
    }
}

static int cmp(const void *a, const void *b) {
    double d = *(const double *)a - *(const double *)b;
    return (d > 0) - (d < 0);
}

int main(int argc, char **argv) {
    int reps = argc > 1 ? atoi(argv[1]) : 7;
    double x[12], times[64];
    if (reps < 1) reps = 1;
    if (reps > 64) reps = 64;
    fly(x); /* warm-up */
    for (int r = 0; r < reps; r++) {
        struct timespec a, b;
        clock_gettime(CLOCK_MONOTONIC, &a);
        fly(x);
        clock_gettime(CLOCK_MONOTONIC, &b);
        times[r] = (b.tv_sec - a.tv_sec) + 1e-9 * (b.tv_nsec - a.tv_nsec);
    }
    qsort(times, reps, sizeof(double), cmp);
    printf("median_s %.6f\nmin_s %.6f\nstate", times[reps / 2], times[0]);
    for (int i = 0; i < 12; i++) printf(" %.17g", x[i]);
    printf("\n");
    return 0;
}
