/* Compiled skeleton evaluation: local TRS -> world matrices -> skinning
 * matrices, the CPU path of every evaluation (animbake.evaluate).
 *
 * world(): one pass over frames [f0, f1).  For every node in parents-first
 * order, its local matrix is T * R * S of the pose (glTF 2.0 3.5.2; the
 * quaternion normalised by folding 1/|q|^2 into the factor 2, exactly like
 * transforms.quat_to_matrix; |q| = 0 gives the identity rotation), or its
 * rest matrix, unchanged, when the clip does not animate it; its world
 * matrix is its parent's world matrix times its local matrix (3.5.3).  The
 * same pass checks that every world value is a finite float32.
 *
 * skin(): ``world[:, joints] @ inverse_bind`` (3.7.3 "Skins") for frames
 * [f0, f1), checked the same way, optionally also written as the float32
 * rows 0-2 (F, J, 12) that the compiled skinning kernel (_lbs.c) reads.
 *
 * Matrix products are full 4x4 products summed in index order
 * (c_ij = ((a_i0 b_0j + a_i1 b_1j) + a_i2 b_2j) + a_i3 b_3j), so the result of a
 * frame never depends on the frame range or thread it was computed in.
 * The GIL is released: Python threads run disjoint frame ranges.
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
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

/* 2-wide double vectors (GCC/Clang vector extensions: SSE2 on x86-64, NEON
 * on arm64, plain code elsewhere); two per matrix row. */
typedef double v2d __attribute__((vector_size(16)));
typedef int64_t v2i __attribute__((vector_size(16)));
static inline v2d ld2(const double *p) { v2d r; memcpy(&r, p, 16); return r; }
static inline void st2(double *p, v2d v) { memcpy(p, &v, 16); }

/* out = a @ b, 4x4 row-major: row i of out = sum_k a_ik * (row k of b), summed
 * in index order; out may not alias a or b */
static inline void mul4(double *restrict out, const double *a, const double *b)
{
    const v2d b0l = ld2(b), b0h = ld2(b + 2), b1l = ld2(b + 4), b1h = ld2(b + 6);
    const v2d b2l = ld2(b + 8), b2h = ld2(b + 10), b3l = ld2(b + 12), b3h = ld2(b + 14);
    for (int i = 0; i < 4; ++i) {
        const double a0 = a[4 * i], a1 = a[4 * i + 1], a2 = a[4 * i + 2], a3 = a[4 * i + 3];
        st2(out + 4 * i, a0 * b0l + a1 * b1l + a2 * b2l + a3 * b3l);
        st2(out + 4 * i + 2, a0 * b0h + a1 * b1h + a2 * b2h + a3 * b3h);
    }
}

/* 1 when every value is within float32 range: |v| <= FLT_MAX, which NaN fails
 * (the test check_finite makes) */
static inline int ok16(const double *m)
{
    const v2i abs = {INT64_MAX, INT64_MAX};
    const v2d lim = {FLT_MAX, FLT_MAX};
    v2i ok = ((v2d)((v2i)ld2(m) & abs) <= lim);
    for (int i = 2; i < 16; i += 2)
        ok &= ((v2d)((v2i)ld2(m + i) & abs) <= lim);
    return (ok[0] & ok[1]) != 0;
}

/* T * R * S (transforms.compose_trs, same operations in the same order) */
static inline void compose(double *restrict m, const double *t, const double *q,
                           const double *sc)
{
    const double x = q[0], y = q[1], z = q[2], w = q[3];
    /* summed as numpy's einsum sums 4 values (two 2-wide lanes, then across):
     * the same |q|^2 bit for bit */
    const double n2 = (x * x + z * z) + (y * y + w * w);
    const double s = 2.0 / (n2 > 0 ? n2 : 1.0); /* NaN > 0 is false, as in np.where */
    const double xs = x * s, ys = y * s, zs = z * s;
    m[0] = (1 - (y * ys + z * zs)) * sc[0];
    m[1] = (x * ys - w * zs) * sc[1];
    m[2] = (x * zs + w * ys) * sc[2];
    m[3] = t[0];
    m[4] = (x * ys + w * zs) * sc[0];
    m[5] = (1 - (x * xs + z * zs)) * sc[1];
    m[6] = (y * zs - w * xs) * sc[2];
    m[7] = t[1];
    m[8] = (x * zs - w * ys) * sc[0];
    m[9] = (y * zs + w * xs) * sc[1];
    m[10] = (1 - (x * xs + y * ys)) * sc[2];
    m[11] = t[2];
    m[12] = 0.0; m[13] = 0.0; m[14] = 0.0; m[15] = 1.0;
}

static long long world_range(double *world, const double *t, const double *r, const double *s,
                             const uint8_t *animated, const double *rest,
                             const int32_t *parents, const int32_t *order, Py_ssize_t N,
                             Py_ssize_t f0, Py_ssize_t f1)
{
    for (Py_ssize_t f = f0; f < f1; ++f) {
        double *W = world + f * N * 16;
        const double *T = t + f * N * 3, *R = r + f * N * 4, *S = s + f * N * 3;
        Py_ssize_t bad = N;
        for (Py_ssize_t i = 0; i < N; ++i) {
            const Py_ssize_t k = order[i];
            const int32_t p = parents[k];
            double *out = W + k * 16;
            double local[16];
            const double *L = rest + k * 16;
            if (animated[k]) {
                compose(p < 0 ? out : local, T + 3 * k, R + 4 * k, S + 3 * k);
                L = local;
            } else if (p < 0) {
                memcpy(out, L, 16 * sizeof(double));
            }
            if (p >= 0)
                mul4(out, W + (Py_ssize_t)p * 16, L);
            if (!ok16(out) && k < bad)
                bad = k;
        }
        if (bad < N)
            return (long long)f * N + bad;
    }
    return -1;
}

static long long skin_range(double *mats, float *rows, const double *world,
                            const int32_t *joints, const double *ibind, Py_ssize_t N,
                            Py_ssize_t J, Py_ssize_t f0, Py_ssize_t f1)
{
    for (Py_ssize_t f = f0; f < f1; ++f) {
        const double *W = world + f * N * 16;
        double *M = mats + f * J * 16;
        float *RW = rows ? rows + f * J * 12 : NULL;
        Py_ssize_t bad = J;
        for (Py_ssize_t j = 0; j < J; ++j) {
            double *m = M + j * 16;
            mul4(m, W + (Py_ssize_t)joints[j] * 16, ibind + j * 16);
            if (RW)
                for (int e = 0; e < 12; ++e)
                    RW[j * 12 + e] = (float)m[e];
            if (bad == J && !ok16(m))
                bad = j;
        }
        if (bad < J)
            return (long long)f * J + bad;
    }
    return -1;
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
