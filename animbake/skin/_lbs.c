/* Compiled linear blend skinning (glTF 2.0 3.7.3 "Skins"), the CPU deformer.
 *
 * One pass over frames [f0, f1) of one primitive: for every vertex, blend
 * the 3x4 skinning matrices of the influences it has (O(influences), not
 * O(joints)), apply to the (morphed) position, likewise the 3x3 normal
 * matrices to the normal (then renormalise), write float32, and check the
 * float32 output for overflow in the same pass.  The GIL is released, so
 * Python threads run disjoint frame ranges on all cores.
 *
 * Arrays come in through the buffer protocol (no numpy headers needed to
 * build).  Shapes (C order):
 *   out_pos  (F, V, 3) f32  written       out_nrm (F, V, 3) f32 or None
 *   pos      (V, 3) or (F, V, 3) f32       nrm     same, or None
 *   joints   (V, K) i32 < J                weights (V, K) f32 (normalised)
 *   mats     (F, J, 12) f32: rows 0-2 of jointWorld * inverseBind
 *   nmats    (F, J, 12) f32: inverse-transpose 3x3 rows padded to 4, or None
 * Returns -1, or the index f * V + v of the first vertex (lowest frame,
 * then lowest vertex) whose position is not finite in float32.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

/* 4-wide float vectors (GCC/Clang vector extensions: SSE on x86-64, NEON on
 * arm64, plain code elsewhere); one per matrix row. */
typedef float v4 __attribute__((vector_size(16)));
static inline v4 ld4(const float *p) { v4 r; memcpy(&r, p, 16); return r; }

static long long skin_range(float *out_pos, float *out_nrm, const float *pos, int pos_frames,
                            const float *nrm, int nrm_frames, const int32_t *joints,
                            const float *weights, int K, const float *mats, const float *nmats,
                            Py_ssize_t V, Py_ssize_t J, Py_ssize_t f0, Py_ssize_t f1)
{
    long long bad = -1;
    for (Py_ssize_t f = f0; f < f1; ++f) {
        const float *M = mats + f * J * 12;
        const float *N = nmats ? nmats + f * J * 12 : NULL;
        const float *P = pos + (pos_frames ? f * V * 3 : 0);
        const float *Q = nrm ? nrm + (nrm_frames ? f * V * 3 : 0) : NULL;
        float *op = out_pos + f * V * 3;
        float *on = out_nrm ? out_nrm + f * V * 3 : NULL;
        for (Py_ssize_t v = 0; v < V; ++v) {
            v4 r0 = {0}, r1 = {0}, r2 = {0};
            v4 n0 = {0}, n1 = {0}, n2 = {0};
            const int32_t *jv = joints + v * K;
            const float *wv = weights + v * K;
            /* no branch on zero weights: skinning matrices are finite (checked
             * before), so w = 0 adds exactly 0 */
            for (int k = 0; k < K; ++k) {
                const float w = wv[k];
                const float *m = M + (Py_ssize_t)jv[k] * 12;
                r0 += w * ld4(m);
                r1 += w * ld4(m + 4);
                r2 += w * ld4(m + 8);
            }
            if (N) {
                for (int k = 0; k < K; ++k) {
                    const float w = wv[k];
                    const float *q = N + (Py_ssize_t)jv[k] * 12;
                    n0 += w * ld4(q);
                    n1 += w * ld4(q + 4);
                    n2 += w * ld4(q + 8);
                }
            }
            float r[12];
            memcpy(r, &r0, 16); memcpy(r + 4, &r1, 16); memcpy(r + 8, &r2, 16);
            float n[12];
            memcpy(n, &n0, 16); memcpy(n + 4, &n1, 16); memcpy(n + 8, &n2, 16);
            float x = P[3 * v], y = P[3 * v + 1], z = P[3 * v + 2];
            float a = r[0] * x + r[1] * y + r[2] * z + r[3];
            float b = r[4] * x + r[5] * y + r[6] * z + r[7];
            float c = r[8] * x + r[9] * y + r[10] * z + r[11];
            op[3 * v] = a; op[3 * v + 1] = b; op[3 * v + 2] = c;
            /* NaN fails every comparison: one test covers NaN, inf and overflow */
            if (bad < 0 && !(fabsf(a) <= FLT_MAX && fabsf(b) <= FLT_MAX && fabsf(c) <= FLT_MAX))
                bad = (long long)f * V + v;
            if (on) {
                float nx = Q[3 * v], ny = Q[3 * v + 1], nz = Q[3 * v + 2];
                float u = n[0] * nx + n[1] * ny + n[2] * nz;
                float s = n[4] * nx + n[5] * ny + n[6] * nz;
                float t = n[8] * nx + n[9] * ny + n[10] * nz;
                float l = sqrtf(u * u + s * s + t * t);
                if (l > 0.0f) { u /= l; s /= l; t /= l; }
                on[3 * v] = u; on[3 * v + 1] = s; on[3 * v + 2] = t;
            }
        }
    }
    return bad;
}

static int need(Py_buffer *b, Py_ssize_t bytes, const char *what)
{
    if (b->len < bytes) {
        PyErr_Format(PyExc_ValueError, "_lbs.skin: %s has %zd bytes, needs %zd", what, b->len,
                     bytes);
        return 0;
    }
    return 1;
}

static PyObject *py_skin(PyObject *self, PyObject *args)
{
    Py_buffer op = {0}, on = {0}, p = {0}, q = {0}, jb = {0}, wb = {0}, mb = {0}, nb = {0};
    PyObject *on_o, *q_o, *nb_o;
    int pf, qf, K;
    Py_ssize_t V, J, F, f0, f1;
    if (!PyArg_ParseTuple(args, "w*Oy*iOiy*y*iy*Onnnnn", &op, &on_o, &p, &pf, &q_o, &qf, &jb,
                          &wb, &K, &mb, &nb_o, &V, &J, &F, &f0, &f1))
        return NULL;
    PyObject *ret = NULL;
    int has_n = on_o != Py_None && q_o != Py_None && nb_o != Py_None;
    if (has_n) {
        if (PyObject_GetBuffer(on_o, &on, PyBUF_WRITABLE) < 0) goto done;
        if (PyObject_GetBuffer(q_o, &q, PyBUF_SIMPLE) < 0) goto done;
        if (PyObject_GetBuffer(nb_o, &nb, PyBUF_SIMPLE) < 0) goto done;
    }
    if (!(f0 >= 0 && f0 <= f1 && f1 <= F && K >= 0)) {
        PyErr_SetString(PyExc_ValueError, "_lbs.skin: bad frame range");
        goto done;
    }
    if (!need(&op, F * V * 12, "out_pos") || !need(&p, (pf ? F : 1) * V * 12, "pos") ||
        !need(&jb, V * K * 4, "joints") || !need(&wb, V * K * 4, "weights") ||
        !need(&mb, F * J * 48, "mats"))
        goto done;
    if (has_n && (!need(&on, F * V * 12, "out_nrm") || !need(&q, (qf ? F : 1) * V * 12, "nrm") ||
                  !need(&nb, F * J * 48, "nmats")))
        goto done;
    {
        const int32_t *j = (const int32_t *)jb.buf;
        for (Py_ssize_t i = 0; i < V * K; ++i)
            if (j[i] < 0 || j[i] >= J) {
                PyErr_Format(PyExc_ValueError, "_lbs.skin: joint index %d out of range", j[i]);
                goto done;
            }
    }
    long long bad;
    Py_BEGIN_ALLOW_THREADS
    bad = skin_range((float *)op.buf, has_n ? (float *)on.buf : NULL, (const float *)p.buf, pf,
                     has_n ? (const float *)q.buf : NULL, qf, (const int32_t *)jb.buf,
                     (const float *)wb.buf, K, (const float *)mb.buf,
                     has_n ? (const float *)nb.buf : NULL, V, J, f0, f1);
    Py_END_ALLOW_THREADS
    ret = PyLong_FromLongLong(bad);
done:
    PyBuffer_Release(&op); PyBuffer_Release(&p); PyBuffer_Release(&jb); PyBuffer_Release(&wb);
    PyBuffer_Release(&mb);
    if (on.obj) PyBuffer_Release(&on);
    if (q.obj) PyBuffer_Release(&q);
    if (nb.obj) PyBuffer_Release(&nb);
    return ret;
}

static PyMethodDef methods[] = {
    {"skin", py_skin, METH_VARARGS,
     "skin(out_pos, out_nrm|None, pos, pos_per_frame, nrm|None, nrm_per_frame, joints, "
     "weights, K, mats, nmats|None, V, J, F, f0, f1) -> -1 or first non-finite f*V+v"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef mod = {PyModuleDef_HEAD_INIT, "_lbs",
                                 "Compiled linear blend skinning (see _lbs.c).", -1, methods};

PyMODINIT_FUNC PyInit__lbs(void) { return PyModule_Create(&mod); }
