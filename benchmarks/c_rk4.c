/* Hand-written RK4 of quadjax's seed model: the hardware reference of bench_core.py.
 *
 * float32, structure of arrays (one contiguous array per state component, batch last),
 * the same equations as quadjax.step with the model terms off: body-frame velocity and
 * rates, quaternion (w, x, y, z) renormalised after every step, rotor speeds clipped to
 * the motor limits. Drones are processed in blocks that stay in the L1 cache for all T
 * steps (the state never goes back to memory until the end); the inner loop over a
 * block's drones is vectorised (OpenMP simd), the blocks are spread over the threads.
 *
 * Built by bench_core.py: cc -O3 -march=native -ffast-math -fopenmp -shared -fPIC.
 */
#include <math.h>
#include <stddef.h>

#define BLOCK 256

/* The time derivative K0..K12 of the state Z0..Z12 (names pasted by the preprocessor:
 * plain scalars, so that GCC vectorises the loop over drones). */
#define DERIV(Z, K)                                                                          \
    do {                                                                                     \
        const float r00 = 1 - 2 * (Z##5 * Z##5 + Z##6 * Z##6);                              \
        const float r01 = 2 * (Z##4 * Z##5 - Z##3 * Z##6);                                  \
        const float r02 = 2 * (Z##3 * Z##5 + Z##4 * Z##6);                                  \
        const float r10 = 2 * (Z##3 * Z##6 + Z##4 * Z##5);                                  \
        const float r11 = 1 - 2 * (Z##4 * Z##4 + Z##6 * Z##6);                              \
        const float r12 = 2 * (Z##5 * Z##6 - Z##3 * Z##4);                                  \
        const float r20 = 2 * (Z##4 * Z##6 - Z##3 * Z##5);                                  \
        const float r21 = 2 * (Z##3 * Z##4 + Z##5 * Z##6);                                  \
        const float r22 = 1 - 2 * (Z##4 * Z##4 + Z##5 * Z##5);                              \
        K##0 = r00 * Z##7 + r01 * Z##8 + r02 * Z##9;                                         \
        K##1 = r10 * Z##7 + r11 * Z##8 + r12 * Z##9;                                         \
        K##2 = r20 * Z##7 + r21 * Z##8 + r22 * Z##9;                                         \
        K##3 = 0.5f * (-Z##4 * Z##10 - Z##5 * Z##11 - Z##6 * Z##12);                        \
        K##4 = 0.5f * (Z##3 * Z##10 + Z##5 * Z##12 - Z##6 * Z##11);                         \
        K##5 = 0.5f * (Z##3 * Z##11 - Z##4 * Z##12 + Z##6 * Z##10);                         \
        K##6 = 0.5f * (Z##3 * Z##12 + Z##4 * Z##11 - Z##5 * Z##10);                         \
        K##7 = -(Z##11 * Z##9 - Z##12 * Z##8) - g * r20;                                     \
        K##8 = -(Z##12 * Z##7 - Z##10 * Z##9) - g * r21;                                     \
        K##9 = -(Z##10 * Z##8 - Z##11 * Z##7) - g * r22 + thrust;                           \
        K##10 = (tx - cyz * Z##11 * Z##12 - Z##11 * h) * iIxx;                               \
        K##11 = (ty - czx * Z##12 * Z##10 + Z##10 * h) * iIyy;                               \
        K##12 = (tz - cxy * Z##10 * Z##11) * iIzz;                                           \
    } while (0)

/* Z = Y + A * K, component by component. */
#define AXPY(Z, Y, A, K)                                                                     \
    do {                                                                                     \
        Z##0 = Y##0 + (A) * K##0; Z##1 = Y##1 + (A) * K##1; Z##2 = Y##2 + (A) * K##2;         \
        Z##3 = Y##3 + (A) * K##3; Z##4 = Y##4 + (A) * K##4; Z##5 = Y##5 + (A) * K##5;         \
        Z##6 = Y##6 + (A) * K##6; Z##7 = Y##7 + (A) * K##7; Z##8 = Y##8 + (A) * K##8;         \
        Z##9 = Y##9 + (A) * K##9; Z##10 = Y##10 + (A) * K##10;                               \
        Z##11 = Y##11 + (A) * K##11; Z##12 = Y##12 + (A) * K##12;                            \
    } while (0)

#define DECLARE(P) float P##0, P##1, P##2, P##3, P##4, P##5, P##6, P##7, P##8, P##9, P##10, P##11, P##12

/* p: mass, gravity, Ixx, Iyy, Izz, k_thrust, omega_min, omega_max, then per rotor i < 4:
 * moment_x[i], moment_y[i], moment_z[i], spin_inertia[i] (16 values).
 * x: (13, n) states, overwritten by the final ones; us: (steps, 4, n) rotor speeds. */
void rk4_rollout(float *restrict x, const float *restrict us, const float *p, long n,
                 long steps, float dt) {
    const float g = p[1], ktm = p[5] / p[0], iIxx = 1.0f / p[2], iIyy = 1.0f / p[3];
    const float iIzz = 1.0f / p[4], cyz = p[4] - p[3], czx = p[2] - p[4], cxy = p[3] - p[2];
    const float wlo = p[6], whi = p[7];
    const float *mx = p + 8, *my = p + 12, *mz = p + 16, *si = p + 20;
    const long nblocks = (n + BLOCK - 1) / BLOCK;
#pragma omp parallel for schedule(static)
    for (long b = 0; b < nblocks; b++) {
        const long i0 = b * BLOCK;
        const long len = (n - i0) < BLOCK ? (n - i0) : BLOCK;
        float s[13][BLOCK];
        for (int j = 0; j < 13; j++)
            for (long i = 0; i < len; i++) s[j][i] = x[j * n + i0 + i];
        for (long t = 0; t < steps; t++) {
            const float *u0 = us + (t * 4 + 0) * n + i0, *u1 = us + (t * 4 + 1) * n + i0;
            const float *u2 = us + (t * 4 + 2) * n + i0, *u3 = us + (t * 4 + 3) * n + i0;
#pragma omp simd
            for (long i = 0; i < len; i++) {
                const float w0 = fminf(fmaxf(u0[i], wlo), whi), w1 = fminf(fmaxf(u1[i], wlo), whi);
                const float w2 = fminf(fmaxf(u2[i], wlo), whi), w3 = fminf(fmaxf(u3[i], wlo), whi);
                const float a0 = w0 * w0, a1 = w1 * w1, a2 = w2 * w2, a3 = w3 * w3;
                const float thrust = ktm * (a0 + a1 + a2 + a3);
                const float tx = mx[0] * a0 + mx[1] * a1 + mx[2] * a2 + mx[3] * a3;
                const float ty = my[0] * a0 + my[1] * a1 + my[2] * a2 + my[3] * a3;
                const float tz = mz[0] * a0 + mz[1] * a1 + mz[2] * a2 + mz[3] * a3;
                const float h = si[0] * w0 + si[1] * w1 + si[2] * w2 + si[3] * w3;
                DECLARE(y);
                DECLARE(z);
                DECLARE(k1_);
                DECLARE(k2_);
                DECLARE(k3_);
                DECLARE(k4_);
                y0 = s[0][i]; y1 = s[1][i]; y2 = s[2][i]; y3 = s[3][i]; y4 = s[4][i];
                y5 = s[5][i]; y6 = s[6][i]; y7 = s[7][i]; y8 = s[8][i]; y9 = s[9][i];
                y10 = s[10][i]; y11 = s[11][i]; y12 = s[12][i];
                DERIV(y, k1_);
                AXPY(z, y, 0.5f * dt, k1_);
                DERIV(z, k2_);
                AXPY(z, y, 0.5f * dt, k2_);
                DERIV(z, k3_);
                AXPY(z, y, dt, k3_);
                DERIV(z, k4_);
                /* y + dt/6 (k1 + 2 k2 + 2 k3 + k4), written into k1 */
                AXPY(k1_, k1_, 2.0f, k2_);
                AXPY(k1_, k1_, 2.0f, k3_);
                AXPY(k1_, k1_, 1.0f, k4_);
                AXPY(z, y, dt / 6.0f, k1_);
                const float inv = 1.0f / sqrtf(z3 * z3 + z4 * z4 + z5 * z5 + z6 * z6);
                z3 *= inv;
                z4 *= inv;
                z5 *= inv;
                z6 *= inv;
                s[0][i] = z0; s[1][i] = z1; s[2][i] = z2; s[3][i] = z3; s[4][i] = z4;
                s[5][i] = z5; s[6][i] = z6; s[7][i] = z7; s[8][i] = z8; s[9][i] = z9;
                s[10][i] = z10; s[11][i] = z11; s[12][i] = z12;
            }
        }
        for (int j = 0; j < 13; j++)
            for (long i = 0; i < len; i++) x[j * n + i0 + i] = s[j][i];
    }
}
