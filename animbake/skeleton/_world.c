/* Compiled skeleton evaluation: local TRS -> world matrices -> skinning
 * matrices, the CPU path of every evaluation (animbake.evaluate).
 *
 * world(): one pass over frames [f0, f1).  For every node in parents-first
 * order, its local matrix is T * R * S of the pose (glTF 2.0 3.5.2; the
 * quaternion normalised by folding 1/|q|^2 into the factor 2, exactly like
 * quaternion.quat_to_matrix; |q| = 0 gives the identity rotation), or its
 * rest matrix, unchanged, when the clip does not animate it; its world
 * matrix is its parent's world matrix times its local matrix (3.5.3).  The
 * same pass checks that every world value is a finite float32.
 *
 * skin(): ``world[:, joints] @ inverse_bind`` (3.7.3 "Skins") for frames
 * [f0, f1), checked the same way, optionally also written as the float32
 * rows 0-2 (F, J, 12) that the compiled skinning kernel (_lbs.c) reads.
 *
 * Matrix products are 4x4 products summed in index order
 * (c_ij = ((a_i0 b_0j + a_i1 b_1j) + a_i2 b_2j) + a_i3 b_3j; for an animated
 * local matrix, whose last row is 0 0 0 1, the zero terms are left out), and
 * no multiply-add is fused, so the result of a frame never depends on the
 * frame range or thread it was computed in, and the local matrices equal
 * numpy's bit for bit.  The GIL is released: Python threads run disjoint
 * frame ranges.
 *
 * Arrays come in through the buffer protocol (C-contiguous, dtype checked
 * from the buffer format; no numpy headers needed).  Shapes (C order):
 *   world   (F, N, 4, 4) f64 written
 *   t (F, N, 3) f64, r (F, N, 4) f64 (x, y, z, w), s (F, N, 3) f64
 *   animated (N,) bool/u8, rest (N, 4, 4) f64, parents (N,) i32 (-1: root),
 *   order (N,) i32: a permutation of 0..N-1 with parents before children
 *   mats (F, J, 4, 4) f64 written, rows (F, J, 12) f32 written or None,
 *   joints (J,) i32 < N, inverse_bind (J, 4, 4) f64
 * Both return -1, or the index f * X + x of the first matrix (lowest frame,
 * then lowest node / joint index: the order check_finite reports) with a
 * value that is not finite in float32.  Computation stops after the frame
 * where that happens (the caller raises).
 */
#if defined(__clang__)
#pragma clang fp contract(off)
#elif defined(__GNUC__)
#pragma GCC optimize("fp-contract=off") /* no fused a * b + c (arm64 has FMA) */
#endif
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

/* ANIMBAKE_PORTABLE (defined by the build, or where the compiler has no
 * GCC/Clang vector extensions, e.g. MSVC) selects plain C99 pairs of doubles:
 * the same element-wise operations in the same order, so both paths give the
 * same results bit for bit (tests/skeleton/test_portable.py). */
#if !defined(ANIMBAKE_PORTABLE) && !(defined(__GNUC__) || defined(__clang__))
#define ANIMBAKE_PORTABLE 1
#endif

#ifndef ANIMBAKE_PORTABLE
/* 2-wide double vectors (GCC/Clang vector extensions: SSE2 on x86-64, NEON
 * on arm64, plain code elsewhere); two per matrix row. */
typedef double v2d __attribute__((vector_size(16)));
typedef int64_t v2i __attribute__((vector_size(16)));
static inline v2d V2(double a, double b) { v2d r = {a, b}; return r; }
static inline v2d add2(v2d a, v2d b) { return a + b; }
static inline v2d mul2(v2d a, v2d b) { return a * b; }
static inline v2d smul2(double s, v2d b) { return s * b; }
#else
typedef struct { double e[2]; } v2d;
static inline v2d V2(double a, double b) { v2d r; r.e[0] = a; r.e[1] = b; return r; }
static inline v2d add2(v2d a, v2d b) { return V2(a.e[0] + b.e[0], a.e[1] + b.e[1]); }
static inline v2d mul2(v2d a, v2d b) { return V2(a.e[0] * b.e[0], a.e[1] * b.e[1]); }
static inline v2d smul2(double s, v2d b) { return V2(s * b.e[0], s * b.e[1]); }
#endif
static inline v2d ld2(const double *p) { v2d r; memcpy(&r, p, 16); return r; }
static inline void st2(double *p, v2d v) { memcpy(p, &v, 16); }

/* A 4x4 row-major matrix as 8 vectors (rows 0-3, low and high halves), kept in
 * registers between the local matrix, the product and the check. */
typedef struct { v2d v[8]; } m4;
/* Rows 0-2 of an affine matrix (row 3 is 0 0 0 1) as 6 vectors. */
typedef struct { v2d v[6]; } m3;

static inline m4 load4(const double *m)
{
    m4 r;
    for (int i = 0; i < 8; ++i)
        r.v[i] = ld2(m + 2 * i);
    return r;
}

static inline void put4(double *out, m4 m)
{
    for (int i = 0; i < 8; ++i)
        st2(out + 2 * i, m.v[i]);
}

/* a @ b: row i = sum_k a_ik * (row k of b), summed in index order */
static inline m4 mul4(const double *a, m4 b)
{
    m4 r;
    for (int i = 0; i < 4; ++i) {
        const double a0 = a[4 * i], a1 = a[4 * i + 1], a2 = a[4 * i + 2], a3 = a[4 * i + 3];
        r.v[2 * i] = add2(add2(add2(smul2(a0, b.v[0]), smul2(a1, b.v[2])), smul2(a2, b.v[4])),
                          smul2(a3, b.v[6]));
        r.v[2 * i + 1] = add2(add2(add2(smul2(a0, b.v[1]), smul2(a1, b.v[3])),
                                   smul2(a2, b.v[5])), smul2(a3, b.v[7]));
    }
    return r;
}

/* a @ b for b affine; the terms a_i3 * b_3j with b_3j = 0 are left out (they
 * add zero; when a_i3 is not finite, column 3 of the product is not finite
 * either, so the finiteness check says the same) */
static inline m4 mul4_affine(const double *a, m3 b)
{
    m4 r;
    for (int i = 0; i < 4; ++i) {
        const double a0 = a[4 * i], a1 = a[4 * i + 1], a2 = a[4 * i + 2], a3 = a[4 * i + 3];
        r.v[2 * i] = add2(add2(smul2(a0, b.v[0]), smul2(a1, b.v[2])), smul2(a2, b.v[4]));
        r.v[2 * i + 1] = add2(add2(add2(smul2(a0, b.v[1]), smul2(a1, b.v[3])),
                                   smul2(a2, b.v[5])), V2(0.0, a3));
    }
    return r;
}

static inline m4 affine4(m3 m)
{
    m4 r;
    for (int i = 0; i < 6; ++i)
        r.v[i] = m.v[i];
    r.v[6] = V2(0.0, 0.0);
    r.v[7] = V2(0.0, 1.0);
    return r;
}

/* 1 when every value is within float32 range: |v| <= FLT_MAX, which NaN fails
 * (the test check_finite makes) */
static inline int ok4(m4 m)
{
#ifndef ANIMBAKE_PORTABLE
    const v2i abs = {INT64_MAX, INT64_MAX};
    const v2d lim = {FLT_MAX, FLT_MAX};
    v2i ok = (v2d)((v2i)m.v[0] & abs) <= lim;
    for (int i = 1; i < 8; ++i)
        ok &= (v2d)((v2i)m.v[i] & abs) <= lim;
    return (ok[0] & ok[1]) != 0;
#else
    int ok = 1;
    for (int i = 0; i < 8; ++i)
        ok &= (fabs(m.v[i].e[0]) <= FLT_MAX) & (fabs(m.v[i].e[1]) <= FLT_MAX);
    return ok;
#endif
}

/* T * R * S (transforms.compose_trs, same operations in the same order) */
static inline m3 compose(const double *t, const double *q, const double *sc)
{
    const double x = q[0], y = q[1], z = q[2], w = q[3];
    /* summed as numpy's einsum sums 4 values (two 2-wide lanes, then across):
     * the same |q|^2 bit for bit */
    const double n2 = (x * x + z * z) + (y * y + w * w);
    const double s = 2.0 / (n2 > 0 ? n2 : 1.0); /* NaN > 0 is false, as in np.where */
    const double xs = x * s, ys = y * s, zs = z * s;
    const v2d s01 = V2(sc[0], sc[1]);
    m3 m;
    m.v[0] = mul2(V2(1 - (y * ys + z * zs), x * ys - w * zs), s01);
    m.v[1] = V2((x * zs + w * ys) * sc[2], t[0]);
    m.v[2] = mul2(V2(x * ys + w * zs, 1 - (x * xs + z * zs)), s01);
    m.v[3] = V2((y * zs - w * xs) * sc[2], t[1]);
    m.v[4] = mul2(V2(x * zs - w * ys, y * zs + w * xs), s01);
    m.v[5] = V2((1 - (x * xs + y * ys)) * sc[2], t[2]);
    return m;
}

/* One frame: W (N, 16) written, nodes in `order`; the lowest bad node, or N. */
static inline Py_ssize_t world_frame(double *W, const double *T, const double *R,
                                     const double *S, const uint8_t *animated,
                                     const double *rest, const int32_t *parents,
                                     const int32_t *order, Py_ssize_t N)
{
    Py_ssize_t bad = N;
    for (Py_ssize_t i = 0; i < N; ++i) {
        const Py_ssize_t k = order[i];
        const int32_t p = parents[k];
        m4 m;
        if (animated[k]) {
            const m3 L = compose(T + 3 * k, R + 4 * k, S + 3 * k);
            m = p >= 0 ? mul4_affine(W + (Py_ssize_t)p * 16, L) : affine4(L);
        } else {
            m = load4(rest + k * 16);  /* the rest matrix, exactly */
            if (p >= 0)
                m = mul4(W + (Py_ssize_t)p * 16, m);
        }
        put4(W + k * 16, m);
        if (!ok4(m) && k < bad)
            bad = k;
    }
    return bad;
}

static long long world_range(double *world, const double *t, const double *r, const double *s,
                             const uint8_t *animated, const double *rest,
                             const int32_t *parents, const int32_t *order, Py_ssize_t N,
                             Py_ssize_t f0, Py_ssize_t f1)
{
    for (Py_ssize_t f = f0; f < f1; ++f) {
        const Py_ssize_t bad = world_frame(world + f * N * 16, t + f * N * 3, r + f * N * 4,
                                           s + f * N * 3, animated, rest, parents, order, N);
        if (bad < N)
            return (long long)f * N + bad;
    }
    return -1;
}

static long long skin_range(double *mats, float *rows, const double *world,
                            const int32_t *joints, const double *ibind, Py_ssize_t N,
                            Py_ssize_t J, Py_ssize_t f0, Py_ssize_t f1)
{
    long long ret = -1;
    for (Py_ssize_t f = f0; f < f1 && ret < 0; ++f) {
        const double *W = world + f * N * 16;
        double *M = mats + f * J * 16;
        float *RW = rows ? rows + f * J * 12 : NULL;
        for (Py_ssize_t j = 0; j < J; ++j) {
            const m4 m = mul4(W + (Py_ssize_t)joints[j] * 16, load4(ibind + j * 16));
            put4(M + j * 16, m);
            if (RW) {
                double d[12];
                memcpy(d, m.v, sizeof d);
                for (int e = 0; e < 12; ++e)
                    RW[j * 12 + e] = (float)d[e];
            }
            if (ret < 0 && !ok4(m))
                ret = (long long)f * J + j;
        }
    }
    return ret;
}

/* -- argument checking ------------------------------------------------------ */

/* Get a C-contiguous buffer of `count` items of format `fmt` (any of the
 * characters in it, native byte order); anything else is a ValueError. */
static int get(PyObject *o, Py_buffer *b, const char *fmt, Py_ssize_t itemsize,
               Py_ssize_t count, int writable, const char *fn, const char *what)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(o, b, flags) < 0) {
        PyErr_Clear();
        b->obj = NULL;
        PyErr_Format(PyExc_ValueError, "_world.%s: %s must be a C-contiguous%s buffer", fn,
                     what, writable ? " writable" : "");
        return 0;
    }
    const char *f = b->format ? b->format : "B";
    if (*f == '@' || *f == '=' || (PY_LITTLE_ENDIAN && *f == '<') ||
        (!PY_LITTLE_ENDIAN && *f == '>'))
        ++f;
    if (!(f[0] && !f[1] && strchr(fmt, f[0]) && b->itemsize == itemsize)) {
        PyErr_Format(PyExc_ValueError, "_world.%s: %s has format '%s', needs '%c'", fn, what,
                     b->format ? b->format : "B", fmt[0]);
        return 0;
    }
    if (b->len != count * itemsize) {
        PyErr_Format(PyExc_ValueError, "_world.%s: %s has %zd bytes, needs %zd", fn, what,
                     b->len, count * itemsize);
        return 0;
    }
    return 1;
}

static void release(Py_buffer *b, int n)
{
    for (int i = 0; i < n; ++i)
        if (b[i].obj)
            PyBuffer_Release(&b[i]);
}

/* F * N * 16 doubles must be addressable */
static int sizes_ok(Py_ssize_t F, Py_ssize_t N, Py_ssize_t f0, Py_ssize_t f1, const char *fn)
{
    if (F < 0 || N < 0 || (N > 0 && F > PY_SSIZE_T_MAX / 128 / N)) {
        PyErr_Format(PyExc_ValueError, "_world.%s: bad sizes", fn);
        return 0;
    }
    if (!(f0 >= 0 && f0 <= f1 && f1 <= F)) {
        PyErr_Format(PyExc_ValueError, "_world.%s: bad frame range [%zd, %zd) of %zd", fn, f0,
                     f1, F);
        return 0;
    }
    return 1;
}

static PyObject *py_world(PyObject *self, PyObject *args)
{
    PyObject *o[8];
    Py_ssize_t F, N, f0, f1;
    if (!PyArg_ParseTuple(args, "OOOOOOOOnnnn", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                          &o[6], &o[7], &F, &N, &f0, &f1))
        return NULL;
    Py_buffer b[8];
    memset(b, 0, sizeof b);
    PyObject *ret = NULL;
    if (!sizes_ok(F, N, f0, f1, "world"))
        return NULL;
    if (!get(o[0], &b[0], "d", 8, F * N * 16, 1, "world", "world") ||
        !get(o[1], &b[1], "d", 8, F * N * 3, 0, "world", "translation") ||
        !get(o[2], &b[2], "d", 8, F * N * 4, 0, "world", "rotation") ||
        !get(o[3], &b[3], "d", 8, F * N * 3, 0, "world", "scale") ||
        !get(o[4], &b[4], "?B", 1, N, 0, "world", "animated") ||
        !get(o[5], &b[5], "d", 8, N * 16, 0, "world", "rest") ||
        !get(o[6], &b[6], "il", 4, N, 0, "world", "parents") ||
        !get(o[7], &b[7], "il", 4, N, 0, "world", "order"))
        goto done;
    {
        /* order: a permutation of 0..N-1 visiting every parent before its children */
        const int32_t *par = (const int32_t *)b[6].buf, *ord = (const int32_t *)b[7].buf;
        uint8_t *seen = PyMem_Calloc(N ? N : 1, 1);
        if (!seen) {
            PyErr_NoMemory();
            goto done;
        }
        for (Py_ssize_t i = 0; i < N; ++i) {
            const int32_t k = ord[i];
            const char *why = NULL;
            if (k < 0 || k >= N || seen[k])
                why = "order is not a permutation of the nodes";
            else if (par[k] < -1 || par[k] >= N)
                why = "parent index out of range";
            else if (par[k] >= 0 && !seen[par[k]])
                why = "order visits a child before its parent";
            if (why) {
                PyMem_Free(seen);
                PyErr_Format(PyExc_ValueError, "_world.world: %s (order[%zd] = %d)", why, i,
                             (int)k);
                goto done;
            }
            seen[k] = 1;
        }
        PyMem_Free(seen);
    }
    long long bad;
    Py_BEGIN_ALLOW_THREADS
    bad = world_range((double *)b[0].buf, (const double *)b[1].buf, (const double *)b[2].buf,
                      (const double *)b[3].buf, (const uint8_t *)b[4].buf,
                      (const double *)b[5].buf, (const int32_t *)b[6].buf,
                      (const int32_t *)b[7].buf, N, f0, f1);
    Py_END_ALLOW_THREADS
    ret = PyLong_FromLongLong(bad);
done:
    release(b, 8);
    return ret;
}

static PyObject *py_skin(PyObject *self, PyObject *args)
{
    PyObject *o[5];
    Py_ssize_t F, N, J, f0, f1;
    if (!PyArg_ParseTuple(args, "OOOOOnnnnn", &o[0], &o[1], &o[2], &o[3], &o[4], &F, &N, &J,
                          &f0, &f1))
        return NULL;
    Py_buffer b[5];
    memset(b, 0, sizeof b);
    PyObject *ret = NULL;
    if (!sizes_ok(F, N, f0, f1, "skin") || !sizes_ok(F, J, f0, f1, "skin"))
        return NULL;
    int has_rows = o[1] != Py_None;
    if (!get(o[0], &b[0], "d", 8, F * J * 16, 1, "skin", "mats") ||
        (has_rows && !get(o[1], &b[1], "f", 4, F * J * 12, 1, "skin", "rows")) ||
        !get(o[2], &b[2], "d", 8, F * N * 16, 0, "skin", "world") ||
        !get(o[3], &b[3], "il", 4, J, 0, "skin", "joints") ||
        !get(o[4], &b[4], "d", 8, J * 16, 0, "skin", "inverse_bind"))
        goto done;
    {
        const int32_t *jt = (const int32_t *)b[3].buf;
        for (Py_ssize_t j = 0; j < J; ++j)
            if (jt[j] < 0 || jt[j] >= N) {
                PyErr_Format(PyExc_ValueError, "_world.skin: joints[%zd] = %d is not a node "
                             "index (%zd nodes)", j, (int)jt[j], N);
                goto done;
            }
    }
    long long bad;
    Py_BEGIN_ALLOW_THREADS
    bad = skin_range((double *)b[0].buf, has_rows ? (float *)b[1].buf : NULL,
                     (const double *)b[2].buf, (const int32_t *)b[3].buf,
                     (const double *)b[4].buf, N, J, f0, f1);
    Py_END_ALLOW_THREADS
    ret = PyLong_FromLongLong(bad);
done:
    release(b, 5);
    return ret;
}

static PyMethodDef methods[] = {
    {"world", py_world, METH_VARARGS,
     "world(world, t, r, s, animated, rest, parents, order, F, N, f0, f1) -> -1 or the "
     "first f*N+node whose world matrix is not finite in float32"},
    {"skin", py_skin, METH_VARARGS,
     "skin(mats, rows|None, world, joints, inverse_bind, F, N, J, f0, f1) -> -1 or the first "
     "f*J+j whose skinning matrix is not finite in float32"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef mod = {PyModuleDef_HEAD_INIT, "_world",
                                 "Compiled skeleton evaluation (see _world.c).", -1, methods};

PyMODINIT_FUNC PyInit__world(void) { return PyModule_Create(&mod); }
