/*
 * The paper's numbers shared by the two C reference loops (rasbsc_loop.c, rasbsc_lanes.c):
 * Table 1 (plant), Table 2 (RAS-BSC gains and ESO bandwidths), the disturbance (60).
 */
#ifndef RASBSC_PARAMS_H
#define RASBSC_PARAMS_H

/* Table 1 */
static const double M = 2.0, G = 9.81, J[3] = {0.0121, 0.0119, 0.0223}, ARM = 0.225, CD = 0.05;
static const double L1[3] = {0.01, 0.01, 0.01}, L2[3] = {0.012, 0.012, 0.012};
static const double UMAX[4] = {30.0, 1.8, 1.8, 3.0};
/* Table 2 */
static const double K1[3] = {0.8, 0.8, 0.27}, K2[3] = {0.38, 0.38, 0.38};
static const double K3[3] = {1.05, 1.05, 1.75}, K4[3] = {2.0, 2.0, 0.8};
static const double K5[3] = {1.0, 1.0, 0.8}, K6[3] = {4.0, 4.0, 5.0};
static const double TAU2 = 0.01, TAU5 = 0.01, W1 = 5.0, W2 = 35.0;
/* Eq. (60) */
static const double ONSET = 50.0;
static const double DAMP[6] = {0.1, 0.1, 0.1, 0.15, 0.15, 0.15};
static const double DFREQ[6] = {0.1, 0.1, 0.1, 0.3, 0.3, 0.3};
static const double DPHASE[6] = {0.0, 0.3, -0.1, 0.2, -0.25, 0.0};

#endif
