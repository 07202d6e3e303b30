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

/* p: mass, gravity, Ixx, Iyy, Izz, k_thrust, omega_min, omega_max, then per rotor i < 4:
 * moment_x[i], moment_y[i], moment_z[i], spin_inertia[i] (16 values).
 * x: (13, n) states, overwritten by the final ones; us: (steps, 4, n) rotor speeds.
 * The step is written out component by component (generated: no arrays indexed in the
 * vectorised loop, which GCC would not vectorise). */
void rk4_rollout(float *restrict x, const float *restrict us, const float *p, long n,
                 long steps, float dt) {
    const float g = p[1], ktm = p[5] / p[0], iIxx = 1.0f / p[2], iIyy = 1.0f / p[3];
    const float iIzz = 1.0f / p[4], cyz = p[4] - p[3], czx = p[2] - p[4], cxy = p[3] - p[2];
    const float wlo = p[6], whi = p[7];
    const float mx0 = p[8], mx1 = p[9], mx2 = p[10], mx3 = p[11];
    const float my0 = p[12], my1 = p[13], my2 = p[14], my3 = p[15];
    const float mz0 = p[16], mz1 = p[17], mz2 = p[18], mz3 = p[19];
    const float si0 = p[20], si1 = p[21], si2 = p[22], si3 = p[23];
    const long nblocks = (n + BLOCK - 1) / BLOCK;
#pragma omp parallel for schedule(static)
    for (long b = 0; b < nblocks; b++) {
        const long i0 = b * BLOCK;
        const long len = (n - i0) < BLOCK ? (n - i0) : BLOCK;
        float s0[BLOCK], s1[BLOCK], s2[BLOCK], s3[BLOCK], s4[BLOCK], s5[BLOCK], s6[BLOCK], s7[BLOCK], s8[BLOCK], s9[BLOCK], s10[BLOCK], s11[BLOCK], s12[BLOCK];
        float *const S[13] = {s0, s1, s2, s3, s4, s5, s6, s7, s8, s9, s10, s11, s12};
        for (int j = 0; j < 13; j++)
            for (long i = 0; i < len; i++) S[j][i] = x[j * n + i0 + i];
        for (long t = 0; t < steps; t++) {
            const float *u0 = us + (t * 4 + 0) * n + i0, *u1 = us + (t * 4 + 1) * n + i0;
            const float *u2 = us + (t * 4 + 2) * n + i0, *u3 = us + (t * 4 + 3) * n + i0;
#pragma omp simd
            for (long i = 0; i < len; i++) {
                const float w0 = fminf(fmaxf(u0[i], wlo), whi), w1 = fminf(fmaxf(u1[i], wlo), whi);
                const float w2 = fminf(fmaxf(u2[i], wlo), whi), w3 = fminf(fmaxf(u3[i], wlo), whi);
                const float a0 = w0 * w0, a1 = w1 * w1, a2 = w2 * w2, a3 = w3 * w3;
                const float thrust = ktm * (a0 + a1 + a2 + a3);
                const float tx = mx0 * a0 + mx1 * a1 + mx2 * a2 + mx3 * a3;
                const float ty = my0 * a0 + my1 * a1 + my2 * a2 + my3 * a3;
                const float tz = mz0 * a0 + mz1 * a1 + mz2 * a2 + mz3 * a3;
                const float h = si0 * w0 + si1 * w1 + si2 * w2 + si3 * w3;
            const float y0 = s0[i], y1 = s1[i], y2 = s2[i], y3 = s3[i], y4 = s4[i], y5 = s5[i], y6 = s6[i], y7 = s7[i], y8 = s8[i], y9 = s9[i], y10 = s10[i], y11 = s11[i], y12 = s12[i];
            float z0, z1, z2, z3, z4, z5, z6, z7, z8, z9, z10, z11, z12;
            float k1_0, k1_1, k1_2, k1_3, k1_4, k1_5, k1_6, k1_7, k1_8, k1_9, k1_10, k1_11, k1_12;
            float k2_0, k2_1, k2_2, k2_3, k2_4, k2_5, k2_6, k2_7, k2_8, k2_9, k2_10, k2_11, k2_12;
            float k3_0, k3_1, k3_2, k3_3, k3_4, k3_5, k3_6, k3_7, k3_8, k3_9, k3_10, k3_11, k3_12;
            float k4_0, k4_1, k4_2, k4_3, k4_4, k4_5, k4_6, k4_7, k4_8, k4_9, k4_10, k4_11, k4_12;
            {
                const float r00 = 1 - 2 * (y5 * y5 + y6 * y6), r01 = 2 * (y4 * y5 - y3 * y6);
                const float r02 = 2 * (y3 * y5 + y4 * y6), r10 = 2 * (y3 * y6 + y4 * y5);
                const float r11 = 1 - 2 * (y4 * y4 + y6 * y6), r12 = 2 * (y5 * y6 - y3 * y4);
                const float r20 = 2 * (y4 * y6 - y3 * y5), r21 = 2 * (y3 * y4 + y5 * y6);
                const float r22 = 1 - 2 * (y4 * y4 + y5 * y5);
                k1_0 = r00 * y7 + r01 * y8 + r02 * y9;
                k1_1 = r10 * y7 + r11 * y8 + r12 * y9;
                k1_2 = r20 * y7 + r21 * y8 + r22 * y9;
                k1_3 = 0.5f * (-y4 * y10 - y5 * y11 - y6 * y12);
                k1_4 = 0.5f * (y3 * y10 + y5 * y12 - y6 * y11);
                k1_5 = 0.5f * (y3 * y11 - y4 * y12 + y6 * y10);
                k1_6 = 0.5f * (y3 * y12 + y4 * y11 - y5 * y10);
                k1_7 = -(y11 * y9 - y12 * y8) - g * r20;
                k1_8 = -(y12 * y7 - y10 * y9) - g * r21;
                k1_9 = -(y10 * y8 - y11 * y7) - g * r22 + thrust;
                k1_10 = (tx - cyz * y11 * y12 - y11 * h) * iIxx;
                k1_11 = (ty - czx * y12 * y10 + y10 * h) * iIyy;
                k1_12 = (tz - cxy * y10 * y11) * iIzz;
            }
            z0 = y0 + 0.5f * dt * k1_0;
            z1 = y1 + 0.5f * dt * k1_1;
            z2 = y2 + 0.5f * dt * k1_2;
            z3 = y3 + 0.5f * dt * k1_3;
            z4 = y4 + 0.5f * dt * k1_4;
            z5 = y5 + 0.5f * dt * k1_5;
            z6 = y6 + 0.5f * dt * k1_6;
            z7 = y7 + 0.5f * dt * k1_7;
            z8 = y8 + 0.5f * dt * k1_8;
            z9 = y9 + 0.5f * dt * k1_9;
            z10 = y10 + 0.5f * dt * k1_10;
            z11 = y11 + 0.5f * dt * k1_11;
            z12 = y12 + 0.5f * dt * k1_12;
            {
                const float r00 = 1 - 2 * (z5 * z5 + z6 * z6), r01 = 2 * (z4 * z5 - z3 * z6);
                const float r02 = 2 * (z3 * z5 + z4 * z6), r10 = 2 * (z3 * z6 + z4 * z5);
                const float r11 = 1 - 2 * (z4 * z4 + z6 * z6), r12 = 2 * (z5 * z6 - z3 * z4);
                const float r20 = 2 * (z4 * z6 - z3 * z5), r21 = 2 * (z3 * z4 + z5 * z6);
                const float r22 = 1 - 2 * (z4 * z4 + z5 * z5);
                k2_0 = r00 * z7 + r01 * z8 + r02 * z9;
                k2_1 = r10 * z7 + r11 * z8 + r12 * z9;
                k2_2 = r20 * z7 + r21 * z8 + r22 * z9;
                k2_3 = 0.5f * (-z4 * z10 - z5 * z11 - z6 * z12);
                k2_4 = 0.5f * (z3 * z10 + z5 * z12 - z6 * z11);
                k2_5 = 0.5f * (z3 * z11 - z4 * z12 + z6 * z10);
                k2_6 = 0.5f * (z3 * z12 + z4 * z11 - z5 * z10);
                k2_7 = -(z11 * z9 - z12 * z8) - g * r20;
                k2_8 = -(z12 * z7 - z10 * z9) - g * r21;
                k2_9 = -(z10 * z8 - z11 * z7) - g * r22 + thrust;
                k2_10 = (tx - cyz * z11 * z12 - z11 * h) * iIxx;
                k2_11 = (ty - czx * z12 * z10 + z10 * h) * iIyy;
                k2_12 = (tz - cxy * z10 * z11) * iIzz;
            }
            z0 = y0 + 0.5f * dt * k2_0;
            z1 = y1 + 0.5f * dt * k2_1;
            z2 = y2 + 0.5f * dt * k2_2;
            z3 = y3 + 0.5f * dt * k2_3;
            z4 = y4 + 0.5f * dt * k2_4;
            z5 = y5 + 0.5f * dt * k2_5;
            z6 = y6 + 0.5f * dt * k2_6;
            z7 = y7 + 0.5f * dt * k2_7;
            z8 = y8 + 0.5f * dt * k2_8;
            z9 = y9 + 0.5f * dt * k2_9;
            z10 = y10 + 0.5f * dt * k2_10;
            z11 = y11 + 0.5f * dt * k2_11;
            z12 = y12 + 0.5f * dt * k2_12;
            {
                const float r00 = 1 - 2 * (z5 * z5 + z6 * z6), r01 = 2 * (z4 * z5 - z3 * z6);
                const float r02 = 2 * (z3 * z5 + z4 * z6), r10 = 2 * (z3 * z6 + z4 * z5);
                const float r11 = 1 - 2 * (z4 * z4 + z6 * z6), r12 = 2 * (z5 * z6 - z3 * z4);
                const float r20 = 2 * (z4 * z6 - z3 * z5), r21 = 2 * (z3 * z4 + z5 * z6);
                const float r22 = 1 - 2 * (z4 * z4 + z5 * z5);
                k3_0 = r00 * z7 + r01 * z8 + r02 * z9;
                k3_1 = r10 * z7 + r11 * z8 + r12 * z9;
                k3_2 = r20 * z7 + r21 * z8 + r22 * z9;
                k3_3 = 0.5f * (-z4 * z10 - z5 * z11 - z6 * z12);
                k3_4 = 0.5f * (z3 * z10 + z5 * z12 - z6 * z11);
                k3_5 = 0.5f * (z3 * z11 - z4 * z12 + z6 * z10);
                k3_6 = 0.5f * (z3 * z12 + z4 * z11 - z5 * z10);
                k3_7 = -(z11 * z9 - z12 * z8) - g * r20;
                k3_8 = -(z12 * z7 - z10 * z9) - g * r21;
                k3_9 = -(z10 * z8 - z11 * z7) - g * r22 + thrust;
                k3_10 = (tx - cyz * z11 * z12 - z11 * h) * iIxx;
                k3_11 = (ty - czx * z12 * z10 + z10 * h) * iIyy;
                k3_12 = (tz - cxy * z10 * z11) * iIzz;
            }
            z0 = y0 + dt * k3_0;
            z1 = y1 + dt * k3_1;
            z2 = y2 + dt * k3_2;
            z3 = y3 + dt * k3_3;
            z4 = y4 + dt * k3_4;
            z5 = y5 + dt * k3_5;
            z6 = y6 + dt * k3_6;
            z7 = y7 + dt * k3_7;
            z8 = y8 + dt * k3_8;
            z9 = y9 + dt * k3_9;
            z10 = y10 + dt * k3_10;
            z11 = y11 + dt * k3_11;
            z12 = y12 + dt * k3_12;
            {
                const float r00 = 1 - 2 * (z5 * z5 + z6 * z6), r01 = 2 * (z4 * z5 - z3 * z6);
                const float r02 = 2 * (z3 * z5 + z4 * z6), r10 = 2 * (z3 * z6 + z4 * z5);
                const float r11 = 1 - 2 * (z4 * z4 + z6 * z6), r12 = 2 * (z5 * z6 - z3 * z4);
                const float r20 = 2 * (z4 * z6 - z3 * z5), r21 = 2 * (z3 * z4 + z5 * z6);
                const float r22 = 1 - 2 * (z4 * z4 + z5 * z5);
                k4_0 = r00 * z7 + r01 * z8 + r02 * z9;
                k4_1 = r10 * z7 + r11 * z8 + r12 * z9;
                k4_2 = r20 * z7 + r21 * z8 + r22 * z9;
                k4_3 = 0.5f * (-z4 * z10 - z5 * z11 - z6 * z12);
                k4_4 = 0.5f * (z3 * z10 + z5 * z12 - z6 * z11);
                k4_5 = 0.5f * (z3 * z11 - z4 * z12 + z6 * z10);
                k4_6 = 0.5f * (z3 * z12 + z4 * z11 - z5 * z10);
                k4_7 = -(z11 * z9 - z12 * z8) - g * r20;
                k4_8 = -(z12 * z7 - z10 * z9) - g * r21;
                k4_9 = -(z10 * z8 - z11 * z7) - g * r22 + thrust;
                k4_10 = (tx - cyz * z11 * z12 - z11 * h) * iIxx;
                k4_11 = (ty - czx * z12 * z10 + z10 * h) * iIyy;
                k4_12 = (tz - cxy * z10 * z11) * iIzz;
            }
            z0 = y0 + (dt / 6.0f) * (k1_0 + 2.0f * k2_0 + 2.0f * k3_0 + k4_0);
            z1 = y1 + (dt / 6.0f) * (k1_1 + 2.0f * k2_1 + 2.0f * k3_1 + k4_1);
            z2 = y2 + (dt / 6.0f) * (k1_2 + 2.0f * k2_2 + 2.0f * k3_2 + k4_2);
            z3 = y3 + (dt / 6.0f) * (k1_3 + 2.0f * k2_3 + 2.0f * k3_3 + k4_3);
            z4 = y4 + (dt / 6.0f) * (k1_4 + 2.0f * k2_4 + 2.0f * k3_4 + k4_4);
            z5 = y5 + (dt / 6.0f) * (k1_5 + 2.0f * k2_5 + 2.0f * k3_5 + k4_5);
            z6 = y6 + (dt / 6.0f) * (k1_6 + 2.0f * k2_6 + 2.0f * k3_6 + k4_6);
            z7 = y7 + (dt / 6.0f) * (k1_7 + 2.0f * k2_7 + 2.0f * k3_7 + k4_7);
            z8 = y8 + (dt / 6.0f) * (k1_8 + 2.0f * k2_8 + 2.0f * k3_8 + k4_8);
            z9 = y9 + (dt / 6.0f) * (k1_9 + 2.0f * k2_9 + 2.0f * k3_9 + k4_9);
            z10 = y10 + (dt / 6.0f) * (k1_10 + 2.0f * k2_10 + 2.0f * k3_10 + k4_10);
            z11 = y11 + (dt / 6.0f) * (k1_11 + 2.0f * k2_11 + 2.0f * k3_11 + k4_11);
            z12 = y12 + (dt / 6.0f) * (k1_12 + 2.0f * k2_12 + 2.0f * k3_12 + k4_12);
            const float inv = 1.0f / sqrtf(z3 * z3 + z4 * z4 + z5 * z5 + z6 * z6);
            z3 *= inv;
            z4 *= inv;
            z5 *= inv;
            z6 *= inv;
            s0[i] = z0;
            s1[i] = z1;
            s2[i] = z2;
            s3[i] = z3;
            s4[i] = z4;
            s5[i] = z5;
            s6[i] = z6;
            s7[i] = z7;
            s8[i] = z8;
            s9[i] = z9;
            s10[i] = z10;
            s11[i] = z11;
            s12[i] = z12;
            }
        }
        for (int j = 0; j < 13; j++)
            for (long i = 0; i < len; i++) x[j * n + i0 + i] = S[j][i];
    }
}
