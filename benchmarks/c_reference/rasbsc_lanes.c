/*
 * The plain C reference loop of rasbsc_loop.c written in lanes, for the lane benchmark only:
 * what a hand-written program of the same closed loop reaches on this CPU's vector units.
 *
 * Same loop as rasbsc_loop.c (the paper's plant (2) with RK4 x 4 substeps per 400 Hz period,
 * the ESO (8) by RK4, RAS-BSC (23)-(46) under the `matched` preset, saturation (3)-(4),
 * disturbance (60)), written as issue 13's experiment describes: runs in blocks of LANES lanes,
 * every value of a run one element of a GCC vector (`vector_size`: one instruction for all lanes
 * of a block), no branch on a lane's values (selects on comparison masks), sin / cos / asin /
 * atan2 of lane values as branch-free polynomials (the same algorithms as quadtrack._vmath),
 * what depends on time only (reference, disturbance phasors) computed once per period for the
 * block, each thread owning whole blocks for the whole flight. Lanes differ by mass; lane 0
 * flies the nominal 2 kg (the benchmark compares its final state with rasbsc_loop.c's).
 * Left out, as in rasbsc_loop.c: quadtrack's streamed metrics, the crash and divergence checks,
 * a stopped lane's masking, recording.
 *
 * Build: cc -O3 -march=native -fno-math-errno -fopenmp -DLANES=4 -o rasbsc_lanes rasbsc_lanes.c -lm
 * Run:   OMP_NUM_THREADS=T ./rasbsc_lanes RUNS STEPS REPEATS
 * Prints: the median and minimum wall time [s] to fly RUNS runs of STEPS periods, the lane
 * count, and lane 0's final plant state.
 */
#include <immintrin.h>
#include <math.h>
#include <omp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef LANES
#define LANES 4
#endif
#define W LANES

typedef double vd __attribute__((vector_size(8 * W)));
typedef long long vl __attribute__((vector_size(8 * W)));

#include "rasbsc_params.h"

/* ---- element-wise helpers (each compiles to one or two vector instructions) ---- */
static inline vd splat(double a) { vd r; for (int l = 0; l < W; l++) r[l] = a; return r; }
static inline vd sel(vl m, vd a, vd b) { return (vd)((m & (vl)a) | (~m & (vl)b)); }
#if W == 4 && defined(__AVX__)
/* GCC turns an element loop of floor into four scalar roundings: the intrinsics instead */
static inline vd vfloor(vd a) { return (vd)_mm256_floor_pd((__m256d)a); }
static inline vd vsqrt(vd a) { return (vd)_mm256_sqrt_pd((__m256d)a); }
#elif W == 8 && defined(__AVX__) && !defined(__AVX512F__)
/* two AVX registers per lane value */
typedef double vh __attribute__((vector_size(32)));
typedef union { vd v; vh h[2]; } split;
static inline vd vfloor(vd a) {
    split s = {a};
    s.h[0] = (vh)_mm256_floor_pd((__m256d)s.h[0]);
    s.h[1] = (vh)_mm256_floor_pd((__m256d)s.h[1]);
    return s.v;
}
static inline vd vsqrt(vd a) {
    split s = {a};
    s.h[0] = (vh)_mm256_sqrt_pd((__m256d)s.h[0]);
    s.h[1] = (vh)_mm256_sqrt_pd((__m256d)s.h[1]);
    return s.v;
}
#elif W == 8 && defined(__AVX512F__)
static inline vd vfloor(vd a) { return (vd)_mm512_roundscale_pd((__m512d)a, 0x09); }
static inline vd vsqrt(vd a) { return (vd)_mm512_sqrt_pd((__m512d)a); }
#else
static inline vd vfloor(vd a) { vd r; for (int l = 0; l < W; l++) r[l] = floor(a[l]); return r; }
static inline vd vsqrt(vd a) { vd r; for (int l = 0; l < W; l++) r[l] = sqrt(a[l]); return r; }
#endif
static inline vd vabs(vd a) { return (vd)((vl)a & ~(vl)splat(-0.0)); }
static inline vd vcopysign(vd a, vd s) {
    vl sign = (vl)splat(-0.0);
    return (vd)(((vl)a & ~sign) | ((vl)s & sign));
}
static inline vd vmin(vd a, vd b) { return sel(a < b, a, b); }
static inline vd vmax(vd a, vd b) { return sel(a > b, a, b); }

/* ---- branch-free transcendentals (quadtrack._vmath's algorithms) ---- */
static inline void vsincos(vd x, vd *s_out, vd *c_out) {
    const double P1 = 1.57079632673412561417e00, P2 = 6.07710050630396597660e-11;
    const double P3 = 2.02226624871116645580e-21, P3T = 8.47842766036889956997e-32;
    vd k = vfloor(x * 0.63661977236758134308 + 0.5);
    vd r = ((x - k * P1) - k * P2) - k * P3;
    r = r - k * P3T;
    vd z = r * r;
    vd ps = ((((1.58969099521155010221e-10 * z - 2.50507602534068634195e-08) * z
               + 2.75573137070700676789e-06) * z - 1.98412698298579493134e-04) * z
             + 8.33333333332248946124e-03) * z - 1.66666666666666324348e-01;
    vd s = r + r * z * ps;
    vd pc = ((((-1.13596475577881948265e-11 * z + 2.08757232129817482790e-09) * z
               - 2.75573143513906633035e-07) * z + 2.48015872894767294178e-05) * z
             - 1.38888888888741095749e-03) * z + 4.16666666666666019037e-02;
    vd c = 1.0 - 0.5 * z + z * z * pc;
    vd h = vfloor(0.5 * k), h1 = vfloor(0.5 * k + 0.5);
    vl odd = (k - 2.0 * h) != 0.0;
    vl neg_s = (h - 2.0 * vfloor(0.5 * h)) != 0.0;
    vl neg_c = (h1 - 2.0 * vfloor(0.5 * h1)) != 0.0;
    vd sw = sel(odd, c, s), cw = sel(odd, s, c);
    *s_out = sel(neg_s, -sw, sw);
    *c_out = sel(neg_c, -cw, cw);
}

static inline vd vatan2(vd y, vd x) {
    const double T8 = 0.41421356237309504880, T16 = 0.19891236737965800691;
    const double T316 = 0.66817863791929891999, PI8 = 0.39269908169872415481;
    vd one = splat(1.0), zero = splat(0.0);
    vd ax = vabs(x), ay = vabs(y);
    vd mx = sel(ay > ax, ay, ax), mn = sel(ay < ax, ay, ax);
    vd t = mn / sel(1e-308 > mx, splat(1e-308), mx);
    vd a1 = sel(t > T16, one, zero), a2 = sel(t > T316, one, zero);
    vd c = a1 * T8 + a2 * (1.0 - T8);
    vd u = (t - c) / (1.0 + t * c), z = u * u;
    vd p = splat(-1.0 / 27.0); /* (-1)^n / (2n + 1) for n = 13 .. 1 */
    for (int n = 12; n >= 1; n--) p = p * z + ((n & 1) ? -1.0 : 1.0) / (2 * n + 1);
    vd r = (a1 + a2) * PI8 + (u + u * z * p);
    vd sw = sel(ay > ax, one, zero);
    r = sw * (M_PI_2 - r) + (1.0 - sw) * r;
    vd neg = sel(vcopysign(one, x) < 0.0, one, zero);
    r = neg * (M_PI - r) + (1.0 - neg) * r;
    return vcopysign(r, y);
}

static inline vd vasin(vd x) { return vatan2(x, vsqrt((1.0 - x) * (1.0 + x))); }

static inline vd wrap(vd a) { return a - 2.0 * M_PI * vfloor((a + M_PI) / (2.0 * M_PI)); }

/* ---- the lanes' kernels, as rasbsc_loop.c ---- */
static inline void b1(vd f, vd t, vd p, vd *o) {
    vd sf, cf, st, ct, sp, cp;
    vsincos(f, &sf, &cf);
    vsincos(t, &st, &ct);
    vsincos(p, &sp, &cp);
    o[0] = cf * st * cp + sf * sp;
    o[1] = cf * st * sp - sf * cp;
    o[2] = cf * ct;
}

static inline void plant_deriv(vd m, const vd *x, const vd *u, const double *d, vd *out) {
    vd b[3];
    b1(x[6], x[7], x[8], b);
    for (int i = 0; i < 3; i++) out[i] = x[3 + i];
    for (int i = 0; i < 3; i++) out[3 + i] = (b[i] * u[0] - L1[i] * x[3 + i] + d[i]) / m;
    out[5] -= G;
    for (int i = 0; i < 3; i++) out[6 + i] = x[9 + i];
    for (int i = 0; i < 3; i++) {
        double b2 = i == 2 ? CD : ARM;
        vd mom = b2 * u[1 + i] - L2[i] * x[9 + i];
        mom += J[i] * d[3 + i];
        out[9 + i] = mom / J[i];
    }
}

/* d: the disturbance at t, t + h/2, t + h of this substep (shared by the block) */
static inline void rk4_plant(vd m, double h, vd *x, const vd *u, const double *d) {
    vd k1[12], k2[12], k3[12], k4[12], xt[12];
    plant_deriv(m, x, u, d, k1);
    for (int i = 0; i < 12; i++) xt[i] = x[i] + 0.5 * h * k1[i];
    plant_deriv(m, xt, u, d + 6, k2);
    for (int i = 0; i < 12; i++) xt[i] = x[i] + 0.5 * h * k2[i];
    plant_deriv(m, xt, u, d + 6, k3);
    for (int i = 0; i < 12; i++) xt[i] = x[i] + h * k3[i];
    plant_deriv(m, xt, u, d + 12, k4);
    for (int i = 0; i < 12; i++) x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

static inline void eso_deriv(vd m, const vd *xh, const vd *y, const vd *u, vd *out) {
    vd b[3];
    b1(xh[9], xh[10], xh[11], b);
    for (int i = 0; i < 3; i++) {
        vd e = y[i] - xh[i];
        out[i] = xh[3 + i] + 3.0 * W1 * e;
        vd acc = xh[6 + i] - L1[i] * xh[3 + i] / m + b[i] * u[0] / m;
        if (i == 2) acc -= G;
        out[3 + i] = acc + 3.0 * W1 * W1 * e;
        out[6 + i] = W1 * W1 * W1 * e;
    }
    for (int i = 0; i < 3; i++) {
        vd e = y[3 + i] - xh[9 + i];
        if (i == 2) e = wrap(e);
        double b5 = (i == 2 ? CD : ARM) / J[i];
        out[9 + i] = xh[12 + i] + 3.0 * W2 * e;
        out[12 + i] = (xh[15 + i] - L2[i] * xh[12 + i] / J[i] + b5 * u[1 + i] + 3.0 * W2 * W2 * e);
        out[15 + i] = W2 * W2 * W2 * e;
    }
}

static inline void eso_rk4(vd m, vd *xh, const vd *y, const vd *u, double dt) {
    vd k1[18], k2[18], k3[18], k4[18], xt[18];
    eso_deriv(m, xh, y, u, k1);
    for (int i = 0; i < 18; i++) xt[i] = xh[i] + 0.5 * dt * k1[i];
    eso_deriv(m, xt, y, u, k2);
    for (int i = 0; i < 18; i++) xt[i] = xh[i] + 0.5 * dt * k2[i];
    eso_deriv(m, xt, y, u, k3);
    for (int i = 0; i < 18; i++) xt[i] = xh[i] + dt * k3[i];
    eso_deriv(m, xt, y, u, k4);
    for (int i = 0; i < 18; i++) xh[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

/* RAS-BSC, matched preset; c: x2f[3], x5f[3], z1[3], z2[3]; pd, vdes: the reference (shared) */
static inline void control(vd m, const vd *y, const vd *xh, const double *pd, const double *vdes,
                           int started, const vd *c, vd *ucmd, vd *x2fdot, vd *x5fdot, vd *dir) {
    vd x2bar[3], r[3], w[3], zero = splat(0.0), one = splat(1.0);
    for (int i = 0; i < 3; i++) {
        x2bar[i] = -K1[i] * (y[i] - pd[i]) + vdes[i];
        vd x2f = started ? c[i] : zero;
        x2fdot[i] = (x2bar[i] - x2f) / TAU2;
    }
    for (int i = 0; i < 3; i++) {
        vd v = xh[3 + i], z1 = c[6 + i];
        r[i] = L1[i] * v / m - K2[i] * (v - x2bar[i] - z1) - xh[6 + i] + x2fdot[i] - K3[i] * z1;
    }
    w[0] = r[0]; w[1] = r[1]; w[2] = r[2] + G;
    vd a = UMAX[0] / m, nc = vsqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
    vd s = sel((nc <= a) | (nc < 1e-12), one, 0.5 * (nc + a) / nc);
    w[0] *= s; w[1] *= s; w[2] *= s;
    vd nw = vsqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
    vd u1 = m * nw;
    const double sp = 0.0, cp = 1.0; /* psi_d = 0 */
    vl big = nw > 1e-12;
    vd nws = sel(big, nw, one);
    vd arg = (w[0] * sp - w[1] * cp) / nws;
    vd phid = sel(big, vasin(vmin(one, vmax(-one, arg))), zero);
    dir[0] = sel(big, w[0] / nws, zero);
    dir[1] = sel(big, w[1] / nws, zero);
    dir[2] = sel(big, w[2] / nws, one);
    vd thetad = vatan2(w[0] * cp + w[1] * sp, w[2]);
    vd x4bar[3] = {phid, thetad, zero};
    ucmd[0] = u1;
    for (int i = 0; i < 3; i++) {
        vd e4 = xh[9 + i] - x4bar[i];
        if (i == 2) e4 = wrap(e4);
        vd x5bar = -K4[i] * e4 + 0.0;
        vd x5f = started ? c[3 + i] : zero;
        x5fdot[i] = (x5bar - x5f) / TAU5;
        double Ji = J[i], b5 = (i == 2 ? CD : ARM) / Ji;
        vd wr = xh[12 + i], z2 = c[9 + i];
        vd q = (L2[i] * wr / Ji - K5[i] * (wr - x5bar - z2) - xh[15 + i] + x5fdot[i] - K6[i] * z2);
        ucmd[1 + i] = sel(vabs(q) <= b5 * UMAX[1 + i], q / b5,
                          (q + b5 * vcopysign(splat(UMAX[1 + i]), q)) / (b5 + b5));
    }
}

/* one block of W lanes flown for nsteps periods; lane l's final state at xout[12 l + s] */
static void fly_block(const double *mass, int nsteps, double *xout) {
    const double dt = 0.0025;
    const int nsub = 4;
    const double h = dt / nsub;
    vd m, x[12], xh[18], c[12];
    double ph[12], rot[12], d[4][18];
    const double x0[12] = {-5, 3, 0, 0, 0, 0, 0, 0, 6.0 * M_PI / 180.0, 0, 0, 0};
    for (int l = 0; l < W; l++) m[l] = mass[l];
    for (int s = 0; s < 12; s++) { x[s] = splat(x0[s]); c[s] = splat(0.0); }
    for (int s = 0; s < 18; s++) xh[s] = splat(0.0);
    memset(ph, 0, sizeof ph);
    for (int i = 0; i < 6; i++) { rot[i] = sin(DFREQ[i] * 0.5 * h); rot[6 + i] = cos(DFREQ[i] * 0.5 * h); }
    for (int k = 0; k <= nsteps; k++) {
        double t = k * dt;
        int started = k > 0;
        /* shared by the block: the reference, the disturbance at the substeps' stage times */
        double pd[3] = {20.0 * sin(0.1 * t), 10.0 * sin(0.05 * t), 0.1 * t};
        double vdes[3] = {20.0 * 0.1 * cos(0.1 * t), 10.0 * 0.05 * cos(0.05 * t), 0.1};
        if (t + dt >= ONSET)
            for (int i = 0; i < 6; i++) { double a = DFREQ[i] * t + DPHASE[i]; ph[i] = sin(a); ph[6 + i] = cos(a); }
        for (int j = 0; j < nsub; j++)
            for (int stage = 0; stage < 3; stage++) {
                double ts = t + j * h + 0.5 * h * stage;
                for (int i = 0; i < 6; i++) d[j][6 * stage + i] = ts < ONSET ? 0.0 : DAMP[i] * ph[i];
                if (stage < 2)
                    for (int i = 0; i < 6; i++) {
                        double s = ph[i], cc = ph[6 + i];
                        ph[i] = s * rot[6 + i] + cc * rot[i];
                        ph[6 + i] = cc * rot[6 + i] - s * rot[i];
                    }
            }
        vd y[6], ucmd[4], uapp[4], x2fdot[3], x5fdot[3], dir[3];
        for (int i = 0; i < 3; i++) { y[i] = x[i]; y[3 + i] = x[6 + i]; }
        control(m, y, xh, pd, vdes, started, c, ucmd, x2fdot, x5fdot, dir);
        for (int i = 0; i < 4; i++) uapp[i] = vmin(splat(UMAX[i]), vmax(splat(-UMAX[i]), ucmd[i]));
        vd sc = (uapp[0] - ucmd[0]) / m;
        for (int i = 0; i < 3; i++) {
            vd df = sc * dir[i], du2 = uapp[1 + i] - ucmd[1 + i];
            double b5 = (i == 2 ? CD : ARM) / J[i];
            c[6 + i] += dt * (-K3[i] * c[6 + i] + df);
            c[9 + i] += dt * (-K6[i] * c[9 + i] + b5 * du2);
            vd x2f = started ? c[i] : splat(0.0), x5f = started ? c[3 + i] : splat(0.0);
            c[i] = x2f + dt * x2fdot[i];
            c[3 + i] = x5f + dt * x5fdot[i];
        }
        if (k == nsteps) break;
        eso_rk4(m, xh, y, uapp, dt);
        for (int j = 0; j < nsub; j++) rk4_plant(m, h, x, uapp, d[j]);
    }
    for (int l = 0; l < W; l++)
        for (int s = 0; s < 12; s++) xout[12 * l + s] = x[s][l];
}

static int cmp(const void *a, const void *b) {
    double d = *(const double *)a - *(const double *)b;
    return (d > 0) - (d < 0);
}

int main(int argc, char **argv) {
    int runs = argc > 1 ? atoi(argv[1]) : 64;
    int nsteps = argc > 2 ? atoi(argv[2]) : 2000;
    int reps = argc > 3 ? atoi(argv[3]) : 3;
    if (runs < W) runs = W;
    if (reps < 1) reps = 1;
    if (reps > 64) reps = 64;
    int blocks = (runs + W - 1) / W;
    double *mass = malloc(sizeof(double) * blocks * W);
    double *xout = malloc(sizeof(double) * blocks * W * 12);
    for (int r = 0; r < blocks * W; r++) mass[r] = M * (1.0 + 0.2 * ((r * 7919 + 20) % 41 - 20) / 20.0);
    double times[64];
    for (int rep = -1; rep < reps; rep++) { /* rep -1: warm-up */
        double a = omp_get_wtime();
#pragma omp parallel for schedule(static)
        for (int b = 0; b < blocks; b++) fly_block(mass + b * W, nsteps, xout + b * W * 12);
        if (rep >= 0) times[rep] = omp_get_wtime() - a;
    }
    qsort(times, reps, sizeof(double), cmp);
    printf("median_s %.6f\nmin_s %.6f\nlanes %d\nstate", times[reps / 2], times[0], W);
    for (int s = 0; s < 12; s++) printf(" %.17g", xout[s]);
    printf("\n");
    free(mass);
    free(xout);
    return 0;
}
