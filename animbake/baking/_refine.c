/* Compiled key selection: LINEAR (Ramer-Douglas-Peucker), the kernel of
 * animbake.baking.keys.refine_linear(tr), and CUBICSPLINE (longest
 * least-squares Hermite segments, keys.refine_cubic; see "CUBICSPLINE" below).
 *
 * For every track r in [r0, r1): its first and last samples are keys; then,
 * between every two consecutive kept samples, the inner sample with the
 * largest error (the first one on ties) becomes a key if that error is over
 * the track's tolerance, and both halves are examined again (explicit stack).
 * Each segment's errors depend only on its two end keys, so this is the same
 * key set as the numpy oracle's level-by-level rounds (animbake.oracles.refine.refine_linear).
 *
 * Errors, in float64 and in the oracle's order of operations:
 *   rotation: slerp between the two kept quaternions as animbake.quaternion.slerp_pairs
 *     (glTF 2.0 Appendix C "slerp along the shortest path": flip to the shorter
 *     arc; normalised lerp where |dot| > SLERP_LINEAR_DOT), normalised, then
 *     the angle 4 asin(min(|q - s r| / 2, 1)) to the sample r (s: hemisphere sign);
 *   other paths: lerp, Euclidean norm of the difference over the C columns.
 * A zero-length span (equal times) interpolates with u = 0.
 *
 * The GIL is released, so Python threads run disjoint track ranges on all
 * cores.  Arrays come in through the buffer protocol (no numpy headers).
 * Shapes (C order):
 *   keep   (S,) uint8/bool, read (keys that must stay) and written
 *   times  (S,) f64            values (S, C) f64 (rotation: C >= 4, xyzw first)
 *   tol    (R,) f64 per track  starts, ends (R,) i64: first and last sample
 *                              of each track (ends < starts: an empty track)
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* The oracle rounds every product and sum: no fused multiply-add. */
#if defined(__clang__)
#pragma clang fp contract(off)
#elif defined(__GNUC__)
#pragma GCC optimize("fp-contract=off")
#endif

typedef struct { Py_ssize_t lo, hi; } span_t;

/* The sample loops are compiled twice on x86-64 Linux, plain (SSE2) and for
 * AVX2, and the loader picks the one the CPU runs (GCC function multi-
 * versioning): the wheel still runs anywhere, and gets 4 doubles a step
 * where it can.  No FMA: the oracle rounds every product. */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__)
#define MULTIVERSION __attribute__((target_clones("avx512f", "avx2", "default")))
#else
#define MULTIVERSION
#endif

/* Worst inner sample of (lo, hi) of a vector track (its index, or -1 when
 * there is none) and its error: the errors go to the scratch buffer h first
 * (a loop that vectorises), then the first largest is picked. */
MULTIVERSION
static Py_ssize_t worst_vector(const double *t, const double *v, int C, Py_ssize_t lo,
                               Py_ssize_t hi, double T, double tie_rel, double tie_tol,
                               double *err, double *h)
{
    const double t0 = t[lo], span = t[hi] - t[lo];
    const double *a = v + lo * C, *b = v + hi * C;
    const Py_ssize_t m = hi - lo - 1;
    for (Py_ssize_t k = 0; k < m; ++k) {
        const Py_ssize_t i = lo + 1 + k;
        const double u = span > 0 ? (t[i] - t0) / span : 0.0;
        const double w = 1.0 - u;
        const double *x = v + i * C;
        double s = 0.0;
        for (int c = 0; c < C; ++c) {
            const double d = (a[c] * w + b[c] * u) - x[c];
            s += d * d;
        }
        h[k] = sqrt(s);
    }
    Py_ssize_t best = -1;
    double be = -1.0;
    for (Py_ssize_t k = 0; k < m; ++k)
        if (h[k] > be) { be = h[k]; best = k; }
    *err = be;
    if (best < 0 || !(be > T)) return -1;
    /* the first of the ties (see defaults.REFINE_TIE_REL) */
    const double thr = be - (tie_rel * be + tie_tol * T);
    for (Py_ssize_t k = 0; k < best; ++k)
        if (h[k] >= thr && h[k] > T) return lo + 1 + k;
    return lo + 1 + best;
}

/* sin x for x in [0, pi/2] (the slerp weights' range): Taylor series to x^23,
 * truncation < 2e-18, so within an ulp or two of libm, and branch-free so
 * that the sample loop vectorises. */
static inline double sin_half_pi(double x)
{
    const double x2 = x * x;
    double p = 1.0 / 25852016738884976640000.0;      /* 1/23! */
    p = p * x2 - 1.0 / 51090942171709440000.0;        /* 1/21! */
    p = p * x2 + 1.0 / 121645100408832000.0;          /* 1/19! */
    p = p * x2 - 1.0 / 355687428096000.0;             /* 1/17! */
    p = p * x2 + 1.0 / 1307674368000.0;               /* 1/15! */
    p = p * x2 - 1.0 / 6227020800.0;                  /* 1/13! */
    p = p * x2 + 1.0 / 39916800.0;                    /* 1/11! */
    p = p * x2 - 1.0 / 362880.0;                      /* 1/9! */
    p = p * x2 + 1.0 / 5040.0;                        /* 1/7! */
    p = p * x2 - 1.0 / 120.0;                         /* 1/5! */
    p = p * x2 + 1.0 / 6.0;                           /* 1/3! */
    return x - x * x2 * p;
}

/* half the chord between the normalised (x, y, z, w) and the sample r on its
 * hemisphere: sin(angle / 4), what the rotation error compares
 * (animbake/quaternion.py rotation_angle) */
static inline double half_chord(double x, double y, double z, double w, const double *r)
{
    const double in = 1.0 / sqrt(x * x + y * y + z * z + w * w);
    x *= in; y *= in; z *= in; w *= in;
    const double s = (x * r[0] + y * r[1] + z * r[2] + w * r[3]) < 0 ? -1.0 : 1.0;
    const double e0 = x - s * r[0], e1 = y - s * r[1], e2 = z - s * r[2], e3 = w - s * r[3];
    return sqrt(e0 * e0 + e1 * e1 + e2 * e2 + e3 * e3) * 0.5;
}

/* Worst sample of a rotation segment.  h[i] = |q - s r| / 2 of each inner
 * sample goes to the scratch buffer first (a loop without calls or branches,
 * which the compiler vectorises), then the first largest one is picked; the
 * angle 4 asin(min(h, 1)) is monotonic in h, so it is taken of the winner only. */
MULTIVERSION
static Py_ssize_t worst_rotation(const double *t, const double *v, int C, Py_ssize_t lo,
                                 Py_ssize_t hi, double near_dot, double T, double tie_rel,
                                 double tie_tol, double *err, double *h)
{
    const double t0 = t[lo], span = t[hi] - t[lo];
    const double *q0 = v + lo * C;
    double q1[4] = {v[hi * C], v[hi * C + 1], v[hi * C + 2], v[hi * C + 3]};
    double d = q0[0] * q1[0] + q0[1] * q1[1] + q0[2] * q1[2] + q0[3] * q1[3];
    if (d < 0) { q1[0] = -q1[0]; q1[1] = -q1[1]; q1[2] = -q1[2]; q1[3] = -q1[3]; }
    d = fabs(d);
    const int near = d > near_dot;
    const double theta = near ? 0.0 : acos(d < 1.0 ? d : 1.0);
    const double sin_t = near ? 1.0 : sin(theta);
    const double inv_span = span > 0 ? 1.0 / span : 0.0;
    const double a0 = q0[0], a1 = q0[1], a2 = q0[2], a3 = q0[3];
    const double b0 = q1[0], b1 = q1[1], b2 = q1[2], b3 = q1[3];
    const Py_ssize_t m = hi - lo - 1;
    const double *tt = t + lo + 1;
    if (near) {
        for (Py_ssize_t k = 0; k < m; ++k) {
            const double u = (tt[k] - t0) * inv_span;
            const double wa = 1.0 - u, wb = u;
            h[k] = half_chord(wa * a0 + wb * b0, wa * a1 + wb * b1, wa * a2 + wb * b2,
                              wa * a3 + wb * b3, v + (lo + 1 + k) * C);
        }
    } else {
        const double is = 1.0 / sin_t;
        for (Py_ssize_t k = 0; k < m; ++k) {
            const double u = (tt[k] - t0) * inv_span;
            const double wa = sin_half_pi((1.0 - u) * theta) * is;
            const double wb = sin_half_pi(u * theta) * is;
            h[k] = half_chord(wa * a0 + wb * b0, wa * a1 + wb * b1, wa * a2 + wb * b2,
                              wa * a3 + wb * b3, v + (lo + 1 + k) * C);
        }
    }
    Py_ssize_t best = -1;
    double bh = -1.0;
    for (Py_ssize_t k = 0; k < m; ++k)
        if (h[k] > bh) { bh = h[k]; best = k; }
    if (best < 0) { *err = -1.0; return -1; }
    const double be = 4.0 * asin(bh < 1.0 ? bh : 1.0);
    *err = be;
    if (!(be > T)) return -1;
    /* the first of the ties (see defaults.REFINE_TIE_REL); the angle is
     * computed only near the worst one (a slack of 1e-9 on h keeps every tie) */
    const double thr = be - (tie_rel * be + tie_tol * T);
    const double hlow = sin(0.25 * thr) * (1.0 - 1e-9);
    for (Py_ssize_t k = 0; k < best; ++k)
        if (h[k] >= hlow) {
            const double e = 4.0 * asin(h[k] < 1.0 ? h[k] : 1.0);
            if (e >= thr && e > T) return lo + 1 + k;
        }
    return lo + 1 + best;
}

/* Refine tracks [r0, r1); stack and scratch hold at least (longest track) items. */
static void refine_range(uint8_t *keep, const double *t, const double *v, int C, int rotation,
                         double near_dot, double tie_rel, double tie_tol,
                         const double *tol, const int64_t *starts,
                         const int64_t *ends, Py_ssize_t r0, Py_ssize_t r1, span_t *stack,
                         double *scratch)
{
    for (Py_ssize_t r = r0; r < r1; ++r) {
        const Py_ssize_t a = (Py_ssize_t)starts[r], b = (Py_ssize_t)ends[r];
        if (b < a) continue;
        keep[a] = keep[b] = 1;
        Py_ssize_t top = 0, prev = a;
        for (Py_ssize_t i = a + 1; i <= b; ++i)
            if (keep[i]) {
                if (i - prev > 1) stack[top++] = (span_t){prev, i};
                prev = i;
            }
        const double T = tol[r];
        while (top > 0) {
            const span_t s = stack[--top];
            double e;
            const Py_ssize_t m =
                rotation ? worst_rotation(t, v, C, s.lo, s.hi, near_dot, T, tie_rel, tie_tol, &e,
                                          scratch)
                         : worst_vector(t, v, C, s.lo, s.hi, T, tie_rel, tie_tol, &e, scratch);
            if (m < 0) continue;
            keep[m] = 1;
            if (s.hi - m > 1) stack[top++] = (span_t){m, s.hi};
            if (m - s.lo > 1) stack[top++] = (span_t){s.lo, m};
        }
    }
}

static int need(Py_buffer *b, Py_ssize_t bytes, const char *what)
{
    if (b->len < bytes) {
        PyErr_Format(PyExc_ValueError, "_refine.refine: %s has %zd bytes, needs %zd", what,
                     b->len, bytes);
        return 0;
    }
    return 1;
}

static PyObject *py_refine(PyObject *self, PyObject *args)
{
    Py_buffer kb = {0}, tb = {0}, vb = {0}, lb = {0}, sb = {0}, eb = {0};
    int C, rotation;
    double near_dot, tie_rel, tie_tol;
    Py_ssize_t S, R, r0, r1;
    if (!PyArg_ParseTuple(args, "w*y*y*y*y*y*iidddnnnn", &kb, &tb, &vb, &lb, &sb, &eb, &C,
                          &rotation, &near_dot, &tie_rel, &tie_tol, &S, &R, &r0, &r1))
        return NULL;
    PyObject *ret = NULL;
    span_t *stack = NULL;
    double *scratch = NULL;
    if (!(S >= 0 && R >= 0 && r0 >= 0 && r0 <= r1 && r1 <= R)) {
        PyErr_SetString(PyExc_ValueError, "_refine.refine: bad track range");
        goto done;
    }
    if (C < 1 || (rotation && C < 4)) {
        PyErr_Format(PyExc_ValueError, "_refine.refine: %d value columns (rotation needs 4)", C);
        goto done;
    }
    if (!need(&kb, S, "keep") || !need(&tb, S * 8, "times") || !need(&vb, S * C * 8, "values") ||
        !need(&lb, R * 8, "tol") || !need(&sb, R * 8, "starts") || !need(&eb, R * 8, "ends"))
        goto done;
    const int64_t *st = (const int64_t *)sb.buf, *en = (const int64_t *)eb.buf;
    Py_ssize_t longest = 1;
    for (Py_ssize_t r = r0; r < r1; ++r) {
        if (en[r] < st[r]) continue;  /* empty track */
        if (st[r] < 0 || en[r] >= S) {
            PyErr_Format(PyExc_ValueError,
                         "_refine.refine: track %zd spans samples %lld-%lld, outside 0-%zd", r,
                         (long long)st[r], (long long)en[r], S - 1);
            goto done;
        }
        if (en[r] - st[r] + 1 > longest) longest = (Py_ssize_t)(en[r] - st[r] + 1);
    }
    stack = (span_t *)malloc(sizeof(span_t) * (size_t)longest);
    scratch = (double *)malloc(sizeof(double) * (size_t)longest);
    if (!stack || !scratch) { PyErr_NoMemory(); goto done; }
    Py_BEGIN_ALLOW_THREADS
    refine_range((uint8_t *)kb.buf, (const double *)tb.buf, (const double *)vb.buf, C, rotation,
                 near_dot, tie_rel, tie_tol, (const double *)lb.buf, st, en, r0, r1, stack, scratch);
    Py_END_ALLOW_THREADS
    Py_INCREF(Py_None);
    ret = Py_None;
done:
    free(stack);
    free(scratch);
    PyBuffer_Release(&kb); PyBuffer_Release(&tb); PyBuffer_Release(&vb);
    PyBuffer_Release(&lb); PyBuffer_Release(&sb); PyBuffer_Release(&eb);
    return ret;
}

/* ---- CUBICSPLINE: longest least-squares Hermite segments (keys.refine_cubic) ----
 *
 * Per track, on its dense points (samples and K - 1 points of the source's
 * LINEAR interpolation between every two, sample i = point K i, as the oracle does
 * prepares them): from each key, the farthest
 * next sample whose segment fits within the track's tolerance (doubling, then
 * bisecting on the end).  A segment's out and in tangents are its own (glTF
 * 2.0 Appendix C: p(s) = h00 v_a + td h10 out + h01 v_b + td h11 in), fitted
 * by least squares with a small ridge towards the chord slope, and, where
 * that misses the tolerance by less than `reach` times, reweighted towards
 * the minimax fit (Lawson: w <- w e, at most `rounds` rounds; the best round
 * is kept).  Rotations are normalised after interpolation before their
 * angle is taken.  Same steps as the numpy oracle animbake.oracles.refine.refine_cubic. */

typedef struct {
    const double *tt, *vv;  /* dense times (P,), values (P, C) of the track */
    int C, rotation, rounds, K;
    double tol, ridge, reach;
    double *w, *e;          /* scratch, (P,) each */
} cfit_t;

static inline double point_error(const cfit_t *f, const double *approx, const double *ref)
{
    const int C = f->C;
    if (f->rotation) {
        double n = sqrt(approx[0] * approx[0] + approx[1] * approx[1] + approx[2] * approx[2] +
                        approx[3] * approx[3]);
        if (!(n > 0)) n = 1.0;
        double q[4] = {approx[0] / n, approx[1] / n, approx[2] / n, approx[3] / n};
        const double d = q[0] * ref[0] + q[1] * ref[1] + q[2] * ref[2] + q[3] * ref[3];
        const double sg = d < 0 ? -1.0 : 1.0;
        double ss = 0.0;
        for (int c = 0; c < 4; ++c) { const double x = q[c] - sg * ref[c]; ss += x * x; }
        const double h = sqrt(ss) * 0.5;
        return 4.0 * asin(h < 1.0 ? h : 1.0);
    }
    double ss = 0.0;
    for (int c = 0; c < C; ++c) { const double x = approx[c] - ref[c]; ss += x * x; }
    return sqrt(ss);
}

/* Fit the segment between dense points a < b; tangents to out/in (C,) each.
 * Returns its max error over the inner points. */
MULTIVERSION
static double cfit(const cfit_t *f, Py_ssize_t a, Py_ssize_t b, int minimax, double *out,
                   double *in)
{
    const int C = f->C;
    const double *va = f->vv + a * C, *vb = f->vv + b * C;
    const double td = f->tt[b] - f->tt[a];
    if (b - a < 2) {
        for (int c = 0; c < C; ++c) out[c] = in[c] = td > 0 ? (vb[c] - va[c]) / td : 0.0;
        return 0.0;
    }
    if (!(td > 0)) {  /* equal times: the inner points take the first key's value */
        double emax = 0.0;
        for (Py_ssize_t k = a + 1; k < b; ++k) {
            const double e = point_error(f, va, f->vv + k * C);
            if (e > emax) emax = e;
        }
        for (int c = 0; c < C; ++c) out[c] = in[c] = 0.0;
        return emax;
    }
    const Py_ssize_t m = b - a - 1;
    const double lam = f->ridge * td * td;
    double best = -1.0;
    double bo[64], bi[64], approx[64], b1[64], b2[64];
    for (Py_ssize_t k = 0; k < m; ++k) f->w[k] = 1.0;
    for (int round = 0; round <= f->rounds; ++round) {
        double m11 = 0, m12 = 0, m22 = 0;
        for (int c = 0; c < C; ++c) b1[c] = b2[c] = 0.0;
        for (Py_ssize_t k = 0; k < m; ++k) {
            const double s = (f->tt[a + 1 + k] - f->tt[a]) / td;
            const double s2 = s * s, s3 = s2 * s;
            const double h00 = 2 * s3 - 3 * s2 + 1, h10 = s3 - 2 * s2 + s;
            const double h01 = -2 * s3 + 3 * s2, h11 = s3 - s2;
            const double a1 = td * h10, a2 = td * h11, w = f->w[k];
            m11 += w * a1 * a1; m12 += w * a1 * a2; m22 += w * a2 * a2;
            const double *p = f->vv + (a + 1 + k) * C;
            for (int c = 0; c < C; ++c) {
                const double r = p[c] - h00 * va[c] - h01 * vb[c];
                b1[c] += w * a1 * r; b2[c] += w * a2 * r;
            }
        }
        m11 += lam; m22 += lam;
        const double det = m11 * m22 - m12 * m12;
        double o[64], i2[64];
        for (int c = 0; c < C; ++c) {
            const double chord = (vb[c] - va[c]) / td;
            const double c1 = b1[c] + lam * chord, c2 = b2[c] + lam * chord;
            o[c] = (m22 * c1 - m12 * c2) / det;
            i2[c] = (m11 * c2 - m12 * c1) / det;
        }
        double emax = 0.0, esum = 0.0;
        for (Py_ssize_t k = 0; k < m; ++k) {
            const double s = (f->tt[a + 1 + k] - f->tt[a]) / td;
            const double s2 = s * s, s3 = s2 * s;
            const double h00 = 2 * s3 - 3 * s2 + 1, h10 = s3 - 2 * s2 + s;
            const double h01 = -2 * s3 + 3 * s2, h11 = s3 - s2;
            for (int c = 0; c < C; ++c)
                approx[c] = h00 * va[c] + td * h10 * o[c] + h01 * vb[c] + td * h11 * i2[c];
            const double e = point_error(f, approx, f->vv + (a + 1 + k) * C);
            f->e[k] = e;
            if (e > emax) emax = e;
        }
        if (best < 0 || emax < best) {
            best = emax;
            for (int c = 0; c < C; ++c) { bo[c] = o[c]; bi[c] = i2[c]; }
        }
        if (!minimax || best <= f->tol || best > f->reach * f->tol || emax == 0) break;
        for (Py_ssize_t k = 0; k < m; ++k) { f->w[k] *= f->e[k]; esum += f->w[k]; }
        for (Py_ssize_t k = 0; k < m; ++k) f->w[k] = f->w[k] / esum * (double)m;
    }
    for (int c = 0; c < C; ++c) { out[c] = bo[c]; in[c] = bi[c]; }
    return best;
}

/* One track of n samples (dense points K (n - 1) + 1): keep (n,) read/written,
 * out_t/in_t (n, C) written at the segments' first keys. */
static void cubic_track(const cfit_t *f, Py_ssize_t n, uint8_t *keep, double *out_t,
                        double *in_t)
{
    const int C = f->C;
    const Py_ssize_t K = f->K;
    const double tol = f->tol;
    double o[64], i[64];
    keep[0] = keep[n - 1] = 1;
    Py_ssize_t p = 0;
    while (p < n - 1) {
        Py_ssize_t q = p + 1;
        while (!keep[q]) ++q;
        Py_ssize_t a = p;
        while (a < q) {
            /* doubling from 2 samples, the whole span [a, q] last: the work per
             * segment is linear in its length */
            Py_ssize_t b, good = a + 1, bad = -1, step = 2;
            int have = 0;
            double go[64], gi[64], e;
            while (a + step < q) {
                e = cfit(f, K * a, K * (a + step), 1, o, i);
                if (e > tol) { bad = a + step; break; }
                good = a + step; have = 1;
                memcpy(go, o, sizeof(double) * C); memcpy(gi, i, sizeof(double) * C);
                step *= 2;
            }
            if (bad < 0 && !(cfit(f, K * a, K * q, 1, o, i) <= tol)) bad = q;
            if (bad < 0) {
                b = q;
            } else {
                while (bad - good > 1) {
                    const Py_ssize_t mid = (good + bad) / 2;
                    e = cfit(f, K * a, K * mid, 1, o, i);
                    if (e <= tol) {
                        good = mid; have = 1;
                        memcpy(go, o, sizeof(double) * C); memcpy(gi, i, sizeof(double) * C);
                    } else {
                        bad = mid;
                    }
                }
                b = good;
                if (!have) cfit(f, K * a, K * b, 0, go, gi);  /* one step: the chord */
                memcpy(o, go, sizeof(double) * C); memcpy(i, gi, sizeof(double) * C);
            }
            keep[b] = 1;
            memcpy(out_t + a * C, o, sizeof(double) * C);
            memcpy(in_t + a * C, i, sizeof(double) * C);
            a = b;
        }
        p = q;
    }
}

static PyObject *py_cubic(PyObject *self, PyObject *args)
{
    Py_buffer kb = {0}, ob = {0}, ib = {0}, tb = {0}, vb = {0}, lb = {0}, sb = {0}, eb = {0};
    int C, rotation, K, rounds;
    double ridge, reach;
    Py_ssize_t S, R, r0, r1;
    if (!PyArg_ParseTuple(args, "w*w*w*y*y*y*y*y*iiiiddnnnn", &kb, &ob, &ib, &tb, &vb, &lb, &sb,
                          &eb, &C, &rotation, &K, &rounds, &ridge, &reach, &S, &R, &r0, &r1))
        return NULL;
    PyObject *ret = NULL;
    double *scratch = NULL;
    if (!(S >= 0 && R >= 0 && r0 >= 0 && r0 <= r1 && r1 <= R)) {
        PyErr_SetString(PyExc_ValueError, "_refine.cubic: bad track range");
        goto done;
    }
    if (C < 1 || C > 64 || (rotation && C != 4)) {
        PyErr_Format(PyExc_ValueError,
                     "_refine.cubic: %d value columns (1-64; rotation needs 4)", C);
        goto done;
    }
    if (K < 1 || K > 64) {
        PyErr_Format(PyExc_ValueError, "_refine.cubic: %d points per interval (1-64)", K);
        goto done;
    }
    /* dense arrays: K S - (K - 1) R points (each track of n samples has K (n - 1) + 1) */
    const Py_ssize_t P = K * S - (K - 1) * R;
    if (!need(&kb, S, "keep") || !need(&ob, S * C * 8, "out_t") || !need(&ib, S * C * 8, "in_t") ||
        !need(&tb, P * 8, "dense times") || !need(&vb, P * C * 8, "dense values") ||
        !need(&lb, R * 8, "tol") || !need(&sb, R * 8, "starts") || !need(&eb, R * 8, "ends"))
        goto done;
    const int64_t *st = (const int64_t *)sb.buf, *en = (const int64_t *)eb.buf;
    Py_ssize_t longest = 1;
    for (Py_ssize_t r = r0; r < r1; ++r) {
        if (st[r] < 0 || en[r] < st[r] || en[r] >= S || K * st[r] - (K - 1) * r < 0 ||
            K * en[r] - (K - 1) * r >= P) {
            PyErr_Format(PyExc_ValueError,
                         "_refine.cubic: track %zd spans samples %lld-%lld, outside 0-%zd", r,
                         (long long)st[r], (long long)en[r], S - 1);
            goto done;
        }
        if (K * (en[r] - st[r]) + 1 > longest) longest = (Py_ssize_t)(K * (en[r] - st[r]) + 1);
    }
    scratch = (double *)malloc(sizeof(double) * 2 * (size_t)longest);
    if (!scratch) { PyErr_NoMemory(); goto done; }
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t r = r0; r < r1; ++r) {
        const Py_ssize_t a = (Py_ssize_t)st[r], n = (Py_ssize_t)(en[r] - st[r] + 1);
        const Py_ssize_t d0 = K * a - (K - 1) * r;  /* first dense point of track r */
        cfit_t f = {(const double *)tb.buf + d0, (const double *)vb.buf + d0 * C, C, rotation,
                    rounds, K, ((const double *)lb.buf)[r], ridge, reach, scratch,
                    scratch + longest};
        if (n > 1)
            cubic_track(&f, n, (uint8_t *)kb.buf + a, (double *)ob.buf + a * C,
                        (double *)ib.buf + a * C);
        else
            ((uint8_t *)kb.buf)[a] = 1;
    }
    Py_END_ALLOW_THREADS
    Py_INCREF(Py_None);
    ret = Py_None;
done:
    free(scratch);
    PyBuffer_Release(&kb); PyBuffer_Release(&ob); PyBuffer_Release(&ib);
    PyBuffer_Release(&tb); PyBuffer_Release(&vb); PyBuffer_Release(&lb);
    PyBuffer_Release(&sb); PyBuffer_Release(&eb);
    return ret;
}


static PyMethodDef methods[] = {
    {"refine", py_refine, METH_VARARGS,
     "refine(keep, times, values, tol, starts, ends, C, rotation, slerp_linear_dot, tie_rel, "
     "tie_tol, S, R, r0, r1) -> None; marks the kept samples of tracks [r0, r1) in keep"},
    {"cubic", py_cubic, METH_VARARGS,
     "cubic(keep, out_t, in_t, dense_times, dense_values, tol, starts, ends, C, rotation, "
     "K, rounds, ridge, reach, S, R, r0, r1) -> None; CUBICSPLINE keys and tangents of tracks "
     "[r0, r1)"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef mod = {PyModuleDef_HEAD_INIT, "_refine",
                                 "Compiled LINEAR and CUBICSPLINE key selection (see _refine.c).", -1, methods};

PyMODINIT_FUNC PyInit__refine(void) { return PyModule_Create(&mod); }
