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
#include <stdlib.h>
#include <string.h>

/* ANIMBAKE_PORTABLE (defined by the build, or where the compiler has no
 * GCC/Clang vector extensions, e.g. MSVC) selects plain C99: the same
 * element-wise float operations in the same order, one lane at a time, so
 * both paths give the same results bit for bit (tests/skin/test_portable.py). */
#if !defined(ANIMBAKE_PORTABLE) && !(defined(__GNUC__) || defined(__clang__))
#define ANIMBAKE_PORTABLE 1
#endif

#ifndef ANIMBAKE_PORTABLE
/* 4-wide float vectors (GCC/Clang vector extensions: SSE on x86-64, NEON on
 * arm64, plain code elsewhere); one per matrix row. */
typedef float v4 __attribute__((vector_size(16)));
static inline v4 ld4(const float *p) { v4 r; memcpy(&r, p, 16); return r; }
#endif

/* out[12] = sum_k w[k] * M[j[k]] over one vertex's K influences (3x4 rows) */
static inline void blend12(float *out, const float *M, const int32_t *jv, const float *wv,
                           int K)
{
#ifndef ANIMBAKE_PORTABLE
    v4 r0 = {0}, r1 = {0}, r2 = {0};
    /* no branch on zero weights: the matrices are finite (checked before),
     * so w = 0 adds exactly 0 */
    for (int k = 0; k < K; ++k) {
        const float w = wv[k];
        const float *m = M + (Py_ssize_t)jv[k] * 12;
        r0 += w * ld4(m);
        r1 += w * ld4(m + 4);
        r2 += w * ld4(m + 8);
    }
    memcpy(out, &r0, 16); memcpy(out + 4, &r1, 16); memcpy(out + 8, &r2, 16);
#else
    float r[12] = {0};
    for (int k = 0; k < K; ++k) {
        const float w = wv[k];
        const float *m = M + (Py_ssize_t)jv[k] * 12;
        for (int i = 0; i < 12; ++i)
            r[i] += w * m[i];
    }
    memcpy(out, r, sizeof r);
#endif
}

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
            const int32_t *jv = joints + v * K;
            const float *wv = weights + v * K;
            float r[12], n[12];
            blend12(r, M, jv, wv, K);
            if (N) blend12(n, N, jv, wv, K);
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


/* The vertex error between two deformations of one primitive (key reduction,
 * baking/measure.py): for every frame f in [f0, f1) and vertex v,
 *   e = | sum_k w_k A_f[j_k] pa_v  -  sum_k w_k B_f[j_k] pb_v |
 * with the skinning matrices A_f[j] = WA_f[node_j] * IB_j (glTF 2.0 3.7.3)
 * formed here from the two sides' world matrices, without writing either
 * deformation.  When both sides share a static position (no morph targets)
 * the blend of A - B (differences in float64, blended in float32) is applied
 * once; otherwise both blends are float64.  Writes the per-frame max of e
 * into out_max[f] and, when hist is given, counts e into
 * hist[min(B - 1, floor(e * hist_scale))] (the caller gives every thread its
 * own histogram).  A NaN error counts as +inf: it is the max and lands in the
 * last bin.
 *   pa, pb   (V, 3) or (F, V, 3) f64      joints (V, K) i32 < J, weights (V, K) f32
 *   WA, WB   (F, N, 4, 4) f64 world matrices of every node
 *   nodes    (J,) i32 < N: the node of each joint      IB (J, 4, 4) f64 inverse binds
 */
static inline void count_error(double e, double *worst, long long *hist, Py_ssize_t nbins,
                               double hist_scale)
{
    if (!(e == e)) e = INFINITY;
    if (e > *worst) *worst = e;
    if (hist) {
        double b = e * hist_scale;
        Py_ssize_t i = b < (double)(nbins - 1) ? (Py_ssize_t)b : nbins - 1;
        hist[i] += 1;
    }
}

/* rows 0-2 of W * IB (both 4x4 row-major) into out[12] */
static inline void skin_rows(double *out, const double *W, const double *IB)
{
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 4; ++c)
            out[r * 4 + c] = W[r * 4] * IB[c] + W[r * 4 + 1] * IB[4 + c] +
                             W[r * 4 + 2] * IB[8 + c] + W[r * 4 + 3] * IB[12 + c];
}

/* Shared static positions: the per-joint difference A - B = (WA - WB) IB, in
 * float64, then blended in float32 (its rounding is relative to the error
 * itself, not to the coordinates), 4 wide like the skinning pass.  Blocked:
 * a few frames' differences (at most ERR_BLOCK_BYTES) against blocks of
 * vertices that stay in cache, instead of every vertex once per frame. */
#define ERR_BLOCK_BYTES (2 << 20)
#define ERR_VERTEX_BLOCK 2048
#define ERR_HISTS 4
/* With bound (F, J) f64 (the caller's upper bound, per frame and joint, of
 * |(A - B)[j] p| over every vertex p that joint j weighs, float32 rounding
 * included), a vertex's error is at most beta = sum_k |w_k| bound[j_k]; one
 * whose beta is under floor cannot reach floor and is not measured, so the
 * per-frame max is exact wherever it is at least floor (key reduction's
 * accept/reject test; no histogram is kept then). */
static int error_shared(double *out_max, long long *hist, Py_ssize_t nbins, double hist_scale,
                        const double *pa, const int32_t *joints, const float *weights, int K,
                        const double *WA, const double *WB, const int32_t *nodes,
                        const double *IB, Py_ssize_t V, Py_ssize_t J, Py_ssize_t N,
                        Py_ssize_t f0, Py_ssize_t f1, const double *bound, double floor,
                        const long long *mult)
{
    Py_ssize_t per = (J > 0 ? J : 1) * 12;
    Py_ssize_t nf = ERR_BLOCK_BYTES / (per * (Py_ssize_t)sizeof(float));
    if (nf < 1) nf = 1;
    if (nf > f1 - f0) nf = f1 - f0;
    float *D = (float *)malloc((size_t)(nf > 0 ? nf : 1) * per * sizeof(float));
    double *worst = (double *)calloc((size_t)(nf > 0 ? nf : 1), sizeof(double));
    /* the positions in float32 once; the histogram in ERR_HISTS interleaved
     * copies (vertex v counts into copy v % ERR_HISTS), so that neighbouring
     * vertices, whose errors share a bin, do not wait on each other's count */
    float *P = (float *)malloc((size_t)(V > 0 ? V : 1) * 3 * sizeof(float));
    double E[ERR_VERTEX_BLOCK];
    long long *sub = hist ? (long long *)calloc((size_t)nbins * ERR_HISTS, sizeof(long long))
                          : NULL;
    if (!D || !worst || !P || (hist && !sub)) {
        free(D); free(worst); free(P); free(sub);
        return -1;
    }
    for (Py_ssize_t v = 0; v < 3 * V; ++v) P[v] = (float)pa[v];
    for (Py_ssize_t g = f0; g < f1; g += nf) {
        Py_ssize_t n = f1 - g < nf ? f1 - g : nf;
        for (Py_ssize_t i = 0; i < n; ++i) {
            worst[i] = 0.0;
            for (Py_ssize_t j = 0; j < J; ++j) {
                const double *a = WA + ((g + i) * N + nodes[j]) * 16;
                const double *b = WB + ((g + i) * N + nodes[j]) * 16;
                double d[16], r[12];
                for (int q = 0; q < 16; ++q) d[q] = a[q] - b[q];
                skin_rows(r, d, IB + j * 16);
                float *o = D + (i * J + j) * 12;
                for (int q = 0; q < 12; ++q) o[q] = (float)r[q];
            }
        }
        for (Py_ssize_t v0 = 0; v0 < V; v0 += ERR_VERTEX_BLOCK) {
            Py_ssize_t v1 = V - v0 < ERR_VERTEX_BLOCK ? V : v0 + ERR_VERTEX_BLOCK;
            for (Py_ssize_t i = 0; i < n; ++i) {
                const float *Df = D + i * J * 12;
                const double *bf = bound ? bound + (g + i) * J : NULL;
                double w = worst[i];
                for (Py_ssize_t v = v0; v < v1; ++v) {
                    if (bf) {
                        double beta = 0.0;
                        for (int k = 0; k < K; ++k)
                            beta += fabs((double)weights[v * K + k]) * bf[joints[v * K + k]];
                        if (beta < floor) continue;  /* cannot reach floor */
                    }
                    float d[12];
                    blend12(d, Df, joints + v * K, weights + v * K, K);
                    const float x = P[3 * v], y = P[3 * v + 1], z = P[3 * v + 2];
                    const float ex = d[0] * x + d[1] * y + d[2] * z + d[3];
                    const float ey = d[4] * x + d[5] * y + d[6] * z + d[7];
                    const float ez = d[8] * x + d[9] * y + d[10] * z + d[11];
                    const double e = sqrt((double)ex * ex + (double)ey * ey + (double)ez * ez);
                    if (sub)
                        E[v - v0] = e;
                    else
                        count_error(e, &w, NULL, 0, 0.0);
                }
                if (sub)  /* the block's errors counted in a loop of their own */
                    for (Py_ssize_t v = 0; v < v1 - v0; ++v) {
                        double e = E[v];
                        if (!(e == e)) e = INFINITY;
                        if (e > w) w = e;
                        const double b = e * hist_scale;
                        const Py_ssize_t q = b < (double)(nbins - 1) ? (Py_ssize_t)b : nbins - 1;
                        /* a vertex standing for mult copies of itself counts as many */
                        sub[(v % ERR_HISTS) * nbins + q] += mult ? mult[v0 + v] : 1;
                    }
                worst[i] = w;
            }
        }
        for (Py_ssize_t i = 0; i < n; ++i) out_max[g + i] = worst[i];
    }
    if (sub)
        for (Py_ssize_t c = 0; c < ERR_HISTS; ++c)
            for (Py_ssize_t b = 0; b < nbins; ++b) hist[b] += sub[c * nbins + b];
    free(D);
    free(worst);
    free(P);
    free(sub);
    return 0;
}

/* Positions that differ (morph targets): both blends in float64, then the difference. */
static int error_general(double *out_max, long long *hist, Py_ssize_t nbins, double hist_scale,
                         const double *pa, int pa_frames, const double *pb, int pb_frames,
                         const int32_t *joints, const float *weights, int K, const double *WA,
                         const double *WB, const int32_t *nodes, const double *IB,
                         Py_ssize_t V, Py_ssize_t J, Py_ssize_t N, Py_ssize_t f0,
                         Py_ssize_t f1)
{
    double *MA = (double *)malloc((size_t)(J > 0 ? J : 1) * 24 * sizeof(double));
    if (!MA) return -1;
    double *MB = MA + (J > 0 ? J : 1) * 12;
    for (Py_ssize_t f = f0; f < f1; ++f) {
        for (Py_ssize_t j = 0; j < J; ++j) {
            skin_rows(MA + j * 12, WA + (f * N + nodes[j]) * 16, IB + j * 16);
            skin_rows(MB + j * 12, WB + (f * N + nodes[j]) * 16, IB + j * 16);
        }
        const double *P = pa + (pa_frames ? f * V * 3 : 0);
        const double *Q = pb + (pb_frames ? f * V * 3 : 0);
        double worst = 0.0;
        for (Py_ssize_t v = 0; v < V; ++v) {
            const int32_t *jv = joints + v * K;
            const float *wv = weights + v * K;
            double ra[12] = {0}, rb[12] = {0};
            for (int k = 0; k < K; ++k) {
                const double w = wv[k];
                const double *a = MA + (Py_ssize_t)jv[k] * 12;
                const double *b = MB + (Py_ssize_t)jv[k] * 12;
                for (int i = 0; i < 12; ++i) { ra[i] += w * a[i]; rb[i] += w * b[i]; }
            }
            const double x = P[3 * v], y = P[3 * v + 1], z = P[3 * v + 2];
            const double u = Q[3 * v], s = Q[3 * v + 1], t = Q[3 * v + 2];
            const double ex = (ra[0] * x + ra[1] * y + ra[2] * z + ra[3]) -
                              (rb[0] * u + rb[1] * s + rb[2] * t + rb[3]);
            const double ey = (ra[4] * x + ra[5] * y + ra[6] * z + ra[7]) -
                              (rb[4] * u + rb[5] * s + rb[6] * t + rb[7]);
            const double ez = (ra[8] * x + ra[9] * y + ra[10] * z + ra[11]) -
                              (rb[8] * u + rb[9] * s + rb[10] * t + rb[11]);
            count_error(sqrt(ex * ex + ey * ey + ez * ez), &worst, hist, nbins, hist_scale);
        }
        out_max[f] = worst;
    }
    free(MA);
    return 0;
}

static PyObject *py_error(PyObject *self, PyObject *args)
{
    Py_buffer om = {0}, hb = {0}, pa = {0}, pb = {0}, jb = {0}, wb = {0}, ab = {0}, bb = {0},
              nb = {0}, ib = {0}, bd = {0}, mb = {0};
    PyObject *h_o, *pb_o, *bd_o = Py_None, *m_o = Py_None;
    double scale, floor = 0.0;
    int paf, pbf, K;
    Py_ssize_t V, J, N, F, f0, f1;
    if (!PyArg_ParseTuple(args, "w*Ody*iOiy*y*iy*y*y*y*nnnnnn|OdO", &om, &h_o, &scale, &pa,
                          &paf, &pb_o, &pbf, &jb, &wb, &K, &ab, &bb, &nb, &ib, &V, &J, &N, &F,
                          &f0, &f1, &bd_o, &floor, &m_o))
        return NULL;
    PyObject *ret = NULL;
    int same = pb_o == Py_None;
    if (h_o != Py_None && PyObject_GetBuffer(h_o, &hb, PyBUF_WRITABLE) < 0) goto done;
    if (bd_o != Py_None) {
        if (PyObject_GetBuffer(bd_o, &bd, PyBUF_SIMPLE) < 0) goto done;
        if (h_o != Py_None || !same || paf) {
            PyErr_SetString(PyExc_ValueError,
                            "_lbs.error: a bound takes shared static positions and no histogram");
            goto done;
        }
        if (!need(&bd, F * J * 8, "bound")) goto done;
    }
    if (m_o != Py_None) {
        if (PyObject_GetBuffer(m_o, &mb, PyBUF_SIMPLE) < 0) goto done;
        if (!same || paf) {
            PyErr_SetString(PyExc_ValueError,
                            "_lbs.error: multiplicities take shared static positions");
            goto done;
        }
        if (!need(&mb, V * 8, "counts")) goto done;
    }
    if (!same && PyObject_GetBuffer(pb_o, &pb, PyBUF_SIMPLE) < 0) goto done;
    if (!(f0 >= 0 && f0 <= f1 && f1 <= F && K >= 0 && V >= 0 && J >= 0 && N >= 0 &&
          scale >= 0)) {
        PyErr_SetString(PyExc_ValueError, "_lbs.error: bad frame range or sizes");
        goto done;
    }
    if (!need(&om, F * 8, "out_max") || !need(&pa, (paf ? F : 1) * V * 24, "pa") ||
        !need(&jb, V * K * 4, "joints") || !need(&wb, V * K * 4, "weights") ||
        !need(&ab, F * N * 128, "WA") || !need(&bb, F * N * 128, "WB") ||
        !need(&nb, J * 4, "nodes") || !need(&ib, J * 128, "IB"))
        goto done;
    if (!same && !need(&pb, (pbf ? F : 1) * V * 24, "pb")) goto done;
    if (hb.obj && hb.len < 8) {
        PyErr_SetString(PyExc_ValueError, "_lbs.error: empty histogram");
        goto done;
    }
    {
        const int32_t *j = (const int32_t *)jb.buf;
        for (Py_ssize_t i = 0; i < V * K; ++i)
            if (j[i] < 0 || j[i] >= J) {
                PyErr_Format(PyExc_ValueError, "_lbs.error: joint index %d out of range", j[i]);
                goto done;
            }
        const int32_t *n = (const int32_t *)nb.buf;
        for (Py_ssize_t i = 0; i < J; ++i)
            if (n[i] < 0 || n[i] >= N) {
                PyErr_Format(PyExc_ValueError, "_lbs.error: node index %d out of range", n[i]);
                goto done;
            }
    }
    int rc;
    const double *PA = (const double *)pa.buf;
    Py_BEGIN_ALLOW_THREADS
    if (same && !paf)
        rc = error_shared((double *)om.buf, hb.obj ? (long long *)hb.buf : NULL,
                          hb.obj ? hb.len / 8 : 0, scale, PA, (const int32_t *)jb.buf,
                          (const float *)wb.buf, K, (const double *)ab.buf,
                          (const double *)bb.buf, (const int32_t *)nb.buf,
                          (const double *)ib.buf, V, J, N, f0, f1,
                          bd.obj ? (const double *)bd.buf : NULL, floor,
                          mb.obj ? (const long long *)mb.buf : NULL);
    else
        rc = error_general((double *)om.buf, hb.obj ? (long long *)hb.buf : NULL,
                           hb.obj ? hb.len / 8 : 0, scale, PA, paf,
                           same ? PA : (const double *)pb.buf, same ? paf : pbf,
                           (const int32_t *)jb.buf, (const float *)wb.buf, K,
                           (const double *)ab.buf, (const double *)bb.buf,
                           (const int32_t *)nb.buf, (const double *)ib.buf, V, J, N, f0, f1);
    Py_END_ALLOW_THREADS
    if (rc < 0) {
        PyErr_NoMemory();
        goto done;
    }
    Py_INCREF(Py_None);
    ret = Py_None;
done:
    PyBuffer_Release(&om); PyBuffer_Release(&pa); PyBuffer_Release(&jb); PyBuffer_Release(&wb);
    PyBuffer_Release(&ab); PyBuffer_Release(&bb); PyBuffer_Release(&nb); PyBuffer_Release(&ib);
    if (hb.obj) PyBuffer_Release(&hb);
    if (pb.obj) PyBuffer_Release(&pb);
    if (bd.obj) PyBuffer_Release(&bd);
    if (mb.obj) PyBuffer_Release(&mb);
    return ret;
}

static PyMethodDef methods[] = {
    {"skin", py_skin, METH_VARARGS,
     "skin(out_pos, out_nrm|None, pos, pos_per_frame, nrm|None, nrm_per_frame, joints, "
     "weights, K, mats, nmats|None, V, J, F, f0, f1) -> -1 or first non-finite f*V+v"},
    {"error", py_error, METH_VARARGS,
     "error(out_max, hist|None, hist_scale, pa, pa_per_frame, pb|None (= pa), pb_per_frame, "
     "joints, weights, K, WA, WB, nodes, IB, V, J, N, F, f0, f1[, bound|None, floor, "
     "counts|None]) -> None"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef mod = {PyModuleDef_HEAD_INIT, "_lbs",
                                 "Compiled linear blend skinning (see _lbs.c).", -1, methods};

PyMODINIT_FUNC PyInit__lbs(void) { return PyModule_Create(&mod); }
