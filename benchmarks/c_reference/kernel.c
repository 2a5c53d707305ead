/*
 * kernel.c: a C reference of the batch path's kernel (studies/tile_kernel.py, the loop `fly`
 * that studies/batch.py runs tile by tile), kept as a benchmark of what the machine can do
 * (issue 12). It is not used by the project's code.
 *
 * The case covered: the QV law (autopilot/laws/qv.py `step`, with autopilot/laws/loop.py's
 * outer_loop, hand_point_input, clip and finish), the QV diagnostics
 * (autopilot/laws/diagnostics.py), the plant's derivative (sitl/dynamics.py) under the
 * Bogacki-Shampine step (sitl/integrators.py `bs3_step`), a constant current (no Gauss-Markov
 * part), wire/trig.py's cos_sin for every cos and sin, and the 15 on-the-fly metrics of
 * studies.tile_kernel.METRIC_NAMES, in that order.
 *
 * Nothing numeric is typed here. Every constant of a scenario comes in a flat row of doubles
 * made by benchmarks/c_reference/run.py from the named tuples Python builds
 * (TrackingController.consts, studies.batch._plant(...), TrackingController.diag_consts), in
 * the order of `kernel_layout` below, which run.py checks against those tuples' fields; the
 * settle bands come as arguments (studies.tile_kernel.SETTLE_BAND, WIDE_BAND); the
 * trigonometry's constants (TRIG_P1 ... TRIG_S17) come from a header run.py generates from
 * wire.trig's floats (`-include`, each an exact hexadecimal literal). The only literals are
 * those of the Python source itself (0.5, 0.75, 2/9, 0.25, 1.0, ...).
 *
 * Two entry points, same arguments:
 *   fly_scalar  scenarios one after another, plain scalar code;
 *   fly_tiled   tiles of TILE scenarios, the state stored field by scenario (structure of
 *               arrays, scenario index innermost), one `omp simd` loop over them a step,
 *               branch-free (the clips, the anti-windup, the quadrant of cos_sin, the settle
 *               bands and the NaN-keeping maxima are selects), so gcc runs 4 or 8 scenarios a
 *               vector instruction.
 * Both write each expression in the Python source's order of operations (left to right, as
 * Python groups them), + - * / and sqrt only, all IEEE double: built with -ffp-contract=off
 * and without -ffast-math, both equal the batch path (and the processes) bit for bit. In
 * particular the rounding trick of cos_sin, (v + 1.5 * 2^52) - 1.5 * 2^52, is kept as written:
 * folding it to v would need -fassociative-math, which only -ffast-math-like flags turn on.
 *
 * Build (run.py does it): gcc -O3 -march=native -fno-math-errno -fopenmp-simd
 *   -ffp-contract=off -mprefer-vector-width=512 -DTILE=32 -include trig-....h -shared -fPIC
 *   kernel.c -lm
 * 512: the widest vectors the CPU has (numba's LLVM takes AVX-512's on a CPU that has it; gcc
 * would stop at 256 bits unless asked); on a CPU without AVX-512 it is AVX2's 256 bits.
 * -fno-math-errno lets sqrt be the sqrtsd / vsqrtpd instruction (no errno branch for a
 * negative argument; here the argument is never negative): it changes no value.
 *
 * Frames and units are those of sitl.dynamics: state x = [x_m, y_m, psi_rad, u_r, v_r, r],
 * NED position of the body origin O, yaw, water-relative body velocities (FRD) at O.
 */

#include <math.h>
#include <stdlib.h>
#include <string.h>

#ifndef TRIG_P1
#error "build with -include of the header run.py generates from wire/trig.py (trig_header())"
#endif

#define ALWAYS static inline __attribute__((always_inline))
#ifndef TILE
#define TILE 32 /* scenarios per tile, as studies.batch.TILE (-DTILE=n; a multiple of 8) */
#endif

/* ------------------------------------------------------------------ the parameter row */

/* One scenario's row: the law's constants (QVConsts, then its LoopConsts), the plant's
 * (PlantConsts), the diagnostics' (DiagConsts), the current and the start state. */
enum {
    /* QVConsts, autopilot/laws/qv.py */
    Q_L_M, Q_L, Q_Y23, Q_N1, Q_N2, Q_N3, Q_M11, Q_M22, Q_M23,
    Q_D11, Q_D22, Q_D23, Q_D32, Q_D33,
    /* LoopConsts, autopilot/laws/loop.py (anti_windup as 1.0 / 0.0) */
    L_KV_X, L_KV_Y, L_KP_X, L_KP_Y, L_KI_X, L_KI_Y, L_LIM_U, L_LIM_R, L_AW,
    /* PlantConsts, sitl/dynamics.py: m11 m22 m23, M^-1, D, B entry by entry */
    P_M11, P_M22, P_M23,
    P_I11, P_I12, P_I13, P_I21, P_I22, P_I23, P_I31, P_I32, P_I33,
    P_D11, P_D12, P_D13, P_D21, P_D22, P_D23, P_D31, P_D32, P_D33,
    P_B11, P_B12, P_B21, P_B22, P_B31, P_B32,
    /* DiagConsts, autopilot/laws/diagnostics.py */
    G_Y23, G_N1, G_N2, G_N3,
    /* the constant current [V_x, V_y] NED m/s, and x0 */
    C_VX, C_VY,
    X0_X, X0_Y, X0_PSI, X0_U, X0_V, X0_R,
    NPAR
};

static const char LAYOUT[] =
    "law.l_m,law.L,law.Y23,law.N1,law.N2,law.N3,law.m11,law.m22,law.m23,"
    "law.d11,law.d22,law.d23,law.d32,law.d33,"
    "law.loop.kv_x,law.loop.kv_y,law.loop.kp_x,law.loop.kp_y,law.loop.ki_x,law.loop.ki_y,"
    "law.loop.lim_u,law.loop.lim_r,law.loop.anti_windup,"
    "plant.m11,plant.m22,plant.m23,"
    "plant.i11,plant.i12,plant.i13,plant.i21,plant.i22,plant.i23,plant.i31,plant.i32,plant.i33,"
    "plant.d11,plant.d12,plant.d13,plant.d21,plant.d22,plant.d23,plant.d31,plant.d32,plant.d33,"
    "plant.b11,plant.b12,plant.b21,plant.b22,plant.b31,plant.b32,"
    "diag.Y23,diag.N1,diag.N2,diag.N3,"
    "current.vx,current.vy,"
    "x0.x_m,x0.y_m,x0.psi_rad,x0.u,x0.v,x0.r";

/* the metrics, studies.tile_kernel.METRIC_NAMES */
enum {
    M_LAST_BAND, M_LAST_WIDE, M_ERR, M_MAX_U, M_MAX_R, M_NSAT, M_SK1, M_SK2, M_SK3, M_SK,
    M_SK1N, M_SK2N, M_MAX_DZ2, M_VH_X, M_VH_Y, NMETRIC
};

static const char METRICS[] =
    "last_out_band,last_out_wide,final_error_m,max_abs_tau_u_N,max_abs_tau_r_Nm,"
    "saturated_steps,sum_K1,sum_K2,sum_K3,sum_K,sum_K1_ned,sum_K2_ned,"
    "max_abs_delta_zeta2_m_s,current_estimate_x_m_s,current_estimate_y_m_s";

/* the trigonometry's constants as compiled in, for run.py to check against wire.trig */
static const double TRIG[] = {TRIG_P1, TRIG_P2, TRIG_P3, TRIG_TWO_OVER_PI, TRIG_ROUND,
                              TRIG_C2, TRIG_C4, TRIG_C6, TRIG_C8, TRIG_C10, TRIG_C12,
                              TRIG_C14, TRIG_C16, TRIG_C18, TRIG_S3, TRIG_S5, TRIG_S7,
                              TRIG_S9, TRIG_S11, TRIG_S13, TRIG_S15, TRIG_S17};

const char *kernel_layout(void) { return LAYOUT; }
const char *kernel_metric_names(void) { return METRICS; }
int kernel_npar(void) { return NPAR; }
int kernel_nmetric(void) { return NMETRIC; }
int kernel_tile(void) { return TILE; }
const double *kernel_trig(void) { return TRIG; }
int kernel_ntrig(void) { return (int)(sizeof TRIG / sizeof TRIG[0]); }

/* A scenario's parameter j: k[j * ks]. The scalar path reads its row (ks = 1); the tiled path
 * reads lane i of a tile's transposed rows (k = &p[0][i], ks = TILE). */
#define K(j) k[(j) * ks]

/* ------------------------------------------------------------------ wire/trig.py cos_sin */

/* (cos x, sin x): n = round(x 2/pi) by the 1.5 * 2^52 trick, r = x - n pi/2 with pi/2 in three
 * parts (Cody-Waite), the Taylor series of cos r and sin r in Horner form, and the quadrant
 * from f = n/4 - round(n/4) by selects: the operations of wire.trig.cos_sin, in its order. */
ALWAYS void cos_sin(double x, double *cos_out, double *sin_out) {
    const double n = (x * TRIG_TWO_OVER_PI + TRIG_ROUND) - TRIG_ROUND;
    const double r = ((x - n * TRIG_P1) - n * TRIG_P2) - n * TRIG_P3;
    const double z = r * r;
    double c = TRIG_C16 - z * TRIG_C18;
    c = TRIG_C14 - z * c;
    c = TRIG_C12 - z * c;
    c = TRIG_C10 - z * c;
    c = TRIG_C8 - z * c;
    c = TRIG_C6 - z * c;
    c = TRIG_C4 - z * c;
    c = 1.0 - z * TRIG_C2 + z * z * c;
    double s = TRIG_S15 - z * TRIG_S17;
    s = TRIG_S13 - z * s;
    s = TRIG_S11 - z * s;
    s = TRIG_S9 - z * s;
    s = TRIG_S7 - z * s;
    s = TRIG_S5 - z * s;
    s = TRIG_S3 - z * s;
    s = r - r * z * s;
    const double quarter = n * 0.25;
    const double f = quarter - ((quarter + TRIG_ROUND) - TRIG_ROUND);
    const int half = fabs(f) == 0.5;
    const int odd = fabs(f) == 0.25;
    const int negate_cos = (f == 0.25) | half;
    const int negate_sin = (f == -0.25) | half;
    const double cos_x = odd ? s : c;
    const double sin_x = odd ? c : s;
    *cos_out = negate_cos ? -cos_x : cos_x;
    *sin_out = negate_sin ? -sin_x : sin_x;
}

/* ------------------------------------------------------------------ the law, seed eqs. 24-43 */

typedef struct {
    double f_u, f_r;    /* [T_u N, T_r N m] as sent, clipped: held over the plant step */
    int saturated;
    double ex, ey;      /* errors[0:2]: the hand point's position error (errors[2:4] feed no
                           metric and no state: left out) */
    double vh_x, vh_y;  /* current_estimate, V_hat = k_I E / k_v (seed eq. 17, corrected) */
    double E0, E1;      /* E_next */
} law_out;

/* loop.clip: the value within +-limit, and whether it was clipped; a NaN passes through and
 * counts as clipped. Written as selects (no branch); the same values as the Python's ifs. */
ALWAYS double clip(double value, double limit, int *clipped) {
    *clipped = (value > limit) | (value < -limit) | (value != value);
    return value > limit ? limit : (value < -limit ? -limit : value);
}

/* qv.step given c = cos(psi), s = sin(psi). */
ALWAYS law_out qv_step_cs(double c, double s, double x_m, double y_m, double u, double v,
                          double r, const double *ref, double E0, double E1, const double *k,
                          long ks, double dt) {
    /* zeta = Y^-1 nu_r: zeta1 = u_r, zeta2 = v_r - Y23 r, zeta3 = r */
    const double Y23 = K(Q_Y23), L = K(Q_L);
    const double z1 = u, z2 = v - Y23 * r, z3 = r;
    const double v_r = z2 + Y23 * z3;
    const double c13s = -(K(Q_M22) * v_r + K(Q_M23) * z3);
    const double c23s = K(Q_M11) * z1;
    /* eqs. (27)-(29), F3 with c13* zeta1 */
    const double F1 = -(c13s * z3 + K(Q_D11) * z1) / K(Q_N1);
    const double F2 = -(c23s * z3 + K(Q_D22) * v_r + K(Q_D23) * z3) / K(Q_N2);
    const double F3 = (c13s * z1 + (c23s - (K(Q_D32) + Y23 * K(Q_D22))) * v_r
                       - (Y23 * (c23s + K(Q_D23)) + K(Q_D33)) * z3) / K(Q_N3);
    /* eqs. (34)-(35) corrected: the hand point l ahead of O, its water-relative velocity */
    const double lateral = z2 + L * z3;
    const double l_m = K(Q_L_M);
    const double xi0 = x_m + l_m * c, xi1 = y_m + l_m * s;
    const double xi2 = c * z1 - s * lateral, xi3 = s * z1 + c * lateral;
    /* loop.outer_loop, eq. (42):
     * mu = -k_v (xi_vel - v_d) - k_p (xi_pos - p_d) - k_I E + a_d per NED axis */
    const double mu0 = -K(L_KV_X) * (xi2 - ref[2]) - K(L_KP_X) * (xi0 - ref[0])
                       - K(L_KI_X) * E0 + ref[4];
    const double mu1 = -K(L_KV_Y) * (xi3 - ref[3]) - K(L_KP_Y) * (xi1 - ref[1])
                       - K(L_KI_Y) * E1 + ref[5];
    /* eqs. (40)-(41): the hand point's drift a in body axes ... */
    const double a0 = F1 - z2 * z3 - L * z3 * z3;
    const double a1 = F2 + z1 * z3 + L * F3;
    /* ... loop.hand_point_input: [tau1, tau2] = G^-1 (mu - R(psi) a),
     * G^-1 = [[c, s], [-s/L, c/L]] */
    const double b1 = mu0 - (c * a0 - s * a1);
    const double b2 = mu1 - (s * a0 + c * a1);
    const double tau1 = c * b1 + s * b2;
    const double tau2 = (c * b2 - s * b1) / L;
    /* loop.finish: T_u = N1 tau_u*, T_r = N3 tau_r*; the clip, V_hat, the errors, and
     * conditional integration (E held while clipped, if anti-windup is on) */
    law_out o;
    int cu, cr;
    o.f_u = clip(K(Q_N1) * tau1, K(L_LIM_U), &cu);
    o.f_r = clip(K(Q_N3) * tau2, K(L_LIM_R), &cr);
    o.saturated = cu | cr;
    o.vh_x = K(L_KI_X) * E0 / K(L_KV_X);
    o.vh_y = K(L_KI_Y) * E1 / K(L_KV_Y);
    o.ex = xi0 - ref[0];
    o.ey = xi1 - ref[1];
    const int hold = o.saturated & (K(L_AW) != 0.0);
    o.E0 = hold ? E0 : E0 + dt * o.ex;
    o.E1 = hold ? E1 : E1 + dt * o.ey;
    return o;
}

/* ------------------------------------------------------------------ diagnostics, eqs. 44-47 */

typedef struct {
    double K1, K2, K3, K, dz2, K1n, K2n;
} diag_out;

/* diagnostics.diagnostics given c, s: K_i = N_i zeta_i^2 / 2, Delta zeta2 = zeta2 - v_r, and
 * the seed's NED reading N_i/2 (R(psi) nu_r)_i^2. Its constants are the DiagConsts (G_*). */
ALWAYS diag_out diagnostics_cs(double c, double s, double u, double v, double r,
                               const double *k, long ks) {
    diag_out d;
    const double z2 = v - K(G_Y23) * r;
    d.K1 = 0.5 * K(G_N1) * u * u;
    d.K2 = 0.5 * K(G_N2) * z2 * z2;
    d.K3 = 0.5 * K(G_N3) * r * r;
    const double north = c * u - s * v;
    const double east = s * u + c * v;
    d.K = d.K1 + d.K2 + d.K3;
    d.dz2 = z2 - v;
    d.K1n = 0.5 * K(G_N1) * north * north;
    d.K2n = 0.5 * K(G_N2) * east * east;
    return d;
}

/* ------------------------------------------------------------------ the plant, seed eqs. 1-3 */

typedef struct {
    double d[6];
} state6;

/* dynamics.derivative given c = cos(psi), s = sin(psi):
 *   eta' = R(psi) nu_r + [V_x, V_y, 0],  nu_r' = M^-1 (B f - C(nu_r) nu_r - D nu_r),
 *   C(nu_r) skew-symmetric with c13 = -m22 v - m23 r, c23 = m11 u. */
ALWAYS state6 derivative_cs(double c, double s, double u, double v, double r, double f_u,
                            double f_r, double vx, double vy, const double *k, long ks) {
    const double c13 = -K(P_M22) * v - K(P_M23) * r;
    const double c23 = K(P_M11) * u;
    const double rhs1 = (K(P_B11) * f_u + K(P_B12) * f_r) - c13 * r
                        - (K(P_D11) * u + K(P_D12) * v + K(P_D13) * r);
    const double rhs2 = (K(P_B21) * f_u + K(P_B22) * f_r) - c23 * r
                        - (K(P_D21) * u + K(P_D22) * v + K(P_D23) * r);
    const double rhs3 = (K(P_B31) * f_u + K(P_B32) * f_r) - (-c13 * u - c23 * v)
                        - (K(P_D31) * u + K(P_D32) * v + K(P_D33) * r);
    state6 o;
    o.d[0] = c * u - s * v + vx;
    o.d[1] = s * u + c * v + vy;
    o.d[2] = r;
    o.d[3] = K(P_I11) * rhs1 + K(P_I12) * rhs2 + K(P_I13) * rhs3;
    o.d[4] = K(P_I21) * rhs1 + K(P_I22) * rhs2 + K(P_I23) * rhs3;
    o.d[5] = K(P_I31) * rhs1 + K(P_I32) * rhs2 + K(P_I33) * rhs3;
    return o;
}

/* Bogacki-Shampine (ODE3) weights of integrators.bs3_step: 2/9, 1/3, 4/9 (folded exactly as
 * Python folds them: each a correctly rounded quotient). */
#define BS3_W1 (2.0 / 9.0)
#define BS3_W2 (1.0 / 3.0)
#define BS3_W3 (4.0 / 9.0)

/* ================================================================== fly_scalar */

/* The functions as Python has them, each taking its own cos_sin of the psi it is given (the
 * compiler computes it once per distinct psi). */

static inline state6 derivative(const double x[6], double f_u, double f_r, double vx,
                                double vy, const double *k) {
    const long ks = 1;
    double c, s;
    cos_sin(x[2], &c, &s);
    return derivative_cs(c, s, x[3], x[4], x[5], f_u, f_r, vx, vy, k, ks);
}

/* integrators._ahead: x + h k */
static inline void ahead(const double x[6], double h, const state6 *kk, double out[6]) {
    for (int j = 0; j < 6; j++) out[j] = x[j] + h * kk->d[j];
}

/* integrators.bs3_step, in place: k1 = f(x), k2 = f(x + dt/2 k1), k3 = f(x + 3dt/4 k2),
 * x + dt (2/9 k1 + 1/3 k2 + 4/9 k3); the input held over the step. */
static inline void bs3_step(double x[6], double dt, double f_u, double f_r, double vx,
                            double vy, const double *k) {
    double y[6];
    const state6 k1 = derivative(x, f_u, f_r, vx, vy, k);
    double h = 0.5 * dt;
    ahead(x, h, &k1, y);
    const state6 k2 = derivative(y, f_u, f_r, vx, vy, k);
    h = 0.75 * dt;
    ahead(x, h, &k2, y);
    const state6 k3 = derivative(y, f_u, f_r, vx, vy, k);
    for (int j = 0; j < 6; j++)
        x[j] = x[j] + dt * (BS3_W1 * k1.d[j] + BS3_W2 * k2.d[j] + BS3_W3 * k3.d[j]);
}

/* studies.tile_kernel._nan_max: max(|value|) as numpy's max takes it (a NaN, once seen,
 * stays). */
ALWAYS double nan_max(double acc, double value) {
    const double a = fabs(value);
    return ((acc != acc) | (a != a)) ? NAN : (a > acc ? a : acc);
}

/* studies.tile_kernel's loop for one scenario, constant current. */
static void fly_one(long steps, double dt, const double *ref, double band, double wide,
                    const double *k, double *metrics, double *x_final) {
    const long ks = 1;
    double x[6] = {K(X0_X), K(X0_Y), K(X0_PSI), K(X0_U), K(X0_V), K(X0_R)};
    const double vx = K(C_VX) + 0.0, vy = K(C_VY) + 0.0; /* V + w with w = 0 */
    double E0 = 0.0, E1 = 0.0;
    double last_band = -1.0, last_wide = -1.0, err = 0.0, max_u = 0.0, max_r = 0.0;
    double n_sat = 0.0, sK1 = 0.0, sK2 = 0.0, sK3 = 0.0, sK = 0.0, sK1n = 0.0, sK2n = 0.0;
    double max_dz2 = 0.0, vh_x = 0.0, vh_y = 0.0;
    for (long i = 0; i < steps; i++) {
        const double *r = ref + 6 * i;
        double c, s;
        cos_sin(x[2], &c, &s);
        const law_out o = qv_step_cs(c, s, x[0], x[1], x[3], x[4], x[5], r, E0, E1, k, ks, dt);
        const diag_out d = diagnostics_cs(c, s, x[3], x[4], x[5], k, ks);
        err = sqrt(o.ex * o.ex + o.ey * o.ey);
        if (!(err <= band)) last_band = (double)i;
        if (!(err <= wide)) last_wide = (double)i;
        max_u = nan_max(max_u, o.f_u);
        max_r = nan_max(max_r, o.f_r);
        if (o.saturated) n_sat += 1.0;
        sK1 += d.K1;
        sK2 += d.K2;
        sK3 += d.K3;
        sK += d.K;
        sK1n += d.K1n;
        sK2n += d.K2n;
        max_dz2 = nan_max(max_dz2, d.dz2);
        vh_x = o.vh_x;
        vh_y = o.vh_y;
        bs3_step(x, dt, o.f_u, o.f_r, vx, vy, k);
        E0 = o.E0;
        E1 = o.E1;
    }
    const double values[NMETRIC] = {last_band, last_wide, err, max_u, max_r, n_sat, sK1, sK2,
                                    sK3, sK, sK1n, sK2n, max_dz2, vh_x, vh_y};
    memcpy(metrics, values, sizeof values);
    memcpy(x_final, x, sizeof x);
}

/* n scenarios sharing one reference table ref[steps][6] = [p_x, p_y, v_x, v_y, a_x, a_y];
 * par[n][NPAR]; out: metrics[n][NMETRIC], x_final[n][6]. Returns 0. */
int fly_scalar(long n, long steps, double dt, const double *ref, double band, double wide,
               const double *par, double *metrics, double *x_final) {
    for (long i = 0; i < n; i++)
        fly_one(steps, dt, ref, band, wide, par + i * NPAR, metrics + i * NMETRIC,
                x_final + i * 6);
    return 0;
}

/* ================================================================== fly_tiled */

/* One tile: every field an array over its TILE scenarios (scenario index innermost). */
typedef struct {
    double p[NPAR][TILE];    /* the parameter rows, transposed */
    double x[6][TILE];       /* the state */
    double E[2][TILE];       /* the integral state */
    double m[NMETRIC][TILE]; /* the metrics' accumulators */
} tile_t;

/* One control step and one BS3 plant step of every scenario of the tile: one loop over the
 * lanes, as studies.tile_kernel's, the whole step in its body (the stages' derivatives and
 * states stay in registers; a loop per stage through the tile's memory was about 10% slower on
 * Zen 4). TILE 32 keeps the tile (85 rows of TILE doubles, 21.8 kB) within a 32 kB L1 cache;
 * at 64 (43.5 kB) it is not, and slower. */
static inline void tile_step(tile_t *t, long step, double dt, const double *r, double band,
                             double wide) {
    const long ks = TILE;
    const double kd = (double)step;
    const double h2 = 0.5 * dt, h3 = 0.75 * dt;
#pragma omp simd
    for (int i = 0; i < TILE; i++) {
        const double *k = &t->p[0][i];
        double c, s;
        cos_sin(t->x[2][i], &c, &s);
        const double u = t->x[3][i], v = t->x[4][i], rr = t->x[5][i];
        const law_out o = qv_step_cs(c, s, t->x[0][i], t->x[1][i], u, v, rr, r, t->E[0][i],
                                     t->E[1][i], k, ks, dt);
        const diag_out d = diagnostics_cs(c, s, u, v, rr, k, ks);
        const double err = sqrt(o.ex * o.ex + o.ey * o.ey);
        t->m[M_LAST_BAND][i] = (err <= band) ? t->m[M_LAST_BAND][i] : kd;
        t->m[M_LAST_WIDE][i] = (err <= wide) ? t->m[M_LAST_WIDE][i] : kd;
        t->m[M_ERR][i] = err;
        t->m[M_MAX_U][i] = nan_max(t->m[M_MAX_U][i], o.f_u);
        t->m[M_MAX_R][i] = nan_max(t->m[M_MAX_R][i], o.f_r);
        t->m[M_NSAT][i] += o.saturated ? 1.0 : 0.0;
        t->m[M_SK1][i] += d.K1;
        t->m[M_SK2][i] += d.K2;
        t->m[M_SK3][i] += d.K3;
        t->m[M_SK][i] += d.K;
        t->m[M_SK1N][i] += d.K1n;
        t->m[M_SK2N][i] += d.K2n;
        t->m[M_MAX_DZ2][i] = nan_max(t->m[M_MAX_DZ2][i], d.dz2);
        t->m[M_VH_X][i] = o.vh_x;
        t->m[M_VH_Y][i] = o.vh_y;
        t->E[0][i] = o.E0;
        t->E[1][i] = o.E1;
        const double vx = K(C_VX) + 0.0, vy = K(C_VY) + 0.0;
        const state6 k1 = derivative_cs(c, s, u, v, rr, o.f_u, o.f_r, vx, vy, k, ks);
        double y[6];
        for (int j = 0; j < 6; j++) y[j] = t->x[j][i] + h2 * k1.d[j];
        cos_sin(y[2], &c, &s);
        const state6 k2 = derivative_cs(c, s, y[3], y[4], y[5], o.f_u, o.f_r, vx, vy, k, ks);
        for (int j = 0; j < 6; j++) y[j] = t->x[j][i] + h3 * k2.d[j];
        cos_sin(y[2], &c, &s);
        const state6 k3 = derivative_cs(c, s, y[3], y[4], y[5], o.f_u, o.f_r, vx, vy, k, ks);
        for (int j = 0; j < 6; j++)
            t->x[j][i] = t->x[j][i] + dt * (BS3_W1 * k1.d[j] + BS3_W2 * k2.d[j]
                                            + BS3_W3 * k3.d[j]);
    }
}

/* As fly_scalar; a last partial tile is padded with copies of its first scenario. Returns 0,
 * or -1 if the tile cannot be allocated. */
int fly_tiled(long n, long steps, double dt, const double *ref, double band, double wide,
              const double *par, double *metrics, double *x_final) {
    tile_t *t = aligned_alloc(64, (sizeof(tile_t) + 63) / 64 * 64);
    if (t == NULL) return -1;
    for (long base = 0; base < n; base += TILE) {
        const long lanes = n - base < TILE ? n - base : TILE;
        for (int i = 0; i < TILE; i++) {
            const double *row = par + (base + (i < lanes ? i : 0)) * NPAR;
            for (int j = 0; j < NPAR; j++) t->p[j][i] = row[j];
            for (int j = 0; j < 6; j++) t->x[j][i] = row[X0_X + j];
            t->E[0][i] = t->E[1][i] = 0.0;
            for (int j = 0; j < NMETRIC; j++) t->m[j][i] = 0.0;
            t->m[M_LAST_BAND][i] = t->m[M_LAST_WIDE][i] = -1.0;
        }
        for (long k = 0; k < steps; k++) tile_step(t, k, dt, ref + 6 * k, band, wide);
        for (long i = 0; i < lanes; i++) {
            for (int j = 0; j < NMETRIC; j++) metrics[(base + i) * NMETRIC + j] = t->m[j][i];
            for (int j = 0; j < 6; j++) x_final[(base + i) * 6 + j] = t->x[j][i];
        }
    }
    free(t);
    return 0;
}
