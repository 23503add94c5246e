/* Compiled box filter of a supersampled render (animbake.render.antialias).
 *
 * box_srgb(src, dst, factor): src is the (H*f, W*f, 4) uint8 image read back
 * from the supersampled framebuffer, bottom row first (OpenGL's order), RGB
 * sRGB-encoded, alpha linear; dst is the (H, W, 4) uint8 image written, top
 * row first.  Each dst pixel is the mean of the f x f src pixels under it,
 * taken in linear light as an MSAA resolve of an sRGB buffer is:
 *
 *   lin = DEC[c]                  16-bit linear light of sRGB byte c
 *                                 (round(65535 * srgb_to_linear(c / 255)))
 *   m   = (sum of f*f lin + f*f/2) / (f*f)              integer division
 *   c'  = ENC[m]                  round(255 * linear_to_srgb(m / 65535))
 *   a'  = (sum of f*f alpha + f*f/2) / (f*f)
 *
 * with IEC 61966-2-1's piecewise curves.  The numpy oracle,
 * antialias.box_srgb_reference, computes the same integers, and the tests
 * compare the two exactly.  The GIL is released while filtering.
 *
 * Arrays come in through the buffer protocol (C-contiguous uint8).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

static uint16_t DEC[256];
static uint8_t ENC[65536];

static double srgb_to_linear(double c) {
    return c <= 0.04045 ? c / 12.92 : pow((c + 0.055) / 1.055, 2.4);
}

static double linear_to_srgb(double c) {
    return c <= 0.0031308 ? c * 12.92 : 1.055 * pow(c, 1.0 / 2.4) - 0.055;
}

static void build_tables(void) {
    for (int c = 0; c < 256; ++c)
        DEC[c] = (uint16_t)nearbyint(65535.0 * srgb_to_linear(c / 255.0));
    for (int m = 0; m < 65536; ++m)
        ENC[m] = (uint8_t)nearbyint(255.0 * linear_to_srgb(m / 65535.0));
}

static int get_u8(PyObject *o, Py_buffer *b, int writable, const char *name) {
    if (PyObject_GetBuffer(o, b, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT |
                           (writable ? PyBUF_WRITABLE : 0)) < 0)
        return -1;
    if (b->itemsize != 1 || (b->format && strcmp(b->format, "B") != 0)) {
        PyErr_Format(PyExc_TypeError, "%s must be uint8", name);
        PyBuffer_Release(b);
        return -1;
    }
    return 0;
}

static PyObject *box_srgb(PyObject *self, PyObject *args) {
    PyObject *so, *dobj;
    int f;
    Py_ssize_t h, w;
    if (!PyArg_ParseTuple(args, "OOnni", &so, &dobj, &h, &w, &f))
        return NULL;
    if (f < 1 || f > 16 || h < 1 || w < 1) {
        PyErr_SetString(PyExc_ValueError, "box_srgb: factor 1..16, positive size");
        return NULL;
    }
    Py_buffer sb, db;
    if (get_u8(so, &sb, 0, "src") < 0)
        return NULL;
    if (get_u8(dobj, &db, 1, "dst") < 0) {
        PyBuffer_Release(&sb);
        return NULL;
    }
    if (sb.len != h * f * w * f * 4 || db.len != h * w * 4) {
        PyBuffer_Release(&sb);
        PyBuffer_Release(&db);
        PyErr_SetString(PyExc_ValueError, "box_srgb: src must be (H*f, W*f, 4), dst (H, W, 4)");
        return NULL;
    }
    const uint8_t *src = sb.buf;
    uint8_t *dst = db.buf;
    const uint32_t n = (uint32_t)(f * f), half = n / 2;
    const Py_ssize_t srow = w * f * 4;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t y = 0; y < h; ++y) {
        uint8_t *out = dst + (h - 1 - y) * w * 4;      /* top row first */
        const uint8_t *base = src + y * f * srow;
        for (Py_ssize_t x = 0; x < w; ++x) {
            uint32_t r = 0, g = 0, b = 0, a = 0;
            for (int j = 0; j < f; ++j) {
                const uint8_t *p = base + j * srow + x * f * 4;
                for (int i = 0; i < f; ++i, p += 4) {
                    r += DEC[p[0]];
                    g += DEC[p[1]];
                    b += DEC[p[2]];
                    a += p[3];
                }
            }
            out[0] = ENC[(r + half) / n];
            out[1] = ENC[(g + half) / n];
            out[2] = ENC[(b + half) / n];
            out[3] = (uint8_t)((a + half) / n);
            out += 4;
        }
    }
    Py_END_ALLOW_THREADS
    PyBuffer_Release(&sb);
    PyBuffer_Release(&db);
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"box_srgb", box_srgb, METH_VARARGS,
     "box_srgb(src, dst, h, w, f): f x f box filter in linear light, flipped to top row first"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_resolve", NULL, -1, methods};

PyMODINIT_FUNC PyInit__resolve(void) {
    build_tables();
    return PyModule_Create(&module);
}
