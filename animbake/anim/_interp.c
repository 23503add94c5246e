/* Compiled keyframe sampling of many animation channels at once
 * (glTF 2.0 Appendix C "Interpolation"; 3.11: values clamp outside the key
 * range).  The numpy oracle is animbake/anim/interp.py (evaluate); this
 * kernel follows its operation order step by step, so STEP, LINEAR (lerp)
 * and CUBICSPLINE results are bit-equal to it, and slerp results are too
 * wherever numpy's sin is the C library's (see animbake/anim/compiled.py).
 *
 * One call samples channels [c0, c1) at sample times [f0, f1).  The GIL is
 * released, so Python threads run disjoint frame (or channel) ranges.
 * Arrays come in through the buffer protocol (no numpy headers needed to
 * build); all float64 / int64, C order:
 *   times   (F,)        sample times, any order (a merge walk when sorted,
 *                       a binary search per time otherwise)
 *   order   (F,) i64    or None: a permutation of [0, F) that sorts times;
 *                       positions [f0, f1) of it are sampled (merge walk),
 *                       each written at its own frame
 *   keys    (NK,)       every channel's key times, concatenated
 *   values  (NV,)       every channel's values, concatenated: (K, C) per
 *                       channel, (K, 3, C) for CUBICSPLINE [in, value, out];
 *                       rotation keys of STEP / LINEAR channels already
 *                       normalised (the oracle normalises them first)
 *   aux     (NA,)       slerp constants per key interval i of a rotation
 *                       LINEAR channel: (K, 4) [theta, safe, sign, near] of
 *                       the interval [i, i + 1] (see compiled.py); else unused
 *   meta    (NC, 6) i64 per channel: key_off, key_cnt, val_off, aux_off,
 *                       kind (KIND_*), comps C
 *   outmeta (NC, 3) i64 per channel: index into outs, offset and frame
 *                       stride (in float64 elements): sample f of component
 *                       c goes to outs[index][offset + f * stride + c]
 *   outs    tuple of writable float64 buffers
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

/* numpy evaluates every + and * separately: no fused multiply-add here either
 * (x86-64 without -march has none; arm64 compilers would contract). */
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#elif defined(__GNUC__)
#pragma GCC optimize("fp-contract=off")
#endif

/* ANIMBAKE_PORTABLE (defined by the build, or where the compiler has no
 * GCC/Clang vector extensions, e.g. MSVC) selects plain C99: the same
 * element-wise operations in the same order, so both paths give the same
 * results bit for bit (tests/anim/test_portable.py). */
#if !defined(ANIMBAKE_PORTABLE) && !(defined(__GNUC__) || defined(__clang__))
#define ANIMBAKE_PORTABLE 1
#endif

#ifndef ANIMBAKE_PORTABLE
/* 2-wide double vectors (GCC/Clang vector extensions: SSE2 on x86-64, NEON
 * on arm64); element-wise, so every result is the scalar operation's. */
typedef double v2 __attribute__((vector_size(16)));
static inline v2 ld2(const double *p) { v2 r; memcpy(&r, p, 16); return r; }
static inline void st2(double *p, v2 v) { memcpy(p, &v, 16); }
static inline v2 lerp2(double a, const double *p, double b, double sign, const double *q)
{
    return a * ld2(p) + b * (sign * ld2(q));
}
static inline void div2(double *o, v2 v, double d) { st2(o, v / d); }
#define LANE(v, i) ((v)[i])
#else
typedef struct { double e[2]; } v2;
static inline v2 lerp2(double a, const double *p, double b, double sign, const double *q)
{
    v2 r;
    r.e[0] = a * p[0] + b * (sign * q[0]);
    r.e[1] = a * p[1] + b * (sign * q[1]);
    return r;
}
static inline void div2(double *o, v2 v, double d) { o[0] = v.e[0] / d; o[1] = v.e[1] / d; }
#define LANE(v, i) ((v).e[i])
#endif

enum { KIND_STEP = 0, KIND_LERP = 1, KIND_SLERP = 2, KIND_CUBIC = 3, KIND_CUBIC_ROT = 4 };
enum { M_KEY_OFF, M_KEY_CNT, M_VAL_OFF, M_AUX_OFF, M_KIND, M_COMPS, M_COLS };
enum { O_INDEX, O_OFF, O_STRIDE, O_COLS };
enum { FRAME_TILE = 512 };

/* Number of keys <= t: numpy.searchsorted(keys, t, side="right").  A NaN t
 * compares after every key, as numpy orders NaN last. */
static inline Py_ssize_t upper(const double *k, Py_ssize_t K, double t)
{
    Py_ssize_t lo = 0, hi = K;
    while (lo < hi) {
        Py_ssize_t m = lo + (hi - lo) / 2;
        if (t < k[m])
            hi = m;
        else
            lo = m + 1;
    }
    return lo;
}

/* numpy.clip(x, 0.0, 1.0) as numpy 2 computes it: NaN stays NaN, -0.0 stays. */
static inline double clip01(double x)
{
    if (x != x)
        return x;
    if (x < 0.0)
        return 0.0;
    if (x > 1.0)
        return 1.0;
    return x;
}

/* np.linalg.norm(q, axis=-1) of one quaternion: numpy sums the squares left
 * to right. */
static inline double norm4(const double *q)
{
    return sqrt(((q[0] * q[0] + q[1] * q[1]) + q[2] * q[2]) + q[3] * q[3]);
}

static void sample_channel(const double *t, const int64_t *order, Py_ssize_t f0, Py_ssize_t f1,
                           int sorted, const double *keys, Py_ssize_t K, const double *val,
                           const double *aux, int kind, Py_ssize_t C, double *out,
                           Py_ssize_t stride)
{
    const int cubic = kind == KIND_CUBIC || kind == KIND_CUBIC_ROT;
    if (K == 1) {
        /* one key: its value at every time (CUBICSPLINE: the value, not a
         * tangent); rotation keys of STEP/LINEAR come normalised */
        const double *v = cubic ? val + C : val;
        double q[4];
        if (kind == KIND_CUBIC_ROT) {
            double n = norm4(v);
            double d = n > 0.0 ? n : 1.0;
            for (int c = 0; c < 4; ++c)
                q[c] = v[c] / d;
            v = q;
        }
        for (Py_ssize_t f = f0; f < f1; ++f)
            memcpy(out + f * stride, v, (size_t)C * sizeof(double));
        return; /* [f0, f1) of a permutation is still [f0, f1) as a set */
    }
    Py_ssize_t n = -1; /* keys <= t[f] (merge walk over sorted times) */
    for (Py_ssize_t r = f0; r < f1; ++r) {
        const Py_ssize_t f = order ? order[r] : r;
        const double tf = t[f];
        double *o = out + f * stride;
        if (!sorted || n < 0)
            n = upper(keys, K, tf);
        else
            while (n < K && !(tf < keys[n]))
                ++n;
        if (kind == KIND_STEP) {
            Py_ssize_t i = n - 1 < 0 ? 0 : n - 1;
            memcpy(o, val + i * C, (size_t)C * sizeof(double));
            continue;
        }
        /* locate: interval [keys[i], keys[i+1]], u clamped to [0, 1] */
        Py_ssize_t i = n - 1;
        if (i < 0)
            i = 0;
        if (i > K - 2)
            i = K - 2;
        const double t0 = keys[i], t1 = keys[i + 1];
        const double u = clip01((tf - t0) / (t1 - t0));
        if (kind == KIND_LERP) {
            const double *v0 = val + i * C, *v1 = v0 + C;
            const double w = 1.0 - u;
            if (C == 3) { /* translation, scale: unrolled */
                o[0] = v0[0] * w + v1[0] * u;
                o[1] = v0[1] * w + v1[1] * u;
                o[2] = v0[2] * w + v1[2] * u;
            } else
                for (Py_ssize_t c = 0; c < C; ++c)
                    o[c] = v0[c] * w + v1[c] * u;
        } else if (kind == KIND_SLERP) {
            /* Appendix C: slerp on the shorter arc; nlerp where the keys are
             * almost equal (the interval's constants come precomputed) */
            const double *v0 = val + i * 4, *v1 = v0 + 4, *x = aux + i * 4;
            const double theta = x[0], safe = x[1], sign = x[2];
            double a, b;
            if (x[3] != 0.0) {
                a = 1.0 - u;
                b = u;
            } else if (u == 0.0 || u == 1.0) {
                /* at a key: sin(theta) / sin(theta) = 1 and sin(0) = 0 exactly */
                a = u == 0.0 ? 1.0 : 0.0;
                b = u == 0.0 ? 0.0 : 1.0;
            } else {
                a = sin((1.0 - u) * theta) / safe;
                b = sin(u * theta) / safe;
            }
            /* two components per SSE2 operation: the same IEEE operations */
            const v2 q01 = lerp2(a, v0, b, sign, v1);
            const v2 q23 = lerp2(a, v0 + 2, b, sign, v1 + 2);
            const double len =
                sqrt(((LANE(q01, 0) * LANE(q01, 0) + LANE(q01, 1) * LANE(q01, 1)) +
                      LANE(q23, 0) * LANE(q23, 0)) + LANE(q23, 1) * LANE(q23, 1));
            div2(o, q01, len);
            div2(o + 2, q23, len);
        } else {
            /* CUBICSPLINE: Hermite with tangents scaled by the interval */
            const double td = t1 - t0;
            const double s = u, s2 = s * s, s3 = s2 * s;
            const double h00 = (2.0 * s3 - 3.0 * s2) + 1.0;
            const double h10 = td * ((s3 - 2.0 * s2) + s);
            const double h01 = -2.0 * s3 + 3.0 * s2;
            const double h11 = td * (s3 - s2);
            const double *p = val + i * 3 * C; /* [a_i, v_i, b_i, a_i+1, v_i+1, b_i+1] */
            for (Py_ssize_t c = 0; c < C; ++c)
                o[c] = ((h00 * p[C + c] + h10 * p[2 * C + c]) + h01 * p[4 * C + c]) +
                       h11 * p[3 * C + c];
            if (kind == KIND_CUBIC_ROT) {
                /* Appendix C: the quaternion MUST be normalised; zero stays zero */
                const double len = norm4(o);
                const double d = len > 0.0 ? len : 1.0;
                for (int c = 0; c < 4; ++c)
                    o[c] = o[c] / d;
            }
        }
    }
}

static int get_buffer(PyObject *obj, Py_buffer *b, int writable, const char *what)
{
    if (PyObject_GetBuffer(obj, b, writable ? PyBUF_WRITABLE : PyBUF_SIMPLE) < 0) {
        PyErr_Clear();
        b->obj = NULL;
        PyErr_Format(PyExc_ValueError, "_interp.sample: %s is not a %scontiguous buffer", what,
                     writable ? "writable " : "");
        return 0;
    }
    if (((uintptr_t)b->buf & 7) != 0) {
        PyErr_Format(PyExc_ValueError, "_interp.sample: %s is not 8-byte aligned", what);
        return 0;
    }
    return 1;
}

/* a * b + c <= limit without overflow (all non-negative): plain C, so that
 * every compiler builds it (no __builtin_mul_overflow) */
static int fits(Py_ssize_t a, Py_ssize_t b, Py_ssize_t c, Py_ssize_t limit)
{
    if (a < 0 || b < 0 || c < 0)
        return 0;
    if (a != 0 && b > PY_SSIZE_T_MAX / a)
        return 0;
    const Py_ssize_t p = a * b;
    if (c > PY_SSIZE_T_MAX - p)
        return 0;
    return p + c <= limit;
}

static PyObject *py_sample(PyObject *self, PyObject *args)
{
    PyObject *t_o, *r_o, *k_o, *v_o, *a_o, *m_o, *om_o, *outs_o;
    Py_ssize_t F, NC, c0, c1, f0, f1;
    if (!PyArg_ParseTuple(args, "OOnOOOOnOO!nnnn", &t_o, &r_o, &F, &k_o, &v_o, &a_o, &m_o, &NC,
                          &om_o, &PyTuple_Type, &outs_o, &c0, &c1, &f0, &f1))
        return NULL;
    Py_buffer tb = {0}, rb = {0}, kb = {0}, vb = {0}, ab = {0}, mb = {0}, omb = {0};
    Py_ssize_t nouts = PyTuple_Size(outs_o), got = 0;
    Py_buffer *ob = PyMem_Calloc(nouts > 0 ? nouts : 1, sizeof(Py_buffer));
    double **obuf = PyMem_Calloc(nouts > 0 ? nouts : 1, sizeof(double *));
    Py_ssize_t *olen = PyMem_Calloc(nouts > 0 ? nouts : 1, sizeof(Py_ssize_t));
    PyObject *ret = NULL;
    if (!ob || !obuf || !olen) {
        PyErr_NoMemory();
        goto done;
    }
    if (!get_buffer(t_o, &tb, 0, "times") || !get_buffer(k_o, &kb, 0, "keys") ||
        !get_buffer(v_o, &vb, 0, "values") || !get_buffer(a_o, &ab, 0, "aux") ||
        !get_buffer(m_o, &mb, 0, "meta") || !get_buffer(om_o, &omb, 0, "outmeta") ||
        (r_o != Py_None && !get_buffer(r_o, &rb, 0, "order")))
        goto done;
    for (; got < nouts; ++got) {
        if (!get_buffer(PyTuple_GetItem(outs_o, got), &ob[got], 1, "an output")) {
            ++got; /* release it too */
            goto done;
        }
        obuf[got] = (double *)ob[got].buf;
        olen[got] = ob[got].len / 8;
    }
    if (F < 0 || NC < 0 || tb.len / 8 < F || mb.len / 8 / M_COLS < NC ||
        omb.len / 8 / O_COLS < NC) {
        PyErr_SetString(PyExc_ValueError, "_interp.sample: times or meta shorter than F, NC");
        goto done;
    }
    if (!(0 <= c0 && c0 <= c1 && c1 <= NC && 0 <= f0 && f0 <= f1 && f1 <= F)) {
        PyErr_SetString(PyExc_ValueError, "_interp.sample: bad channel or frame range");
        goto done;
    }
    const int64_t *order = rb.obj ? (const int64_t *)rb.buf : NULL;
    if (order) {
        if (rb.len / 8 < F) {
            PyErr_SetString(PyExc_ValueError, "_interp.sample: order shorter than F");
            goto done;
        }
        for (Py_ssize_t r = f0; r < f1; ++r)
            if (order[r] < 0 || order[r] >= F) {
                PyErr_Format(PyExc_ValueError, "_interp.sample: order[%zd] out of range", r);
                goto done;
            }
    }
    const int64_t *meta = (const int64_t *)mb.buf, *om = (const int64_t *)omb.buf;
    const Py_ssize_t nk = kb.len / 8, nv = vb.len / 8, na = ab.len / 8;
    for (Py_ssize_t j = c0; j < c1; ++j) {
        const int64_t *m = meta + j * M_COLS, *o = om + j * O_COLS;
        const int64_t koff = m[M_KEY_OFF], K = m[M_KEY_CNT], voff = m[M_VAL_OFF];
        const int64_t aoff = m[M_AUX_OFF], kind = m[M_KIND], C = m[M_COMPS];
        const int64_t oi = o[O_INDEX], ooff = o[O_OFF], ostr = o[O_STRIDE];
        const char *why = NULL;
        if (kind < KIND_STEP || kind > KIND_CUBIC_ROT)
            why = "unknown kind";
        else if (K < 1 || C < 1 || C > nv ||
                 ((kind == KIND_SLERP || kind == KIND_CUBIC_ROT) && C != 4))
            why = "bad key or component count";
        else if (koff < 0 || K > nk || koff > nk - K)
            why = "keys out of range";
        else if (voff < 0 || voff > nv ||
                 !fits(K, C * ((kind == KIND_CUBIC || kind == KIND_CUBIC_ROT) ? 3 : 1), 0,
                       nv - voff))
            why = "values out of range";
        else if (kind == KIND_SLERP && (aoff < 0 || aoff > na || !fits(K, 4, 0, na - aoff)))
            why = "aux out of range";
        else if (oi < 0 || oi >= nouts || ooff < 0 || ostr < 0 || (F > 1 && ostr < C))
            why = "bad output index, offset or stride";
        else if (F > 0 && (ooff > olen[oi] || !fits(F - 1, ostr, C, olen[oi] - ooff)))
            why = "output out of range";
        if (why) {
            PyErr_Format(PyExc_ValueError, "_interp.sample: channel %zd: %s", j, why);
            goto done;
        }
    }
    {
        const double *t = (const double *)tb.buf, *keys = (const double *)kb.buf;
        const double *vals = (const double *)vb.buf, *aux = (const double *)ab.buf;
        Py_BEGIN_ALLOW_THREADS
        int sorted = 1;
        for (Py_ssize_t r = f0 + 1; r < f1; ++r)
            if (!(order ? t[order[r - 1]] <= t[order[r]] : t[r - 1] <= t[r])) {
                sorted = 0; /* NaN fails too: a binary search per time */
                break;
            }
        /* With interleaved outputs (a pose's (F, N, C) arrays, where the
         * channels of neighbouring nodes share cache lines) tiles of frames,
         * all channels per tile, so those lines stay in cache (a binary
         * search restarts each tile's walk); with one block per channel
         * (sample_clip) each channel in one pass, which streams better. */
        Py_ssize_t tile = f1 - f0;
        for (Py_ssize_t j = c0; j < c1; ++j)
            if (om[j * O_COLS + O_STRIDE] > meta[j * M_COLS + M_COMPS])
                tile = FRAME_TILE;
        if (tile < 1)
            tile = 1;
        for (Py_ssize_t ft = f0; ft < f1; ft += tile) {
            const Py_ssize_t fe = f1 - ft > tile ? ft + tile : f1;
            for (Py_ssize_t j = c0; j < c1; ++j) {
                const int64_t *m = meta + j * M_COLS, *o = om + j * O_COLS;
                sample_channel(t, order, ft, fe, sorted, keys + m[M_KEY_OFF], m[M_KEY_CNT],
                               vals + m[M_VAL_OFF],
                               aux + (m[M_KIND] == KIND_SLERP ? m[M_AUX_OFF] : 0),
                               (int)m[M_KIND], m[M_COMPS], obuf[o[O_INDEX]] + o[O_OFF],
                               o[O_STRIDE]);
            }
        }
        Py_END_ALLOW_THREADS
    }
    Py_INCREF(Py_None);
    ret = Py_None;
done:
    if (tb.obj) PyBuffer_Release(&tb);
    if (rb.obj) PyBuffer_Release(&rb);
    if (kb.obj) PyBuffer_Release(&kb);
    if (vb.obj) PyBuffer_Release(&vb);
    if (ab.obj) PyBuffer_Release(&ab);
    if (mb.obj) PyBuffer_Release(&mb);
    if (omb.obj) PyBuffer_Release(&omb);
    if (ob)
        for (Py_ssize_t i = 0; i < got; ++i)
            if (ob[i].obj) PyBuffer_Release(&ob[i]);
    PyMem_Free(ob);
    PyMem_Free(obuf);
    PyMem_Free(olen);
    return ret;
}

/* normalise(srcs, out, dots): the rotation keys of STEP/LINEAR channels,
 * concatenated and normalised as interp.slerp does (q / np.linalg.norm(q):
 * the four squares summed left to right), into out (M, 4); and
 * dots[r] = np.sum(qn[r] * qn[r + 1]) for r < M - 1 (slerp's dot of the
 * interval's keys; rows across two channels are computed but never used).
 * srcs: tuple of (K, 4) float64 buffers. */
static PyObject *py_normalise(PyObject *self, PyObject *args)
{
    PyObject *srcs_o, *out_o, *d_o;
    if (!PyArg_ParseTuple(args, "O!OO", &PyTuple_Type, &srcs_o, &out_o, &d_o))
        return NULL;
    Py_ssize_t n = PyTuple_Size(srcs_o), got = 0, rows = 0;
    Py_buffer ob = {0}, db = {0};
    Py_buffer *sb = PyMem_Calloc(n > 0 ? n : 1, sizeof(Py_buffer));
    PyObject *ret = NULL;
    if (!sb) {
        PyErr_NoMemory();
        goto done;
    }
    if (!get_buffer(out_o, &ob, 1, "out") || !get_buffer(d_o, &db, 1, "dots"))
        goto done;
    for (; got < n; ++got) {
        if (!get_buffer(PyTuple_GetItem(srcs_o, got), &sb[got], 0, "a source")) {
            ++got;
            goto done;
        }
        if (sb[got].len % 32) {
            ++got;
            PyErr_SetString(PyExc_ValueError, "_interp.normalise: a source is not (K, 4) float64");
            goto done;
        }
        rows += sb[got].len / 32;
    }
    if (ob.len / 32 < rows || db.len / 8 < (rows > 0 ? rows - 1 : 0)) {
        PyErr_SetString(PyExc_ValueError, "_interp.normalise: out or dots too short");
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS
    double *q = (double *)ob.buf, *d = (double *)db.buf;
    for (Py_ssize_t i = 0; i < n; ++i) {
        const double *src = (const double *)sb[i].buf;
        const Py_ssize_t k = sb[i].len / 32;
        for (Py_ssize_t r = 0; r < k; ++r, q += 4) {
            const double len = norm4(src + 4 * r);
            for (int c = 0; c < 4; ++c)  /* element-wise: vectorised by the compiler or not */
                q[c] = src[4 * r + c] / len;
        }
    }
    q = (double *)ob.buf;
    for (Py_ssize_t r = 0; r + 1 < rows; ++r) {
        const double *a = q + 4 * r, *b = a + 4;
        d[r] = ((a[0] * b[0] + a[1] * b[1]) + a[2] * b[2]) + a[3] * b[3];
    }
    Py_END_ALLOW_THREADS
    Py_INCREF(Py_None);
    ret = Py_None;
done:
    if (ob.obj) PyBuffer_Release(&ob);
    if (db.obj) PyBuffer_Release(&db);
    if (sb)
        for (Py_ssize_t i = 0; i < got; ++i)
            if (sb[i].obj) PyBuffer_Release(&sb[i]);
    PyMem_Free(sb);
    return ret;
}

static PyMethodDef methods[] = {
    {"normalise", py_normalise, METH_VARARGS,
     "normalise(srcs, out, dots) -> None: concatenate and normalise (K, 4) quaternion keys, "
     "and the dot of each row with the next (see _interp.c)."},
    {"sample", py_sample, METH_VARARGS,
     "sample(times, order|None, F, keys, values, aux, meta, NC, outmeta, outs, c0, c1, f0, f1)"
     " -> None\nSample channels [c0, c1) at times order[f0:f1] (or [f0, f1)) into outs "
     "(see _interp.c)."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef mod = {PyModuleDef_HEAD_INIT, "_interp",
                                 "Compiled keyframe sampling (see _interp.c).", -1, methods};

PyMODINIT_FUNC PyInit__interp(void)
{
    PyObject *m = PyModule_Create(&mod);
    if (m && (PyModule_AddIntConstant(m, "KIND_STEP", KIND_STEP) < 0 ||
              PyModule_AddIntConstant(m, "KIND_LERP", KIND_LERP) < 0 ||
              PyModule_AddIntConstant(m, "KIND_SLERP", KIND_SLERP) < 0 ||
              PyModule_AddIntConstant(m, "KIND_CUBIC", KIND_CUBIC) < 0 ||
              PyModule_AddIntConstant(m, "KIND_CUBIC_ROT", KIND_CUBIC_ROT) < 0)) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
