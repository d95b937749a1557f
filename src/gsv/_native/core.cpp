// gsv._core: the compiled kernel for time-varying Transform paths (typed in gsv/_core.pyi).
//
// Small and boring: plain arrays in, plain arrays out. A TransformPath is bound once (one
// set_* call per hop, keeping references to the caller's sample arrays, no copies) and
// evaluated many times; evaluate_many* release the GIL and split large batches over two
// std::threads. No Python object is touched inside the loops, and there is no global state.
//
// What a hop computes is what gsv's Python path computes for the same samples
// (gsv.timelines._lookup.SampleLookup.interpolate with gsv.relations._transform):
// interval i = clip(searchsorted(times, t, 'right') - 1, 0, n - 2), s = (t - t_i) / dt;
// 'linear': rotation C_a Exp(s Log(C_a^T C_b)), translation linear; 'hold': the sample at or
// before t (the last one at t == its time); 'hermite': TransformCore.hermite_params; one
// sample: that sample. Covariances are linear between samples (held under 'hold'). A hop whose
// samples do not cover t (t outside [times[lo], times[hi - 1]], no sample) makes the answer
// "not covered": the Python side then takes its generic path (extrapolation policy,
// prediction, the right error).
//
// Along the path (P_k = F_1 ... F_k, inverted hops contribute the inverse of their samples):
// the value P_n; the rate sum_k Ad(P_{k-1}) eta_k (eta_k of an inverted hop: -Ad(F_k) eta);
// the first-order covariance J Sigma_joint J^T with J_k = +Ad(P_{k-1}) (forward hop) or
// -Ad(P_k) (inverted hop), the hops' covariances and constant cross-hop dependencies
// (/work/shared/CONVENTIONS.md, gsv.derive._covariance), symmetrized.
//
// SO(3) Log/Exp repeat SciPy's formulas (se3.hpp), so native and Python agree to rounding
// (tests/test_native_kernel.py checks 1e-12 relative).
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <Python.h>
#include <numpy/arrayobject.h>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <unordered_map>
#include <utility>
#include <vector>

#include "se3.hpp"

namespace nb = nanobind;
using namespace gsv_native;

namespace {

using Array = nb::ndarray<nb::ro, nb::device::cpu>;

enum Kind : int {
    kUnset = 0, kConstant = 1, kSampled = 2,
    // analytic hops, exact in value and rate (gsv.timelines._analytic): Chebyshev records (SPK
    // types 2 and 3), a polynomial translation, a constant-rate rotation
    kChebyshev = 3, kPolynomial = 4, kSpin = 5,
};
enum Interp : int { kLinear = 0, kHold = 1, kHermite = 2 };
// set_sampled's interpolation | kPoseCovariance: covariances blended linearly in the position
// and attitude errors (gsv's covariance_interpolation="pose"), not in (rho, phi)
constexpr int kPoseCovariance = 8;

// The interpolation data of a sampled hop's intervals (phi = Log(C_a^T C_b) of interval j, the
// samples j and j + 1 of the bound arrays), computed when first needed and kept with the arrays:
// the samples a snapshot can see are never written again (gsv's sample buffer), so an entry
// stays right while the hop is bound to the same arrays, whatever lo and hi become. Entries are
// atomics (plain loads and stores on x86-64): two threads may fill the same entry with the same
// numbers; a reader uses an entry only after its flag (release / acquire).
// The entries are zeroed memory from calloc, not a zero-filled vector: large zeroed blocks come
// from the operating system untouched, so binding a path to a history of 1e6 samples costs the
// pages its queries touch, not 25 MB of zero-filling per hop and path (a first query over such
// a history took 250 ms, and 72 bound pairs 5.9 GB).
static_assert(sizeof(std::atomic<double>) == sizeof(double) &&
              std::atomic<double>::is_always_lock_free, "lock-free atomic doubles");
static_assert(sizeof(std::atomic<uint8_t>) == 1 && std::atomic<uint8_t>::is_always_lock_free,
              "lock-free atomic bytes");
struct IntervalCache {
    explicit IntervalCache(const double *base, int64_t cap) : base(base), cap(cap) {
        const size_t n = static_cast<size_t>(cap > 0 ? cap : 1);
        phi_mem = std::calloc(3 * n, sizeof(double));
        ready_mem = std::calloc(n, 1);
        if (!phi_mem || !ready_mem) {
            std::free(phi_mem);
            std::free(ready_mem);
            throw std::bad_alloc();
        }
    }
    ~IntervalCache() {
        std::free(phi_mem);
        std::free(ready_mem);
    }
    IntervalCache(const IntervalCache &) = delete;
    IntervalCache &operator=(const IntervalCache &) = delete;
    std::atomic<double> *phi() const { return static_cast<std::atomic<double> *>(phi_mem); }
    std::atomic<uint8_t> *ready() const { return static_cast<std::atomic<uint8_t> *>(ready_mem); }
    const double *base;  // the params array it belongs to ...
    int64_t cap;         // ... and its length
    void *phi_mem = nullptr;    // 3 doubles per interval (read after its flag only)
    void *ready_mem = nullptr;  // one flag per interval, 0 until its numbers are stored
};

// One interval cache per bound arrays, shared by every path bound to them (a tree of 100 frames
// queried pair by pair binds 9900 paths over 99 edges' arrays). A path holds its cache and its
// arrays together (caches_ and owners_), so while a cache lives its arrays do, and no other
// arrays can take their address: an entry found alive for (base, cap) is theirs.
class IntervalCaches {
public:
    std::shared_ptr<IntervalCache> get(const double *base, int64_t cap) {
        std::lock_guard<std::mutex> lock(mutex_);
        auto it = map_.find(base);
        if (it != map_.end()) {
            std::shared_ptr<IntervalCache> alive = it->second.lock();
            if (alive && alive->cap == cap) return alive;
        }
        auto made = std::make_shared<IntervalCache>(base, cap);
        map_[base] = made;
        if (map_.size() >= purge_at_) {  // forget the entries of arrays no path holds
            for (auto e = map_.begin(); e != map_.end();) {
                e = e->second.expired() ? map_.erase(e) : std::next(e);
            }
            purge_at_ = std::max<size_t>(64, 2 * map_.size());
        }
        return made;
    }

private:
    std::mutex mutex_;
    std::unordered_map<const double *, std::weak_ptr<IntervalCache>> map_;
    size_t purge_at_ = 64;
};

IntervalCaches &interval_caches() {
    static IntervalCaches *caches = new IntervalCaches();  // never destroyed (exit order)
    return *caches;
}

// What the loops read of one hop: plain numbers and pointers (owners are kept elsewhere).
struct Hop {
    int kind = kUnset;
    int interp = kLinear;
    bool pose_cov = false;  // sampled: blend covariances in position/attitude errors
    bool inverted = false;
    double m[16] = {};             // a constant's matrix, already inverted when the hop is
    const double *times = nullptr; // sampled: times[lo:hi] ...
    const double *params = nullptr;  // ... and params[lo:hi] (16 doubles each)
    int64_t n = 0;                 // hi - lo
    std::atomic<double> *phi = nullptr;     // the interval cache, from interval lo on
    std::atomic<uint8_t> *ready = nullptr;
    const double *rates = nullptr;  // sampled: the samples' stored rates (6 each), or none
    const double *covs = nullptr;   // sampled: the samples' covariances (36 each), or none
    double crate[6] = {};           // a constant's rate along the path (zero by default)
    double ccov[36] = {};           // a constant's covariance (stored direction) ...
    bool has_ccov = false;          // ... if it has one
    // sampled: the bound arrays' starts and length, for set_range
    const double *times0 = nullptr, *params0 = nullptr, *rates0 = nullptr, *covs0 = nullptr;
    std::atomic<double> *phi0 = nullptr;
    std::atomic<uint8_t> *ready0 = nullptr;
    int64_t cap = 0;
    // analytic: the window [t_lo, t_hi] it answers in; Chebyshev coefficients (records, n, 3)
    // and velocity ones (records, nv, 3), strides in doubles, or a polynomial's (n, 3); the
    // fixed rotation (the rotation at the epoch of a constant-rate one), translation, w
    double t_lo = 0.0, t_hi = 0.0;
    const double *coef = nullptr, *vcoef = nullptr;
    int64_t nrec = 0, ncoef = 0, nvcoef = 0;
    int64_t cs[3] = {0, 0, 0}, vs[3] = {0, 0, 0};
    double init = 0.0, intlen = 1.0, scale = 1.0, epoch = 0.0;
    double rot[9] = {1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0};
    double trans[3] = {0.0, 0.0, 0.0}, w[3] = {0.0, 0.0, 0.0};
};

// A Chebyshev series sum_j c_j T_j(tau) of 3 components (c_j's component i at
// c[j * sj + i * sc]) and its derivative d/dtau, term by term by the recurrences, as gsv's
// timelines._analytic.chebyshev computes them.
inline void chebyshev3(const double *c, int64_t n, int64_t sj, int64_t sc, double tau,
                       double x[3], double dx[3]) {
    double tp = 1.0, tc = tau, dp = 0.0, dc = 1.0;
    for (int i = 0; i < 3; ++i) {
        x[i] = c[i * sc] * tp;
        dx[i] = 0.0;
    }
    if (n > 1) {
        for (int i = 0; i < 3; ++i) {
            x[i] = x[i] + c[sj + i * sc] * tc;
            dx[i] = dx[i] + c[sj + i * sc] * dc;
        }
    }
    for (int64_t j = 2; j < n; ++j) {
        const double tn = 2.0 * tau * tc - tp;
        const double dn = 2.0 * tc + 2.0 * tau * dc - dp;
        for (int i = 0; i < 3; ++i) {
            x[i] = x[i] + c[j * sj + i * sc] * tn;
            dx[i] = dx[i] + c[j * sj + i * sc] * dn;
        }
        tp = tc;
        tc = tn;
        dp = dc;
        dc = dn;
    }
}

// An analytic hop's stored value at t (inside its window) into m[16], and with RATE its left
// tangent rate into eta: gsv's ChebyshevTimeline / PolynomialTimeline (translation x(t) with a
// fixed rotation: eta = (dx/dt, 0)) and ConstantRateRotation (C = Exp(w (t - epoch)) C0 with a
// fixed translation p: eta = (-w x p, w)), step for step.
template <bool RATE>
inline void analytic_value(const Hop &h, double t, double *m, double *eta) {
    double x[3], v[3] = {0.0, 0.0, 0.0};
    if (h.kind == kSpin) {
        const double dt = t - h.epoch;
        const double phi[3] = {dt * h.w[0], dt * h.w[1], dt * h.w[2]};
        double e[9];
        so3_exp(phi, e);
        const double *c0 = h.rot;
        for (int r = 0; r < 3; ++r) {
            for (int q = 0; q < 3; ++q) {
                m[4 * r + q] = e[3 * r] * c0[q] + e[3 * r + 1] * c0[3 + q] +
                               e[3 * r + 2] * c0[6 + q];
            }
            m[4 * r + 3] = h.trans[r];
        }
        m[12] = 0.0; m[13] = 0.0; m[14] = 0.0; m[15] = 1.0;
        if (RATE) {
            const double *w = h.w, *p = h.trans;
            eta[0] = -(w[1] * p[2] - w[2] * p[1]);
            eta[1] = -(w[2] * p[0] - w[0] * p[2]);
            eta[2] = -(w[0] * p[1] - w[1] * p[0]);
            eta[3] = w[0]; eta[4] = w[1]; eta[5] = w[2];
        }
        return;
    }
    if (h.kind == kChebyshev) {
        // the record of t: clip(floor((t - init) / intlen), 0, records - 1)
        const double f = std::floor((t - h.init) / h.intlen);
        const int64_t r = f <= 0.0 ? 0
                          : f >= static_cast<double>(h.nrec - 1) ? h.nrec - 1
                                                                 : static_cast<int64_t>(f);
        const double radius = 0.5 * h.intlen;
        const double mid = h.init + (static_cast<double>(r) + 0.5) * h.intlen;
        const double tau = (t - mid) / radius;
        double dx[3];
        chebyshev3(h.coef + r * h.cs[0], h.ncoef, h.cs[1], h.cs[2], tau, x, dx);
        if (RATE) {
            if (h.vcoef != nullptr) {
                double unused[3];
                chebyshev3(h.vcoef + r * h.vs[0], h.nvcoef, h.vs[1], h.vs[2], tau, v, unused);
            } else {
                for (int i = 0; i < 3; ++i) v[i] = dx[i] / radius;
            }
            for (int i = 0; i < 3; ++i) v[i] = v[i] * h.scale;
        }
        for (int i = 0; i < 3; ++i) x[i] = x[i] * h.scale;
    } else {  // kPolynomial: Horner, lowest order first, with the derivative
        const double s = t - h.epoch;
        double der[3] = {0.0, 0.0, 0.0};
        x[0] = x[1] = x[2] = 0.0;
        for (int64_t k = h.ncoef - 1; k >= 0; --k) {
            for (int i = 0; i < 3; ++i) {
                der[i] = der[i] * s + x[i];
                x[i] = x[i] * s + h.coef[k * h.cs[1] + i * h.cs[2]];
            }
        }
        if (RATE) std::memcpy(v, der, sizeof v);
    }
    for (int r = 0; r < 3; ++r) {
        for (int q = 0; q < 3; ++q) m[4 * r + q] = h.rot[3 * r + q];
        m[4 * r + 3] = x[r];
    }
    m[12] = 0.0; m[13] = 0.0; m[14] = 0.0; m[15] = 1.0;
    if (RATE) {
        eta[0] = v[0]; eta[1] = v[1]; eta[2] = v[2];
        eta[3] = 0.0; eta[4] = 0.0; eta[5] = 0.0;
    }
}

// Point a sampled hop at samples [lo, hi) of its bound arrays.
inline void point(Hop &h, int64_t lo, int64_t hi) {
    h.times = h.times0 + lo;
    h.params = h.params0 + 16 * lo;
    h.rates = h.rates0 ? h.rates0 + 6 * lo : nullptr;
    h.covs = h.covs0 ? h.covs0 + 36 * lo : nullptr;
    h.phi = h.phi0 + 3 * lo;
    h.ready = h.ready0 + lo;
    h.n = hi - lo;
}

// The last index i with T[i] <= t, for T[0] <= t (branch-free halving).
inline int64_t last_at_or_before(const double *T, int64_t n, double t) {
    int64_t i = 0, len = n;
    while (len > 1) {
        const int64_t half = len >> 1;
        i = (T[i + half] <= t) ? i + half : i;
        len -= half;
    }
    return i;
}

// The interval of t (clip(searchsorted(T, t, 'right') - 1, 0, n - 2), T[0] <= t <= T[n - 1],
// n >= 2), starting from the interval `hint` of the previous time of a batch: increasing times
// (the usual batch) find theirs in one or two compares. The answer does not depend on the hint.
inline int64_t locate(const double *T, int64_t n, double t, int64_t &hint) {
    int64_t k = hint;
    if (T[k] <= t) {
        if (k + 1 >= n - 1 || t < T[k + 1]) {
            // the same interval
        } else if (k + 2 >= n - 1 || t < T[k + 2]) {
            k += 1;
        } else {
            k += 1 + last_at_or_before(T + k + 1, n - k - 1, t);
        }
    } else {
        k = last_at_or_before(T, k, t);
    }
    if (k > n - 2) k = n - 2;
    hint = k;
    return k;
}

inline void interval_data(const Hop &h, int64_t k, const double *a, double phi[3]) {
    if (h.ready[k].load(std::memory_order_acquire)) {
        for (int c = 0; c < 3; ++c) phi[c] = h.phi[3 * k + c].load(std::memory_order_relaxed);
        return;
    }
    interval_phi(a, a + 16, phi);
    for (int c = 0; c < 3; ++c) h.phi[3 * k + c].store(phi[c], std::memory_order_relaxed);
    h.ready[k].store(1, std::memory_order_release);
}

// eta' = -Ad(m^-1) eta, the rate of an inverted hop from the rate eta of its stored value m
// (gsv's TransformCore.transport_inverse).
inline void rate_of_inverse(const double *m, const double *eta, double *out) {
    double ti[3], r[3], w[3];
    for (int i = 0; i < 3; ++i) {
        ti[i] = -(m[i] * m[3] + m[4 + i] * m[7] + m[8 + i] * m[11]);
        r[i] = m[i] * eta[0] + m[4 + i] * eta[1] + m[8 + i] * eta[2];
        w[i] = m[i] * eta[3] + m[4 + i] * eta[4] + m[8 + i] * eta[5];
    }
    out[0] = -(r[0] + (ti[1] * w[2] - ti[2] * w[1]));
    out[1] = -(r[1] + (ti[2] * w[0] - ti[0] * w[2]));
    out[2] = -(r[2] + (ti[0] * w[1] - ti[1] * w[0]));
    out[3] = -w[0]; out[4] = -w[1]; out[5] = -w[2];
}

// total += Ad(p) eta (gsv's TransformCore.transport: the hop's rate seen from the path's start).
inline void add_transported(const double *p, const double *eta, double *total) {
    double r[3], w[3];
    for (int i = 0; i < 3; ++i) {
        r[i] = p[4 * i] * eta[0] + p[4 * i + 1] * eta[1] + p[4 * i + 2] * eta[2];
        w[i] = p[4 * i] * eta[3] + p[4 * i + 1] * eta[4] + p[4 * i + 2] * eta[5];
    }
    const double *t = p + 3;  // t[0] = p[3], t[4] = p[7], t[8] = p[11]
    total[0] += r[0] + (t[4] * w[2] - t[8] * w[1]);
    total[1] += r[1] + (t[8] * w[0] - t[0] * w[2]);
    total[2] += r[2] + (t[0] * w[1] - t[4] * w[0]);
    total[3] += w[0]; total[4] += w[1]; total[5] += w[2];
}

// The value of one hop at t, in interval k (from locate_all), into buf (or a pointer to the
// constant). With RATE, also the hop's left tangent rate along the path into eta
// (the interpolant's exact rate for 'linear', gsv's _slerp_rate; the held sample's stored rate
// for 'hold'; zero for one sample; a constant's given rate).
// First pass over the hops at t: false when a hop does not cover t; else each sampled hop's
// interval into hints[k] (clip(searchsorted(T, t, 'right') - 1, 0, n - 2), as gsv's locate),
// and its samples asked of memory ahead of the arithmetic (the hops' searches overlap).
inline bool locate_all(const Hop *hops, size_t nh, double t, int64_t *hints) {
    for (size_t i = 0; i < nh; ++i) {
        const Hop &h = hops[i];
        if (h.kind == kConstant) continue;
        if (h.kind >= kChebyshev) {
            if (!(t >= h.t_lo && t <= h.t_hi)) return false;
            continue;
        }
        const int64_t n = h.n;
        const double *T = h.times;
        if (n <= 0 || !(t >= T[0] && t <= T[n - 1])) return false;
        if (n == 1) continue;
        const int64_t k = locate(T, n, t, hints[i]);
        const double *a = h.params + 16 * k;
#if defined(__GNUC__)
        __builtin_prefetch(a);
        __builtin_prefetch(a + 8);
        __builtin_prefetch(a + 16);
        __builtin_prefetch(a + 24);
        if (h.interp != kHold) __builtin_prefetch(h.ready + k);
        if (h.interp != kHold) __builtin_prefetch(h.phi + 3 * k);
#endif
    }
    return true;
}

// One interval hint per hop, zeros to start (on the stack for paths of up to 32 hops).
class Hints {
public:
    explicit Hints(size_t nh) : p_(small_) {
        if (nh > 32) {
            big_.assign(nh, 0);
            p_ = big_.data();
        } else {
            std::fill(small_, small_ + nh, 0);
        }
    }
    int64_t *data() { return p_; }

private:
    int64_t small_[32];
    std::vector<int64_t> big_;
    int64_t *p_;
};

// What a path evaluation computes besides the value.
enum Mode : int { kValueOnly = 0, kRate = 1, kCov = 2 };
constexpr size_t extra_size(int mode) { return mode == kRate ? 6 : mode == kCov ? 36 : 0; }

// A dependency between the stored perturbations of hops i < j: E[xi_i xi_j^T] (6x6).
struct Dep {
    int64_t i, j;
    double c[36];
};

// What the loops read of a path: its hops and dependencies.
struct PathView {
    const Hop *hops;
    size_t nh;
    const Dep *deps;
    size_t nd;
};

// K c K^T with K = [[I, hat(d)], [0, I]] (6x6 row-major): a (rho, phi) covariance of a pose
// with the same position and attitude errors at a pose displaced by d (rho = dp + t x phi)
inline void moved_covariance(const double *c, const double d[3], double *out) {
    const double h[9] = {0.0, -d[2], d[1], d[2], 0.0, -d[0], -d[1], d[0], 0.0};
    double hq[9], hb[9];  // h Q and h B^T (B = c[:3, 3:], Q = c[3:, 3:])
    for (int r = 0; r < 3; ++r) {
        for (int q = 0; q < 3; ++q) {
            double x = 0.0, y = 0.0;
            for (int k = 0; k < 3; ++k) {
                x += h[3 * r + k] * c[6 * (3 + k) + 3 + q];
                y += h[3 * r + k] * c[6 * q + 3 + k];
            }
            hq[3 * r + q] = x;
            hb[3 * r + q] = y;
        }
    }
    for (int r = 0; r < 3; ++r) {
        for (int q = 0; q < 3; ++q) {
            double hqh = 0.0;
            for (int k = 0; k < 3; ++k) hqh += hq[3 * r + k] * h[3 * q + k];
            out[6 * r + q] = c[6 * r + q] + hb[3 * r + q] + hb[3 * q + r] + hqh;
            const double b = c[6 * r + 3 + q] + hq[3 * r + q];
            out[6 * r + 3 + q] = b;
            out[6 * (3 + q) + r] = b;
            out[6 * (3 + r) + 3 + q] = c[6 * (3 + r) + 3 + q];
        }
    }
}

// the covariance between samples k and k + 1 at fraction s, the interpolated stored pose p:
// linear in (rho, phi) (the convention), or in the position/attitude errors (pose_cov)
inline void blended_covariance(const Hop &h, int64_t k, double s, const double *p,
                               double *cov) {
    const double *c0 = h.covs + 36 * k;
    if (!h.pose_cov) {
        for (int q = 0; q < 36; ++q) cov[q] = c0[q] + s * (c0[36 + q] - c0[q]);
        return;
    }
    const double *a = h.params + 16 * k;
    const double *b = a + 16;
    const double d0[3] = {p[3] - a[3], p[7] - a[7], p[11] - a[11]};
    const double d1[3] = {p[3] - b[3], p[7] - b[7], p[11] - b[11]};
    double m0[36], m1[36];
    moved_covariance(c0, d0, m0);
    moved_covariance(c0 + 36, d1, m1);
    for (int q = 0; q < 36; ++q) cov[q] = m0[q] + s * (m1[q] - m0[q]);
}

template <int MODE>
inline const double *hop_value(const Hop &h, double t, double *buf, double *tmp, int64_t k,
                               double *eta, double *cov, bool &has_cov) {
    constexpr bool RATE = MODE == kRate;
    constexpr bool COV = MODE == kCov;
    if (h.kind == kConstant) {
        if (RATE) std::memcpy(eta, h.crate, 6 * sizeof(double));
        if (COV) {
            has_cov = h.has_ccov;
            if (has_cov) std::memcpy(cov, h.ccov, 36 * sizeof(double));
        }
        return h.m;
    }
    if (h.kind >= kChebyshev) {
        double stored_rate[6];
        double *dst = h.inverted ? tmp : buf;
        analytic_value<RATE>(h, t, dst, stored_rate);
        if (COV) {
            has_cov = h.has_ccov;
            if (has_cov) std::memcpy(cov, h.ccov, 36 * sizeof(double));
        }
        if (!h.inverted) {
            if (RATE) std::memcpy(eta, stored_rate, sizeof stored_rate);
            return dst;
        }
        if (RATE) rate_of_inverse(dst, stored_rate, eta);
        inverse(dst, buf);
        return buf;
    }
    const int64_t n = h.n;
    const double *T = h.times;
    const double *P = h.params;
    const double *src;
    double stored_rate[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    if (COV) has_cov = h.covs != nullptr;
    if (n == 1) {  // the one sample, with its rate if it has one
        src = P;
        if (RATE && h.rates != nullptr) std::memcpy(stored_rate, h.rates, sizeof stored_rate);
        if (COV && has_cov) std::memcpy(cov, h.covs, 36 * sizeof(double));
    } else {
        const double t0 = T[k];
        const double dt = T[k + 1] - t0;
        const double s = (t - t0) / dt;
        if (h.interp == kHold) {
            const int64_t j = s >= 1.0 ? k + 1 : k;
            src = P + 16 * j;
            if (RATE && h.rates != nullptr) {
                std::memcpy(stored_rate, h.rates + 6 * j, sizeof stored_rate);
            }
            if (COV && has_cov) std::memcpy(cov, h.covs + 36 * j, 36 * sizeof(double));
        } else if (h.interp == kHermite) {
            const double *a = P + 16 * k;
            double phi[3];
            interval_data(h, k, a, phi);
            double *dst = h.inverted ? tmp : buf;
            hermite_transform(a, a + 16, h.rates + 6 * k, h.rates + 6 * (k + 1), phi, s, dt, dst,
                              stored_rate);
            src = dst;
            if (COV && has_cov) blended_covariance(h, k, s, dst, cov);
        } else {
            const double *a = P + 16 * k;
            double phi[3];
            interval_data(h, k, a, phi);
            double *dst = h.inverted ? tmp : buf;
            slerp(a, a + 16, phi, s, dst);
            src = dst;
            if (RATE) {
                // w = C_a phi / dt, v = step / dt, eta = (v - w x pos, w)
                double w[3], v[3];
                for (int i = 0; i < 3; ++i) {
                    w[i] = (a[4 * i] * phi[0] + a[4 * i + 1] * phi[1] + a[4 * i + 2] * phi[2]) /
                           dt;
                    v[i] = (a[16 + 4 * i + 3] - a[4 * i + 3]) / dt;
                }
                const double px = dst[3], py = dst[7], pz = dst[11];
                stored_rate[0] = v[0] - (w[1] * pz - w[2] * py);
                stored_rate[1] = v[1] - (w[2] * px - w[0] * pz);
                stored_rate[2] = v[2] - (w[0] * py - w[1] * px);
                stored_rate[3] = w[0]; stored_rate[4] = w[1]; stored_rate[5] = w[2];
            }
            // linear in covariance, as gsv's _blend: cov[k] + s (cov[k + 1] - cov[k]), or in
            // the pose errors
            if (COV && has_cov) blended_covariance(h, k, s, dst, cov);
        }
    }
    if (!h.inverted) {
        if (RATE) std::memcpy(eta, stored_rate, sizeof stored_rate);
        return src;
    }
    if (RATE) rate_of_inverse(src, stored_rate, eta);
    inverse(src, buf);
    return buf;
}

// C (3x3) and D = t^ C of a transform p: Ad(p) = [[C, D], [0, C]].
inline void ad_blocks(const double *p, double c[9], double d[9]) {
    const double tx = p[3], ty = p[7], tz = p[11];
    for (int r = 0; r < 3; ++r) {
        for (int q = 0; q < 3; ++q) c[3 * r + q] = p[4 * r + q];
    }
    for (int q = 0; q < 3; ++q) {  // D[:, q] = t x C[:, q]
        const double c0 = c[q], c1 = c[3 + q], c2 = c[6 + q];
        d[q] = ty * c2 - tz * c1;
        d[3 + q] = tz * c0 - tx * c2;
        d[6 + q] = tx * c1 - ty * c0;
    }
}

// out (3x3, row stride lo) (+)= a (3x3, stride la) b (3x3, stride lb), or a b^T (BT).
template <bool BT, bool ADD>
inline void mul3(const double *a, int la, const double *b, int lb, double *out, int lo) {
    for (int r = 0; r < 3; ++r) {
        for (int q = 0; q < 3; ++q) {
            double x;
            if (BT) {
                x = a[la * r] * b[lb * q] + a[la * r + 1] * b[lb * q + 1] +
                    a[la * r + 2] * b[lb * q + 2];
            } else {
                x = a[la * r] * b[q] + a[la * r + 1] * b[lb + q] + a[la * r + 2] * b[2 * lb + q];
            }
            if (ADD) out[lo * r + q] += x; else out[lo * r + q] = x;
        }
    }
}

// The 6x6 Ad = [[C, D], [0, C]] (row-major) from its blocks; transposed with T.
template <bool T>
inline void ad_full(const double *c, const double *d, double a[36]) {
    for (int r = 0; r < 3; ++r) {
        for (int q = 0; q < 3; ++q) {
            const int rq = T ? 3 * q + r : 3 * r + q;
            a[6 * r + q] = c[rq];
            a[6 * (r + 3) + q + 3] = c[rq];
            a[6 * (T ? r + 3 : r) + (T ? q : q + 3)] = d[rq];
            a[6 * (T ? r : r + 3) + (T ? q + 3 : q)] = 0.0;
        }
    }
}

// y = Ad(p_i) m Ad(p_j)^T for 6x6 m (rows as axpy updates of 6 contiguous numbers, which the
// compiler vectorizes with the baseline SSE2).
inline void ad_sandwich(const double *ci, const double *di, const double *m, const double *cj,
                        const double *dj, double y[36]) {
    double a[36], bt[36], x[36];
    ad_full<false>(ci, di, a);
    ad_full<true>(cj, dj, bt);
    for (int r = 0; r < 6; ++r) {
        double row[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
        for (int q = 0; q < 6; ++q) {
            const double f = a[6 * r + q];
            for (int c = 0; c < 6; ++c) row[c] += f * m[6 * q + c];
        }
        for (int c = 0; c < 6; ++c) x[6 * r + c] = row[c];
    }
    for (int r = 0; r < 6; ++r) {
        double row[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
        for (int q = 0; q < 6; ++q) {
            const double f = x[6 * r + q];
            for (int c = 0; c < 6; ++c) row[c] += f * bt[6 * q + c];
        }
        for (int c = 0; c < 6; ++c) y[6 * r + c] = row[c];
    }
}

// Per-hop Jacobians of one evaluation, J_k = sign_k Ad(Q_k), as (C, D, sign) (on the stack for
// paths of up to 32 hops).
class Jacobians {
public:
    explicit Jacobians(size_t nh) : p_(small_) {
        if (nh > 32) {
            big_.resize(19 * nh);
            p_ = big_.data();
        }
    }
    double *c(size_t k) { return p_ + 19 * k; }
    double *d(size_t k) { return p_ + 19 * k + 9; }
    double &sign(size_t k) { return p_[19 * k + 18]; }

private:
    double small_[19 * 32];
    std::vector<double> big_;
    double *p_;
};

// The path's value at t into out[16]; with kRate its rate into extra[6] (the sum of the hops'
// rates, each transported by the product of the hops before it, gsv's path_rate); with kCov
// its first-order covariance into extra[36] (J Sigma_joint J^T with J_i = +Ad(P_{i-1}) for a
// forward hop and -Ad(P_i) for an inverted one, the hops' covariances and the dependencies'
// cross blocks, then symmetrized, gsv's derive covariance). False when some hop does not cover
// t. (hints: one interval hint per hop, in [0, n - 2] of its hop.)
template <int MODE>
inline bool path_value(const PathView &pv, double t, double *out, int64_t *hints,
                       double *extra) {
    constexpr bool RATE = MODE == kRate;
    constexpr bool COV = MODE == kCov;
    const Hop *hops = pv.hops;
    const size_t nh = pv.nh;
    if (!locate_all(hops, nh, t, hints)) return false;
    double acc[16], nxt[16], buf[16], tmp[16], eta[6], total[36], hcov[36];
    static const double eye[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
    Jacobians jac(COV ? nh : 0);
    if (COV) std::fill(total, total + 36, 0.0);
    for (size_t k = 0; k < nh; ++k) {
        bool has_cov = false;
        const double *v = hop_value<MODE>(hops[k], t, buf, tmp, hints[k], k ? eta : total, hcov,
                                          has_cov);
        if (RATE && k) add_transported(acc, eta, total);
        if (COV && !hops[k].inverted) {  // +Ad(P_{k-1})
            ad_blocks(k ? acc : eye, jac.c(k), jac.d(k));
            jac.sign(k) = 1.0;
        }
        if (k) {
            compose(acc, v, nxt);
            std::memcpy(acc, nxt, sizeof acc);
        } else {
            std::memcpy(acc, v, sizeof acc);
        }
        if (COV) {
            if (hops[k].inverted) {  // -Ad(P_k)
                ad_blocks(acc, jac.c(k), jac.d(k));
                jac.sign(k) = -1.0;
            }
            if (has_cov) {  // J Sigma J^T (the signs cancel)
                double y[36];
                ad_sandwich(jac.c(k), jac.d(k), hcov, jac.c(k), jac.d(k), y);
                for (int q = 0; q < 36; ++q) total[q] += y[q];
            }
        }
    }
    // a non-finite result (an overflow of finite inputs) is not the kernel's to report: "not
    // covered" sends the caller to the Python path, which raises gsv's NonFiniteError
    if (!std::isfinite(acc[3] + acc[7] + acc[11])) return false;
    std::memcpy(out, acc, sizeof acc);
    if (RATE) std::memcpy(extra, total, 6 * sizeof(double));
    if (COV) {
        for (size_t d = 0; d < pv.nd; ++d) {
            const Dep &dep = pv.deps[d];
            const size_t i = static_cast<size_t>(dep.i), j = static_cast<size_t>(dep.j);
            double term[36];
            ad_sandwich(jac.c(i), jac.d(i), dep.c, jac.c(j), jac.d(j), term);
            const double sg = jac.sign(i) * jac.sign(j);
            for (int r = 0; r < 6; ++r) {
                for (int c = 0; c < 6; ++c) {
                    total[6 * r + c] += sg * (term[6 * r + c] + term[6 * c + r]);
                }
            }
        }
        double sum = 0.0;
        for (int r = 0; r < 6; ++r) {
            for (int c = 0; c < 6; ++c) {
                extra[6 * r + c] = 0.5 * (total[6 * r + c] + total[6 * c + r]);
                sum += extra[6 * r + c];
            }
        }
        if (!std::isfinite(sum)) return false;
    }
    return true;
}

// Times ts[i * stride] for i in [b, e) into out (and the extras); false if any is not covered
// (its rows NaN).
template <int MODE>
bool path_values(const PathView &pv, const double *ts, int64_t stride, size_t b, size_t e,
                 double *out, double *extras) {
    constexpr double nan = std::numeric_limits<double>::quiet_NaN();
    constexpr size_t nx = extra_size(MODE);
    bool all = true;
    Hints hints(pv.nh);
    for (size_t i = b; i < e; ++i) {
        double *o = out + 16 * i;
        double *x = nx ? extras + nx * i : nullptr;
        if (!path_value<MODE>(pv, ts[static_cast<int64_t>(i) * stride], o, hints.data(), x)) {
            all = false;
            std::fill(o, o + 16, nan);
            if (nx) std::fill(x, x + nx, nan);
        }
    }
    return all;
}

// Below this many hop evaluations (times x hops) a batch runs on one thread: starting a second
// thread costs more than it saves. Measured (benchmarks/kernel.py, 10-hop chain, 2-core VM):
// two threads break even at ~100 times (1000 hop evaluations) when the other core is idle and
// at 200-400 times when it is busy with other work; 4000 is past both.
constexpr size_t kThreadWork = 4000;

nb::object readonly_array(int nd, npy_intp *dims, double **data) {
    PyObject *arr = PyArray_SimpleNew(nd, dims, NPY_DOUBLE);
    if (arr == nullptr) throw nb::python_error();
    PyArray_CLEARFLAGS(reinterpret_cast<PyArrayObject *>(arr), NPY_ARRAY_WRITEABLE);
    *data = static_cast<double *>(PyArray_DATA(reinterpret_cast<PyArrayObject *>(arr)));
    return nb::steal(arr);
}

std::string shape_str(const Array &a) {
    std::string s = "(";
    for (size_t i = 0; i < a.ndim(); ++i) {
        if (i) s += ", ";
        s += std::to_string(a.shape(i));
    }
    if (a.ndim() == 1) s += ",";
    return s + ")";
}

void check_float64(const Array &a, const char *what) {
    if (a.dtype() != nb::dtype<double>()) {
        throw nb::type_error((std::string(what) + " must be a float64 array; got dtype code " +
                              std::to_string(a.dtype().code) + " with " +
                              std::to_string(a.dtype().bits) + " bits").c_str());
    }
}

bool c_contiguous(const Array &a) {
    int64_t expect = 1;
    for (size_t i = a.ndim(); i-- > 0;) {
        if (a.shape(i) != 1 && a.stride(i) != expect) return false;
        expect *= static_cast<int64_t>(a.shape(i));
    }
    return true;
}

// A small array of exactly the given shape (rows, cols; cols 0: 1-D of rows) copied into out,
// whatever its strides; a specific error otherwise.
void read_fixed(const Array &a, const char *what, size_t rows, size_t cols, double *out) {
    check_float64(a, what);
    const bool ok = cols == 0 ? (a.ndim() == 1 && a.shape(0) == rows)
                              : (a.ndim() == 2 && a.shape(0) == rows && a.shape(1) == cols);
    if (!ok) {
        const std::string want = cols == 0 ? "(" + std::to_string(rows) + ",)"
                                           : "(" + std::to_string(rows) + ", " +
                                                 std::to_string(cols) + ")";
        throw nb::value_error((std::string(what) + " must have shape " + want + "; got " +
                               shape_str(a)).c_str());
    }
    const double *d = static_cast<const double *>(a.data());
    if (cols == 0) {
        for (size_t i = 0; i < rows; ++i) out[i] = d[static_cast<int64_t>(i) * a.stride(0)];
        return;
    }
    for (size_t i = 0; i < rows; ++i) {
        for (size_t j = 0; j < cols; ++j) {
            out[cols * i + j] = d[static_cast<int64_t>(i) * a.stride(0) +
                                  static_cast<int64_t>(j) * a.stride(1)];
        }
    }
}

// Series coefficients of shape (records, n, 3) (or (n, 3) with records 0), any strides, at
// least one record (when 3-D) and one coefficient: their count and strides (in doubles).
void check_series(const Array &a, const char *what, bool records, int64_t strides[3]) {
    check_float64(a, what);
    const size_t nd = records ? 3 : 2;
    if (a.ndim() != nd || a.shape(nd - 1) != 3 || a.shape(nd - 2) < 1 ||
        (records && a.shape(0) < 1)) {
        throw nb::value_error((std::string(what) + " must have shape " +
                               (records ? "(records, n, 3)" : "(n, 3)") +
                               " with n >= 1" + (records ? " and records >= 1" : "") +
                               "; got " + shape_str(a)).c_str());
    }
    strides[0] = records ? a.stride(0) : 0;
    strides[1] = a.stride(nd - 2);
    strides[2] = a.stride(nd - 1);
}

class TransformPath {
public:
    explicit TransformPath(int64_t n_hops) {
        if (n_hops < 1) {
            throw nb::value_error(("TransformPath: n_hops must be a positive integer (how many "
                                   "hops the path has); got " + std::to_string(n_hops)).c_str());
        }
        hops_.resize(static_cast<size_t>(n_hops));
        owners_.resize(4 * static_cast<size_t>(n_hops));
        caches_.resize(static_cast<size_t>(n_hops));
        // (asked once per process: hardware_concurrency reads the system's CPU list, ~10 µs)
        static const bool two_cores = std::thread::hardware_concurrency() >= 2;
        two_cores_ = two_cores;
    }

    int64_t n_hops() const { return static_cast<int64_t>(hops_.size()); }

    bool bound() const { return unbound_ == 0; }

    void set_constant(int64_t k, const Array &matrix, bool inverted,
                      const std::optional<Array> &rate, const std::optional<Array> &cov) {
        size_t at = check_hop(k, "set_constant");
        double r[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
        if (rate) read_fixed(*rate, "set_constant: rate", 6, 0, r);
        Hop h;
        read_covariance(h, cov, "set_constant: cov");
        double m[16];
        read_fixed(matrix, "set_constant: matrix", 4, 4, m);
        h.kind = kConstant;
        h.inverted = inverted;
        if (inverted) {
            inverse(m, h.m);
            rate_of_inverse(m, r, h.crate);
        } else {
            std::memcpy(h.m, m, sizeof m);
            std::memcpy(h.crate, r, sizeof r);
        }
        install(at, h, Array(), Array(), Array(), Array());
        caches_[at].reset();
    }

    void set_sampled(int64_t k, const Array &times, const Array &params, int64_t lo, int64_t hi,
                     int interpolation, bool inverted, const std::optional<Array> &rates,
                     const std::optional<Array> &covs) {
        size_t at = check_hop(k, "set_sampled");
        check_float64(times, "set_sampled: times");
        check_float64(params, "set_sampled: params");
        if (times.ndim() != 1 || !c_contiguous(times)) {
            throw nb::value_error(("set_sampled: times must be a C-contiguous 1-D array (cap,); "
                                   "got shape " + shape_str(times) +
                                   (times.ndim() == 1 ? " with a stride" : "")).c_str());
        }
        if (params.ndim() != 3 || params.shape(1) != 4 || params.shape(2) != 4 ||
            !c_contiguous(params)) {
            throw nb::value_error(("set_sampled: params must be a C-contiguous (cap, 4, 4) "
                                   "array; got shape " + shape_str(params) +
                                   (params.ndim() == 3 ? " (or it is not contiguous)" : ""))
                                      .c_str());
        }
        const int64_t cap = static_cast<int64_t>(times.shape(0));
        if (static_cast<int64_t>(params.shape(0)) != cap) {
            throw nb::value_error(("set_sampled: times and params must hold the same number of "
                                   "samples; got " + shape_str(times) + " and " +
                                   shape_str(params)).c_str());
        }
        if (rates) {
            check_float64(*rates, "set_sampled: rates");
            if (rates->ndim() != 2 || static_cast<int64_t>(rates->shape(0)) != cap ||
                rates->shape(1) != 6 || !c_contiguous(*rates)) {
                throw nb::value_error(("set_sampled: rates must be a C-contiguous (cap, 6) "
                                       "array with cap = " + std::to_string(cap) +
                                       "; got shape " + shape_str(*rates)).c_str());
            }
        }
        if (covs) {
            check_float64(*covs, "set_sampled: covs");
            if (covs->ndim() != 3 || static_cast<int64_t>(covs->shape(0)) != cap ||
                covs->shape(1) != 6 || covs->shape(2) != 6 || !c_contiguous(*covs)) {
                throw nb::value_error(("set_sampled: covs must be a C-contiguous (cap, 6, 6) "
                                       "array with cap = " + std::to_string(cap) +
                                       "; got shape " + shape_str(*covs)).c_str());
            }
        }
        if (lo < 0 || hi < lo || hi > cap) {
            throw nb::value_error(("set_sampled: need 0 <= lo <= hi <= " + std::to_string(cap) +
                                   " (the arrays' length); got lo=" + std::to_string(lo) +
                                   ", hi=" + std::to_string(hi)).c_str());
        }
        const bool pose_cov = (interpolation & kPoseCovariance) != 0;
        interpolation &= ~kPoseCovariance;
        if (interpolation != kLinear && interpolation != kHold && interpolation != kHermite) {
            throw nb::value_error(("set_sampled: interpolation must be 0 (linear), 1 (hold) or "
                                   "2 (hermite), optionally | 8 (POSE_COVARIANCE); got " +
                                   std::to_string(interpolation)).c_str());
        }
        if (interpolation == kHermite && !rates) {
            throw nb::value_error("set_sampled: hermite interpolation (2) needs the samples' "
                                  "rates (rates=, (cap, 6)); got none");
        }
        Hop h;
        h.kind = kSampled;
        h.interp = interpolation;
        h.pose_cov = pose_cov;
        h.inverted = inverted;
        h.times0 = static_cast<const double *>(times.data());
        h.params0 = static_cast<const double *>(params.data());
        if (rates) h.rates0 = static_cast<const double *>(rates->data());
        if (covs) h.covs0 = static_cast<const double *>(covs->data());
        h.cap = cap;
        // the same arrays as before (the buffer appended or dropped samples): keep the cache
        std::shared_ptr<IntervalCache> &cache = caches_[at];
        if (!cache || cache->base != h.params0 || cache->cap != cap) {
            cache = interval_caches().get(h.params0, cap);
        }
        h.phi0 = cache->phi();
        h.ready0 = cache->ready();
        point(h, lo, hi);
        install(at, h, times, params, rates ? *rates : Array(), covs ? *covs : Array());
    }

    // Chebyshev records (gsv's ChebyshevTimeline): record r covers [init + r intlen,
    // init + (r + 1) intlen]; coefficients (records, n, 3) and optional velocity coefficients
    // (records, nv, 3), any strides (a memory-mapped file's layout), kept by reference; the
    // translation x scale with the fixed rotation; answers in [start, end]
    void set_chebyshev(int64_t k, const Array &coefficients,
                       const std::optional<Array> &velocity_coefficients, double init,
                       double intlen, double scale, const Array &rotation, double start,
                       double end, bool inverted, const std::optional<Array> &cov) {
        size_t at = check_hop(k, "set_chebyshev");
        Hop h;
        check_series(coefficients, "set_chebyshev: coefficients", true, h.cs);
        h.nrec = static_cast<int64_t>(coefficients.shape(0));
        h.ncoef = static_cast<int64_t>(coefficients.shape(1));
        if (velocity_coefficients) {
            check_series(*velocity_coefficients, "set_chebyshev: velocity_coefficients", true,
                         h.vs);
            if (static_cast<int64_t>(velocity_coefficients->shape(0)) != h.nrec) {
                throw nb::value_error(("set_chebyshev: velocity_coefficients must have " +
                                       std::to_string(h.nrec) + " records, as coefficients; "
                                       "got " + shape_str(*velocity_coefficients)).c_str());
            }
            h.nvcoef = static_cast<int64_t>(velocity_coefficients->shape(1));
            h.vcoef = static_cast<const double *>(velocity_coefficients->data());
        }
        if (!(intlen > 0.0) || !std::isfinite(intlen) || !std::isfinite(init) ||
            !std::isfinite(scale)) {
            throw nb::value_error(("set_chebyshev: need finite init and scale and intlen > 0; "
                                   "got init=" + std::to_string(init) + ", intlen=" +
                                   std::to_string(intlen) + ", scale=" +
                                   std::to_string(scale)).c_str());
        }
        h.coef = static_cast<const double *>(coefficients.data());
        h.init = init;
        h.intlen = intlen;
        h.scale = scale;
        read_fixed(rotation, "set_chebyshev: rotation", 3, 3, h.rot);
        finish_analytic(at, h, kChebyshev, start, end, inverted, cov, "set_chebyshev", coefficients,
                        velocity_coefficients ? *velocity_coefficients : Array());
    }

    // x(t) = sum_k coefficients[k] (t - epoch)^k (gsv's PolynomialTimeline) with the fixed
    // rotation; coefficients (n, 3), kept by reference; answers in [start, end]
    void set_polynomial(int64_t k, const Array &coefficients, double epoch,
                        const Array &rotation, double start, double end, bool inverted,
                        const std::optional<Array> &cov) {
        size_t at = check_hop(k, "set_polynomial");
        Hop h;
        check_series(coefficients, "set_polynomial: coefficients", false, h.cs);
        h.ncoef = static_cast<int64_t>(coefficients.shape(0));
        h.coef = static_cast<const double *>(coefficients.data());
        h.epoch = epoch;
        read_fixed(rotation, "set_polynomial: rotation", 3, 3, h.rot);
        finish_analytic(at, h, kPolynomial, start, end, inverted, cov, "set_polynomial",
                        coefficients, Array());
    }

    // rotation Exp(w (t - epoch)) C0 with a fixed translation (gsv's ConstantRateRotation);
    // answers in [start, end]
    void set_spin(int64_t k, const Array &rotation_at_epoch, const Array &angular_velocity,
                  double epoch, const Array &translation, double start, double end,
                  bool inverted, const std::optional<Array> &cov) {
        size_t at = check_hop(k, "set_spin");
        Hop h;
        read_fixed(rotation_at_epoch, "set_spin: rotation_at_epoch", 3, 3, h.rot);
        read_fixed(angular_velocity, "set_spin: angular_velocity", 3, 0, h.w);
        read_fixed(translation, "set_spin: translation", 3, 0, h.trans);
        h.epoch = epoch;
        finish_analytic(at, h, kSpin, start, end, inverted, cov, "set_spin", Array(), Array());
    }

    // the samples [lo, hi) of the arrays hop k is bound to (the buffer appended in place or its
    // window dropped samples): no array changes hands, so this is the cheap re-binding
    void set_range(int64_t k, int64_t lo, int64_t hi) {
        size_t at = check_hop(k, "set_range");
        Hop &h = hops_[at];
        if (h.kind != kSampled) {
            throw nb::value_error(("set_range: hop " + std::to_string(k) + " is not bound to "
                                   "samples (call set_sampled first)").c_str());
        }
        if (lo < 0 || hi < lo || hi > h.cap) {
            throw nb::value_error(("set_range: need 0 <= lo <= hi <= " + std::to_string(h.cap) +
                                   " (the arrays' length); got lo=" + std::to_string(lo) +
                                   ", hi=" + std::to_string(hi)).c_str());
        }
        point(h, lo, hi);
    }

    nb::object evaluate(double t) const {
        require_bound("evaluate");
        double out[16];
        Hints hints(hops_.size());
        if (!path_value<kValueOnly>(view(), t, out, hints.data(), nullptr)) return nb::none();
        npy_intp dims[2] = {4, 4};
        double *data;
        nb::object arr = readonly_array(2, dims, &data);
        std::memcpy(data, out, sizeof out);
        return arr;
    }

    // The epoch cell this path follows: an int64 array of one element (gsv's sample epoch,
    // written by Python under the GIL whenever a sample buffer publishes), kept alive here.
    void watch(nb::object cell) {
        Array a = nb::cast<Array>(cell);
        if (a.dtype() != nb::dtype<int64_t>() || a.ndim() != 1 || a.shape(0) != 1) {
            throw nb::type_error(("watch: the epoch cell must be an int64 buffer of one "
                                  "element; got shape " + shape_str(a)).c_str());
        }
        watch_owner_ = cell;
        watch_array_ = a;
        watch_ = static_cast<const int64_t *>(a.data());
    }

    // the epoch the bindings are current for (set after following every hop's buffer)
    void set_epoch(int64_t epoch) { bound_epoch_ = epoch; }

    // The fast lane's one call at one time: False when the watched epoch moved since
    // set_epoch (some buffer published: follow, then ask again); None when some hop does not
    // cover t; else the (4, 4) value, or (value, covariance (6, 6)) when some hop has a
    // covariance or the path has dependencies. Runs holding the GIL, so it reads the bindings
    // of one moment.
    nb::object query(double t) const {
        if (watch_ == nullptr || *watch_ != bound_epoch_) return nb::bool_(false);
        return evaluate_any(t);
    }

    // query without the epoch check (the caller has just followed the buffers)
    nb::object evaluate_any(double t) const {
        require_bound("evaluate_any");
        if (with_cov_ || !deps_.empty()) return one<kCov>(t, "evaluate_any");
        return evaluate(t);
    }

    nb::object evaluate_rate(double t) const { return one<kRate>(t, "evaluate_rate"); }

    nb::object evaluate_cov(double t) const { return one<kCov>(t, "evaluate_cov"); }

    // dependencies: index (P, 2) hop pairs i < j, blocks (P, 6, 6) E[xi_i xi_j^T] (replaces
    // the previous ones)
    void set_dependencies(const Array &index, const Array &blocks) {
        if (index.dtype() != nb::dtype<int64_t>()) {
            throw nb::type_error("set_dependencies: index must be an int64 array (P, 2)");
        }
        check_float64(blocks, "set_dependencies: blocks");
        const size_t np_ = index.ndim() == 2 ? index.shape(0) : 0;
        if (index.ndim() != 2 || index.shape(1) != 2) {
            throw nb::value_error(("set_dependencies: index must have shape (P, 2); got " +
                                   shape_str(index)).c_str());
        }
        if (blocks.ndim() != 3 || blocks.shape(0) != np_ || blocks.shape(1) != 6 ||
            blocks.shape(2) != 6) {
            throw nb::value_error(("set_dependencies: blocks must have shape (P, 6, 6) with P = " +
                                   std::to_string(np_) + "; got " + shape_str(blocks)).c_str());
        }
        const int64_t nh = static_cast<int64_t>(hops_.size());
        const int64_t *ix = static_cast<const int64_t *>(index.data());
        const double *bl = static_cast<const double *>(blocks.data());
        std::vector<Dep> deps(np_);
        for (size_t d = 0; d < np_; ++d) {
            const int64_t i = ix[d * index.stride(0)], j = ix[d * index.stride(0) + index.stride(1)];
            if (!(0 <= i && i < j && j < nh)) {
                throw nb::value_error(("set_dependencies: pair " + std::to_string(d) +
                                       " must be hop indices 0 <= i < j < " +
                                       std::to_string(nh) + "; got (" + std::to_string(i) +
                                       ", " + std::to_string(j) + ")").c_str());
            }
            deps[d].i = i;
            deps[d].j = j;
            for (int r = 0; r < 6; ++r) {
                for (int c = 0; c < 6; ++c) {
                    deps[d].c[6 * r + c] = bl[d * blocks.stride(0) + r * blocks.stride(1) +
                                              c * blocks.stride(2)];
                }
            }
        }
        deps_ = std::move(deps);
    }

    // evaluate through nanobind's own ndarray return (kept to measure it against the numpy C
    // API in benchmarks/kernel.py)
    nb::object evaluate_nb(double t) const {
        require_bound("evaluate");
        double out[16];
        Hints hints(hops_.size());
        if (!path_value<kValueOnly>(view(), t, out, hints.data(), nullptr)) return nb::none();
        double *data = new double[16];
        std::memcpy(data, out, sizeof out);
        nb::capsule owner(data, [](void *p) noexcept { delete[] static_cast<double *>(p); });
        return nb::cast(nb::ndarray<nb::numpy, const double, nb::shape<4, 4>>(data, {4, 4}, owner));
    }

    nb::tuple evaluate_many(const Array &t, int threads) const {
        return many<kValueOnly>(t, threads, "evaluate_many");
    }

    nb::tuple evaluate_many_rate(const Array &t, int threads) const {
        return many<kRate>(t, threads, "evaluate_many_rate");
    }

    nb::tuple evaluate_many_cov(const Array &t, int threads) const {
        return many<kCov>(t, threads, "evaluate_many_cov");
    }

private:
    PathView view() const { return PathView{hops_.data(), hops_.size(), deps_.data(), deps_.size()}; }

    template <int MODE>
    nb::object one(double t, const char *what) const {
        require_bound(what);
        constexpr size_t nx = extra_size(MODE);
        double out[16], extra[36];
        Hints hints(hops_.size());
        if (!path_value<MODE>(view(), t, out, hints.data(), extra)) return nb::none();
        npy_intp dims[2] = {4, 4};
        npy_intp xdims[2] = {6, 6};
        double *data, *xdata;
        nb::object arr = readonly_array(2, dims, &data);
        nb::object xarr = readonly_array(nx == 6 ? 1 : 2, xdims, &xdata);
        std::memcpy(data, out, sizeof out);
        std::memcpy(xdata, extra, nx * sizeof(double));
        return nb::make_tuple(arr, xarr);
    }

    template <int MODE>
    nb::tuple many(const Array &t, int threads, const char *what) const {
        constexpr size_t nx = extra_size(MODE);
        require_bound(what);
        check_float64(t, (std::string(what) + ": t").c_str());
        if (t.ndim() != 1) {
            throw nb::value_error((std::string(what) + ": t must be a 1-D array of times (M,); "
                                   "got shape " + shape_str(t)).c_str());
        }
        if (threads < 0 || threads > 2) {
            throw nb::value_error((std::string(what) + ": threads must be 0 (choose), 1 or 2; "
                                   "got " + std::to_string(threads)).c_str());
        }
        const size_t m = t.shape(0);
        const double *ts = static_cast<const double *>(t.data());
        const int64_t stride = m ? t.stride(0) : 1;
        npy_intp dims[3] = {static_cast<npy_intp>(m), 4, 4};
        npy_intp xdims[3] = {dims[0], 6, 6};
        double *data, *xdata = nullptr;
        nb::object arr = readonly_array(3, dims, &data);
        nb::object xarr;
        if (nx) xarr = readonly_array(nx == 6 ? 2 : 3, xdims, &xdata);
        // this call's own copy of the hops, dependencies and their arrays' owners: a set_* on
        // another thread while the GIL is released changes none of them
        std::vector<Hop> hops = hops_;
        std::vector<Dep> deps = deps_;
        std::vector<Array> owners = owners_;
        std::vector<std::shared_ptr<IntervalCache>> caches = caches_;
        const PathView pv{hops.data(), hops.size(), deps.data(), deps.size()};
        int use = threads;
        if (use == 0) use = (m * hops.size() >= kThreadWork && m >= 2 && two_cores_) ? 2 : 1;
        bool covered;
        {
            nb::gil_scoped_release release;
            if (use == 2 && m >= 2) {
                const size_t mid = m / 2;
                bool second = true;
                std::thread worker([&] {
                    second = path_values<MODE>(pv, ts, stride, mid, m, data, xdata);
                });
                const bool first = path_values<MODE>(pv, ts, stride, 0, mid, data, xdata);
                worker.join();
                covered = first && second;
            } else {
                covered = path_values<MODE>(pv, ts, stride, 0, m, data, xdata);
            }
        }
        if (nx) return nb::make_tuple(arr, xarr, covered);
        return nb::make_tuple(arr, covered);
    }

    size_t check_hop(int64_t k, const char *what) const {
        const int64_t n = static_cast<int64_t>(hops_.size());
        if (k < 0 || k >= n) {
            throw nb::value_error((std::string(what) + ": k must be a hop index in [0, " +
                                   std::to_string(n) + "); got " + std::to_string(k)).c_str());
        }
        return static_cast<size_t>(k);
    }

    void require_bound(const char *what) const {
        if (unbound_ != 0) {
            throw nb::value_error((std::string(what) + ": " + std::to_string(unbound_) +
                                   " of the path's " + std::to_string(hops_.size()) +
                                   " hops are not bound yet (call set_constant or set_sampled "
                                   "for each)").c_str());
        }
    }

    static void read_covariance(Hop &h, const std::optional<Array> &cov, const char *what) {
        h.has_ccov = cov.has_value();
        if (cov) read_fixed(*cov, what, 6, 6, h.ccov);
    }

    void finish_analytic(size_t at, Hop &h, int kind, double start, double end, bool inverted,
                         const std::optional<Array> &cov, const char *what, const Array &keep0,
                         const Array &keep1) {
        if (std::isnan(start) || std::isnan(end) || !(start <= end)) {
            throw nb::value_error((std::string(what) + ": need a window start <= end (not NaN); "
                                   "got [" + std::to_string(start) + ", " +
                                   std::to_string(end) + "]").c_str());
        }
        read_covariance(h, cov, (std::string(what) + ": cov").c_str());
        h.kind = kind;
        h.inverted = inverted;
        h.t_lo = start;
        h.t_hi = end;
        install(at, h, keep0, keep1, Array(), Array());
        caches_[at].reset();
    }

    void install(size_t at, const Hop &h, const Array &times, const Array &params,
                 const Array &rates, const Array &covs) {
        if (hops_[at].kind == kUnset) --unbound_;
        hops_[at] = h;
        with_cov_ = false;
        for (const Hop &x : hops_) with_cov_ = with_cov_ || x.has_ccov || x.covs0 != nullptr;
        owners_[4 * at] = times;
        owners_[4 * at + 1] = params;
        owners_[4 * at + 2] = rates;
        owners_[4 * at + 3] = covs;
    }

    std::vector<Hop> hops_;
    std::vector<Array> owners_;  // per hop: times, params, rates, covs (kept alive)
    std::vector<std::shared_ptr<IntervalCache>> caches_;  // per sampled hop
    std::vector<Dep> deps_;
    size_t unbound_ = 0;
    bool two_cores_ = false;
    bool with_cov_ = false;  // some hop has a covariance
    nb::object watch_owner_;
    Array watch_array_;
    const int64_t *watch_ = nullptr;
    int64_t bound_epoch_ = -1;

public:
    void init_unbound() { unbound_ = hops_.size(); }
};

}  // namespace

NB_MODULE(_core, m) {
    if (_import_array() < 0) throw nb::python_error();
    m.doc() = "gsv's compiled kernel: time-varying Transform paths (see gsv/_core.pyi).";
    m.attr("LINEAR") = static_cast<int>(kLinear);
    m.attr("HOLD") = static_cast<int>(kHold);
    m.attr("HERMITE") = static_cast<int>(kHermite);
    m.attr("POSE_COVARIANCE") = kPoseCovariance;
    m.attr("THREAD_WORK") = kThreadWork;

    nb::class_<TransformPath>(m, "TransformPath",
                              "A path of Transform hops, bound once and evaluated many times.")
        .def("__init__",
             [](TransformPath *self, int64_t n_hops) {
                 new (self) TransformPath(n_hops);
                 self->init_unbound();
             },
             nb::arg("n_hops"))
        .def_prop_ro("n_hops", &TransformPath::n_hops)
        .def_prop_ro("bound", &TransformPath::bound)
        .def("set_constant", &TransformPath::set_constant, nb::arg("k"),
             nb::arg("matrix").noconvert(), nb::arg("inverted"),
             nb::arg("rate").noconvert() = nb::none(), nb::arg("cov").noconvert() = nb::none())
        .def("set_sampled", &TransformPath::set_sampled, nb::arg("k"),
             nb::arg("times").noconvert(), nb::arg("params").noconvert(), nb::arg("lo"),
             nb::arg("hi"), nb::arg("interpolation"), nb::arg("inverted"),
             nb::arg("rates").noconvert() = nb::none(),
             nb::arg("covs").noconvert() = nb::none())
        .def("set_chebyshev", &TransformPath::set_chebyshev, nb::arg("k"),
             nb::arg("coefficients").noconvert(), nb::arg("velocity_coefficients").noconvert(),
             nb::arg("init"), nb::arg("intlen"), nb::arg("scale"),
             nb::arg("rotation").noconvert(), nb::arg("start"), nb::arg("end"),
             nb::arg("inverted"), nb::arg("cov").noconvert() = nb::none())
        .def("set_polynomial", &TransformPath::set_polynomial, nb::arg("k"),
             nb::arg("coefficients").noconvert(), nb::arg("epoch"),
             nb::arg("rotation").noconvert(), nb::arg("start"), nb::arg("end"),
             nb::arg("inverted"), nb::arg("cov").noconvert() = nb::none())
        .def("set_spin", &TransformPath::set_spin, nb::arg("k"),
             nb::arg("rotation_at_epoch").noconvert(), nb::arg("angular_velocity").noconvert(),
             nb::arg("epoch"), nb::arg("translation").noconvert(), nb::arg("start"),
             nb::arg("end"), nb::arg("inverted"), nb::arg("cov").noconvert() = nb::none())
        .def("set_range", &TransformPath::set_range, nb::arg("k"), nb::arg("lo"), nb::arg("hi"))
        .def("set_dependencies", &TransformPath::set_dependencies, nb::arg("index").noconvert(),
             nb::arg("blocks").noconvert())
        .def("watch", &TransformPath::watch, nb::arg("cell"))
        .def("set_epoch", &TransformPath::set_epoch, nb::arg("epoch"))
        .def("query", &TransformPath::query, nb::arg("t"))
        .def("evaluate_any", &TransformPath::evaluate_any, nb::arg("t"))
        .def("evaluate", &TransformPath::evaluate, nb::arg("t"))
        .def("evaluate_rate", &TransformPath::evaluate_rate, nb::arg("t"))
        .def("evaluate_cov", &TransformPath::evaluate_cov, nb::arg("t"))
        .def("_evaluate_nb", &TransformPath::evaluate_nb, nb::arg("t"))
        .def("evaluate_many", &TransformPath::evaluate_many, nb::arg("t").noconvert(),
             nb::arg("threads") = 0)
        .def("evaluate_many_rate", &TransformPath::evaluate_many_rate, nb::arg("t").noconvert(),
             nb::arg("threads") = 0)
        .def("evaluate_many_cov", &TransformPath::evaluate_many_cov, nb::arg("t").noconvert(),
             nb::arg("threads") = 0);
}
