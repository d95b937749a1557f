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
