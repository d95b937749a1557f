// SE(3) and SO(3) arithmetic on plain arrays for gsv's compiled core.
//
// A transform is a row-major 4x4 double array [C t; 0 1]. The rotation Log/Exp follow SciPy's
// Rotation (from_matrix -> as_rotvec, from_rotvec -> as_matrix) step by step, the functions
// gsv's Python path calls (gsv.relations._se3.so3_log / so3_exp), so that both give the same
// answers to rounding: the same branch choices (largest-component quaternion extraction,
// canonical sign, Taylor series below 1e-3 rad), the same formulas.
#pragma once

#include <cmath>

namespace gsv_native {

// sin and cos of one angle in one call where the C library has it (glibc's sincos gives the
// same numbers as its sin and cos)
inline void sin_cos(double x, double *s, double *c) {
#if defined(__GLIBC__)
    ::sincos(x, s, c);
#else
    *s = std::sin(x);
    *c = std::cos(x);
#endif
}

// Row-major 3x3 rotation C (any row stride: `rs` doubles between rows) -> unit quaternion
// (x, y, z, w), as SciPy's _from_matrix_orthogonal.
inline void quat_from_matrix(const double *m, int rs, double q[4]) {
    const double m00 = m[0], m01 = m[1], m02 = m[2];
    const double m10 = m[rs], m11 = m[rs + 1], m12 = m[rs + 2];
    const double m20 = m[2 * rs], m21 = m[2 * rs + 1], m22 = m[2 * rs + 2];
    const double tr = m00 + m11 + m22;
    // argmax of (m00, m11, m22, tr), the first of equal maxima (numpy.argmax)
    int choice = 0;
    double best = m00;
    if (m11 > best) { choice = 1; best = m11; }
    if (m22 > best) { choice = 2; best = m22; }
    if (tr > best) { choice = 3; }
    switch (choice) {
        case 0:
            q[0] = 1 - tr + 2 * m00; q[1] = m10 + m01; q[2] = m20 + m02; q[3] = m21 - m12;
            break;
        case 1:
            q[0] = m10 + m01; q[1] = 1 - tr + 2 * m11; q[2] = m21 + m12; q[3] = m02 - m20;
            break;
        case 2:
            q[0] = m20 + m02; q[1] = m21 + m12; q[2] = 1 - tr + 2 * m22; q[3] = m10 - m01;
            break;
        default:
            q[0] = m21 - m12; q[1] = m02 - m20; q[2] = m10 - m01; q[3] = 1 + tr;
            break;
    }
    const double n = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    q[0] /= n; q[1] /= n; q[2] /= n; q[3] /= n;
}

// Quaternion (x, y, z, w) -> rotation vector, as SciPy's as_rotvec (canonical sign first).
inline void rotvec_from_quat(const double qin[4], double v[3]) {
    double x = qin[0], y = qin[1], z = qin[2], w = qin[3];
    bool flip = w < 0;
    if (w == 0) {
        flip = x < 0 || (x == 0 && (y < 0 || (y == 0 && z < 0)));
    }
    if (flip) { x = -x; y = -y; z = -z; w = -w; }
    const double ax = std::sqrt(x * x + y * y + z * z);
    const double angle = 2 * std::atan2(ax, w);
    double scale;
    if (angle <= 1e-3) {
        const double a2 = angle * angle;
        scale = 2 + a2 / 12 + 7 * (a2 * a2) / 2880;
    } else {
        scale = angle / std::sin(angle / 2.0);
    }
    v[0] = scale * x; v[1] = scale * y; v[2] = scale * z;
}

// Rotation vector -> row-major 3x3 rotation matrix, as SciPy's from_rotvec then as_matrix.
inline void so3_exp(const double v[3], double r[9]) {
    const double angle = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    double scale, w;
    if (angle <= 1e-3) {
        const double a2 = angle * angle;
        scale = 0.5 - a2 / 48 + (a2 * a2) / 3840;
        w = std::cos(angle / 2);
    } else {
        double s;
        sin_cos(angle / 2, &s, &w);
        scale = s / angle;
    }
    const double x = v[0] * scale, y = v[1] * scale, z = v[2] * scale;
    const double x2 = x * x, y2 = y * y, z2 = z * z, w2 = w * w;
    const double xy = x * y, zw = z * w, xz = x * z, yw = y * w, yz = y * z, xw = x * w;
    r[0] = x2 - y2 - z2 + w2; r[1] = 2 * (xy - zw);       r[2] = 2 * (xz + yw);
    r[3] = 2 * (xy + zw);     r[4] = -x2 + y2 - z2 + w2;  r[5] = 2 * (yz - xw);
    r[6] = 2 * (xz - yw);     r[7] = 2 * (yz + xw);       r[8] = -x2 - y2 + z2 + w2;
}

// phi = Log(C_a^T C_b) of two 4x4 transforms (their rotation blocks): the interval data of
// gsv's Transform slerp.
inline void interval_phi(const double *a, const double *b, double phi[3]) {
    double rel[9];
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            rel[3 * i + j] = a[i] * b[j] + a[4 + i] * b[4 + j] + a[8 + i] * b[8 + j];
        }
    }
    double q[4];
    quat_from_matrix(rel, 3, q);
    rotvec_from_quat(q, phi);
}

// The transform a fraction s from a to b: rotation C_a Exp(s phi), translation linear
// (a_t + s (b_t - a_t)), as gsv.relations._transform._slerp.
inline void slerp(const double *a, const double *b, const double phi[3], double s,
                  double out[16]) {
    const double sp[3] = {s * phi[0], s * phi[1], s * phi[2]};
    double e[9];
    so3_exp(sp, e);
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            out[4 * i + j] = a[4 * i] * e[j] + a[4 * i + 1] * e[3 + j] + a[4 * i + 2] * e[6 + j];
        }
        out[4 * i + 3] = a[4 * i + 3] + s * (b[4 * i + 3] - a[4 * i + 3]);
    }
    out[12] = 0.0; out[13] = 0.0; out[14] = 0.0; out[15] = 1.0;
}

// K = hat(phi) and K^2 (row-major 3x3).
inline void hat2(const double phi[3], double k[9], double k2[9]) {
    k[0] = 0.0;     k[1] = -phi[2]; k[2] = phi[1];
    k[3] = phi[2];  k[4] = 0.0;     k[5] = -phi[0];
    k[6] = -phi[1]; k[7] = phi[0];  k[8] = 0.0;
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            k2[3 * i + j] = k[3 * i] * k[j] + k[3 * i + 1] * k[3 + j] + k[3 * i + 2] * k[6 + j];
        }
    }
}

// SO(3)'s left Jacobian J_l(phi) = I + a K + b K^2 (series where closed forms cancel), as
// gsv.relations._se3.left_jacobian.
inline void left_jacobian(const double phi[3], double j[9]) {
    const double th = std::sqrt(phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2]);
    double k[9], k2[9];
    hat2(phi, k, k2);
    // (the coefficients of gsv.relations._se3._jacobian_coefficients, the same arithmetic)
    const double t2 = th * th;
    double a, b;
    if (th < 1e-5) {
        a = 0.5 - t2 / 24.0;
    } else {
        const double half = std::sin(0.5 * th) / th;
        a = 2.0 * half * half;
    }
    if (th < 0.05) {  // the series, where the closed form cancels
        b = 1.0 / 6.0 - t2 * (1.0 / 120.0 - t2 * (1.0 / 5040.0 - t2 / 362880.0));
    } else {
        b = (th - std::sin(th)) / (th * th * th);
    }
    for (int q = 0; q < 9; ++q) j[q] = (q % 4 == 0 ? 1.0 : 0.0) + a * k[q] + b * k2[q];
}

// Its inverse I - K / 2 + c K^2, as gsv.relations._se3.left_jacobian_inverse.
inline void left_jacobian_inverse(const double phi[3], double j[9]) {
    const double th = std::sqrt(phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2]);
    double k[9], k2[9];
    hat2(phi, k, k2);
    double c;
    if (th < 0.05) {  // the series, where the closed form cancels
        const double t2 = th * th;
        c = 1.0 / 12.0 + t2 * (1.0 / 720.0 + t2 * (1.0 / 30240.0 + t2 / 1209600.0));
    } else {
        c = 1.0 / (th * th) - 1.0 / (2.0 * th * std::tan(0.5 * th));
    }
    for (int q = 0; q < 9; ++q) j[q] = (q % 4 == 0 ? 1.0 : 0.0) - 0.5 * k[q] + c * k2[q];
}

// Cubic Hermite on 3-vectors (gsv.relations._core.hermite): value and time derivative at
// fraction s of an interval of dt seconds.
inline void hermite3(const double *p0, const double *p1, const double *v0, const double *v1,
                     double s, double dt, double *val, double *der) {
    const double w = s, w2 = w * w, w3 = w2 * w;
    const double h00 = 2 * w3 - 3 * w2 + 1, h10 = w3 - 2 * w2 + w;
    const double h01 = -2 * w3 + 3 * w2, h11 = w3 - w2;
    const double d00 = 6 * w2 - 6 * w, d10 = 3 * w2 - 4 * w + 1;
    const double d01 = -6 * w2 + 6 * w, d11 = 3 * w2 - 2 * w;
    for (int i = 0; i < 3; ++i) {
        val[i] = h00 * p0[i] + h10 * dt * v0[i] + h01 * p1[i] + h11 * dt * v1[i];
        der[i] = (d00 * p0[i] + d01 * p1[i]) / dt + d10 * v0[i] + d11 * v1[i];
    }
}

// Hermite interpolation of a Transform between samples a, b (4x4) with stored left tangent rates
// ra, rb (6): cubic in translation (with the samples' velocities) and in the rotation vector
// relative to a's attitude (phi1 = Log(C_a^T C_b), given), as gsv's TransformCore.hermite_params.
// The value into out[16], its left tangent rate into rate[6].
inline void hermite_transform(const double *a, const double *b, const double *ra,
                              const double *rb, const double phi1_short[3], double s, double dt,
                              double out[16], double rate[6]) {
    const double t0[3] = {a[3], a[7], a[11]}, t1[3] = {b[3], b[7], b[11]};
    const double *w0 = ra + 3, *w1 = rb + 3;
    const double v0[3] = {ra[0] + (w0[1] * t0[2] - w0[2] * t0[1]),
                          ra[1] + (w0[2] * t0[0] - w0[0] * t0[2]),
                          ra[2] + (w0[0] * t0[1] - w0[1] * t0[0])};
    const double v1[3] = {rb[0] + (w1[1] * t1[2] - w1[2] * t1[1]),
                          rb[1] + (w1[2] * t1[0] - w1[0] * t1[2]),
                          rb[2] + (w1[0] * t1[1] - w1[1] * t1[0])};
    double pos[3], vel[3];
    hermite3(t0, t1, v0, v1, s, dt, pos, vel);
    double dphi0[3], c1w1[3], c0w1[3];
    for (int i = 0; i < 3; ++i) {
        dphi0[i] = a[i] * w0[0] + a[4 + i] * w0[1] + a[8 + i] * w0[2];   // C0^T w0
        c1w1[i] = b[i] * w1[0] + b[4 + i] * w1[1] + b[8 + i] * w1[2];    // C1^T w1
        c0w1[i] = a[i] * w1[0] + a[4 + i] * w1[1] + a[8 + i] * w1[2];    // C0^T w1
    }
    // the short way (Log) or the long way round, whichever is nearer the turn the samples'
    // rates say (TransformCore's hermite_turn, the same arithmetic)
    double phi1[3] = {phi1_short[0], phi1_short[1], phi1_short[2]};
    {
        const double angle = std::sqrt(phi1[0] * phi1[0] + phi1[1] * phi1[1] + phi1[2] * phi1[2]);
        if (angle > 1e-12) {
            const double k = 2.0 * 3.141592653589793 / angle;  // 2 np.pi / |phi|
            double d_short = 0.0, d_long = 0.0, lng[3];
            for (int i = 0; i < 3; ++i) {
                const double turn = 0.5 * (dphi0[i] + c0w1[i]) * dt;
                lng[i] = phi1[i] - k * phi1[i];
                d_short += (turn - phi1[i]) * (turn - phi1[i]);
                d_long += (turn - lng[i]) * (turn - lng[i]);
            }
            if (d_long < d_short) {
                for (int i = 0; i < 3; ++i) phi1[i] = lng[i];
            }
        }
    }
    double jinv[9];
    left_jacobian_inverse(phi1, jinv);
    double dphi1[3];
    for (int i = 0; i < 3; ++i) {  // J_l^-1(phi1)^T (C1^T w1)
        dphi1[i] = jinv[i] * c1w1[0] + jinv[3 + i] * c1w1[1] + jinv[6 + i] * c1w1[2];
    }
    const double zero[3] = {0.0, 0.0, 0.0};
    double phi[3], dphi[3];
    hermite3(zero, phi1, dphi0, dphi1, s, dt, phi, dphi);
    double e[9];
    so3_exp(phi, e);
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            out[4 * i + j] = a[4 * i] * e[j] + a[4 * i + 1] * e[3 + j] + a[4 * i + 2] * e[6 + j];
        }
        out[4 * i + 3] = pos[i];
    }
    out[12] = 0.0; out[13] = 0.0; out[14] = 0.0; out[15] = 1.0;
    double jl[9];
    left_jacobian(phi, jl);
    double jd[3];
    for (int i = 0; i < 3; ++i) {  // J_l(phi)^T dphi
        jd[i] = jl[i] * dphi[0] + jl[3 + i] * dphi[1] + jl[6 + i] * dphi[2];
    }
    double w[3];
    for (int i = 0; i < 3; ++i) {
        w[i] = out[4 * i] * jd[0] + out[4 * i + 1] * jd[1] + out[4 * i + 2] * jd[2];
    }
    rate[0] = vel[0] - (w[1] * pos[2] - w[2] * pos[1]);
    rate[1] = vel[1] - (w[2] * pos[0] - w[0] * pos[2]);
    rate[2] = vel[2] - (w[0] * pos[1] - w[1] * pos[0]);
    rate[3] = w[0]; rate[4] = w[1]; rate[5] = w[2];
}

// Closed-form inverse [C^T, -C^T t; 0 1] of a rigid transform (out must not alias m).
inline void inverse(const double *m, double out[16]) {
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) out[4 * i + j] = m[4 * j + i];
        out[4 * i + 3] = -(m[i] * m[3] + m[4 + i] * m[7] + m[8 + i] * m[11]);
    }
    out[12] = 0.0; out[13] = 0.0; out[14] = 0.0; out[15] = 1.0;
}

// out = a @ b for rigid transforms (last rows (0, 0, 0, 1)); out may alias neither.
inline void compose(const double *a, const double *b, double out[16]) {
    for (int i = 0; i < 3; ++i) {
        const double a0 = a[4 * i], a1 = a[4 * i + 1], a2 = a[4 * i + 2], a3 = a[4 * i + 3];
        for (int j = 0; j < 3; ++j) {
            out[4 * i + j] = a0 * b[j] + a1 * b[4 + j] + a2 * b[8 + j];
        }
        out[4 * i + 3] = a0 * b[3] + a1 * b[7] + a2 * b[11] + a3;
    }
    out[12] = 0.0; out[13] = 0.0; out[14] = 0.0; out[15] = 1.0;
}

}  // namespace gsv_native
