/* The input search's bookkeeping of one evaluation, compiled (agrefine.input_pairs.Pairs).
 *
 * CPython API only (no numpy headers): every array arrives through the buffer protocol, any strides.
 * Pure comparisons, copies and sign flips, the same as the numpy path of input_pairs.py/reach_cache.py:
 *
 *   evaluate(bufs, start, rows, inp, lo, hi, ctx)  one batch of reach boxes (lo, hi (N, n)) of the pairs
 *       (todo[rows], inp): clip the observed dimensions to sigma^{k+1} (obligations.reach_ag2), write the
 *       cache entries start..start+N (ReachCache.add: the fields and the derived ok, bounded, keys, zkeys),
 *       mark the pairs evaluated and absorb the entries (Pairs.absorb with own = rows).
 *   reuse(bufs, n, ctx) -> hits  Pairs.reuse of the cache's first n entries.
 *
 * bufs: the ReachCache buffers (sym, z_up, z_low, inp, lo, hi, raw_lo, raw_hi, empty, ok, bounded, keys,
 * zkeys), each with room for the entries written. ctx: the search's arrays (Pairs._ctx): alive, known_valid,
 * evaluated (t, m) bool; ids (t,); z_up, z_low (t, d); sorted_ids, order (t,); modelled (d,); observed (d,) bool;
 * clip_lo, clip_hi (d,); thresholds (4d,); kinds (4, d); zrows (4, t, d); su2 (2, m, |J|); the target union's
 * coords, ints, sat (or three Nones: the empty union); prune.
 * The target's containment mirrors BoxUnion.contains_few (bisect on the faces, the summed-area table).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

#define NBUF 13
#define NCTX 20
#define MAXD 24  /* the union's 2^d table corners per query box: beyond, numpy (input_pairs) */

typedef struct { Py_buffer v[NBUF + NCTX + 4]; int n; } Views;

static void release(Views *vs) {
    for (int i = 0; i < vs->n; i++) PyBuffer_Release(&vs->v[i]);
    vs->n = 0;
}

/* A view of o: ndim dimensions of kind 'd' (float64), 'q' (int64) or '?' (bool); NULL with an error set. */
static Py_buffer *view(Views *vs, PyObject *o, char kind, int ndim, int writable) {
    Py_buffer *b = &vs->v[vs->n];
    if (PyObject_GetBuffer(o, b, PyBUF_STRIDES | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0)) < 0) return NULL;
    vs->n++;
    const char *f = b->format ? b->format : "B";
    while (*f == '@' || *f == '=' || *f == '<') f++;
    int ok = b->ndim == ndim && f[0] && !f[1];
    if (ok && kind == 'd') ok = f[0] == 'd' && b->itemsize == 8;
    else if (ok && kind == 'q') ok = (f[0] == 'q' || f[0] == 'l') && b->itemsize == 8;
    else if (ok) ok = f[0] == '?' && b->itemsize == 1;
    if (!ok) {
        PyErr_Format(PyExc_TypeError, "_pairs: expected a %d-d array of kind '%c'", ndim, kind);
        return NULL;
    }
    return b;
}

#define P1(b, T, i) ((T *)((char *)(b)->buf + (i) * (b)->strides[0]))
#define P2(b, T, i, j) ((T *)((char *)(b)->buf + (i) * (b)->strides[0] + (j) * (b)->strides[1]))
#define P3(b, T, i, j, k) \
    ((T *)((char *)(b)->buf + (i) * (b)->strides[0] + (j) * (b)->strides[1] + (k) * (b)->strides[2]))

typedef struct {
    Py_buffer *sym, *z_up, *z_low, *inp, *lo, *hi, *raw_lo, *raw_hi, *empty, *ok, *bounded, *keys, *zkeys;
} Cache;

typedef struct {
    Py_buffer *alive, *known_valid, *evaluated, *ids, *z_up, *z_low, *sorted_ids, *order, *modelled, *observed,
        *clip_lo, *clip_hi, *thresholds, *kinds, *zrows, *su2, *coords, *ints, *sat;
    int prune, has_union;
    Py_ssize_t t, m, d, nu;
} Ctx;

static int bad(const char *what) {
    PyErr_Format(PyExc_ValueError, "_pairs: %s", what);
    return -1;
}

static int parse_cache(Views *vs, PyObject *bufs, Cache *c, Py_ssize_t d, Py_ssize_t end) {
    if (!PyTuple_Check(bufs) || PyTuple_GET_SIZE(bufs) != NBUF) return bad("bufs: a tuple of 13 arrays");
    static const char kinds[NBUF] = {'q', 'd', 'd', 'q', 'd', 'd', 'd', 'd', '?', '?', '?', 'd', 'd'};
    static const int ndims[NBUF] = {1, 2, 2, 1, 2, 2, 2, 2, 1, 1, 1, 2, 3};
    Py_buffer **out[NBUF] = {&c->sym, &c->z_up, &c->z_low, &c->inp, &c->lo, &c->hi, &c->raw_lo, &c->raw_hi,
                             &c->empty, &c->ok, &c->bounded, &c->keys, &c->zkeys};
    for (int i = 0; i < NBUF; i++) {
        Py_buffer *b = view(vs, PyTuple_GET_ITEM(bufs, i), kinds[i], ndims[i], 1);
        if (!b) return -1;
        if (b->shape[0] < end) return bad("cache buffer too short");
        if (ndims[i] == 2 && b->shape[1] != (i == 11 ? 4 * d : d)) return bad("cache buffer width");
        if (ndims[i] == 3 && (b->shape[1] != 4 || b->shape[2] != d)) return bad("zkeys shape");
        *out[i] = b;
    }
    return 0;
}

static int parse_ctx(Views *vs, PyObject *ctx, Ctx *x) {
    if (!PyTuple_Check(ctx) || PyTuple_GET_SIZE(ctx) != NCTX) return bad("ctx: a tuple of 20 items");
    static const char kinds[NCTX - 1] = {'?', '?', '?', 'q', 'd', 'd', 'q', 'q', 'q', '?',
                                         'd', 'd', 'd', 'q', 'd', 'd', 'd', 'q', 'q'};
    static const int ndims[NCTX - 1] = {2, 2, 2, 1, 2, 2, 1, 1, 1, 1, 1, 1, 1, 2, 3, 3, 1, 1, 1};
    Py_buffer **out[NCTX - 1] = {&x->alive, &x->known_valid, &x->evaluated, &x->ids, &x->z_up, &x->z_low,
                                 &x->sorted_ids, &x->order, &x->modelled, &x->observed, &x->clip_lo,
                                 &x->clip_hi, &x->thresholds, &x->kinds, &x->zrows, &x->su2, &x->coords,
                                 &x->ints, &x->sat};
    x->has_union = PyTuple_GET_ITEM(ctx, 16) != Py_None;
    for (int i = 0; i < NCTX - 1; i++) {
        *out[i] = NULL;
        if (i >= 16 && !x->has_union) continue;
        Py_buffer *b = view(vs, PyTuple_GET_ITEM(ctx, i), kinds[i], ndims[i], i < 3);
        if (!b) return -1;
        *out[i] = b;
    }
    x->prune = PyObject_IsTrue(PyTuple_GET_ITEM(ctx, 19));
    if (x->prune < 0) return -1;
    x->t = x->alive->shape[0];
    x->m = x->alive->shape[1];
    x->d = x->modelled->shape[0];
    x->nu = x->su2->shape[2];
    Py_ssize_t t = x->t, m = x->m, d = x->d;
    if (d > MAXD) return bad("more than 24 dimensions");
    if (x->known_valid->shape[0] != t || x->known_valid->shape[1] != m || x->evaluated->shape[0] != t ||
        x->evaluated->shape[1] != m || x->ids->shape[0] != t || x->sorted_ids->shape[0] != t ||
        x->order->shape[0] != t || x->z_up->shape[0] != t || x->z_up->shape[1] != d || x->z_low->shape[0] != t ||
        x->z_low->shape[1] != d || x->observed->shape[0] != d || x->clip_lo->shape[0] != d ||
        x->clip_hi->shape[0] != d || x->thresholds->shape[0] != 4 * d || x->kinds->shape[0] != 4 ||
        x->kinds->shape[1] != d || x->zrows->shape[0] != 4 || x->zrows->shape[1] != t ||
        x->zrows->shape[2] != d || x->su2->shape[0] != 2 || x->su2->shape[1] != m)
        return bad("ctx shapes");
    for (Py_ssize_t k = 0; k < 4; k++)
        for (Py_ssize_t j = 0; j < d; j++) {
            int64_t col = *P2(x->kinds, int64_t, k, j);
            if (col < 0 || col >= 4 * d) return bad("kinds out of range");
        }
    for (Py_ssize_t r = 0; r < t; r++) {
        int64_t o = *P1(x->order, int64_t, r);
        if (o < 0 || o >= t) return bad("order out of range");
    }
    if (x->has_union) {
        if (x->ints->shape[0] != 3 * d + 1) return bad("ints: offsets (d + 1), tops (d), strides (d)");
        Py_ssize_t nc = x->coords->shape[0], ns = x->sat->shape[0];
        int64_t prev = 0, span = 0;
        for (Py_ssize_t j = 0; j <= d; j++) {
            int64_t off = *P1(x->ints, int64_t, j);
            if (off < prev || off > nc || (j == 0 && off != 0) || (j > 0 && off - prev < 2)) return bad("offsets");
            prev = off;
        }
        for (Py_ssize_t j = 0; j < d; j++) {  /* the largest flat index is sum (top + 1) * stride */
            int64_t top = *P1(x->ints, int64_t, d + 1 + j), stride = *P1(x->ints, int64_t, 2 * d + 1 + j);
            if (top < 0 || stride < 0) return bad("tops, strides");
            span += (top + 1) * stride;
        }
        if (span >= ns) return bad("summed-area table too short");
    }
    return 0;
}

static Py_ssize_t bisect_right(const Py_buffer *c, Py_ssize_t lo, Py_ssize_t hi, double x) {
    Py_ssize_t base = lo;
    while (lo < hi) {
        Py_ssize_t mid = (lo + hi) / 2;
        if (x < *P1(c, double, mid)) hi = mid;
        else lo = mid + 1;
    }
    return lo - base;
}

static Py_ssize_t bisect_left(const Py_buffer *c, Py_ssize_t lo, Py_ssize_t hi, double x) {
    Py_ssize_t base = lo;
    while (lo < hi) {
        Py_ssize_t mid = (lo + hi) / 2;
        if (*P1(c, double, mid) < x) lo = mid + 1;
        else hi = mid;
    }
    return lo - base;
}

/* BoxUnion.contains_few of the entry e's clipped box. */
static int contains(const Ctx *x, const Cache *c, Py_ssize_t e) {
    if (!x->has_union) return 0;
    Py_ssize_t d = x->d;
    int64_t a_off[MAXD], b_off[MAXD];
    for (Py_ssize_t j = 0; j < d; j++) {
        double lo = *P2(c->lo, double, e, j), hi = *P2(c->hi, double, e, j);
        Py_ssize_t s = (Py_ssize_t)*P1(x->ints, int64_t, j), f = (Py_ssize_t)*P1(x->ints, int64_t, j + 1);
        if (!(lo <= hi && *P1(x->coords, double, s) <= lo && hi <= *P1(x->coords, double, f - 1)))
            return 0; /* empty, or beyond the grid (NaN fails too) */
        int64_t top = *P1(x->ints, int64_t, d + 1 + j), stride = *P1(x->ints, int64_t, 2 * d + 1 + j);
        int64_t a = (int64_t)bisect_right(x->coords, s, f, lo) - 1;
        a = a < 0 ? 0 : a;
        a = a < top ? a : top;
        int64_t b = (int64_t)bisect_left(x->coords, s, f, hi) - 1;
        b = b < a ? a : b;
        b = (b < top ? b : top) + 1;
        a_off[j] = a * stride;
        b_off[j] = b * stride;
    }
    int64_t total = 0;
    for (uint64_t corner = 0; corner < ((uint64_t)1 << d); corner++) {
        int64_t flat = 0;
        int uppers = 0;
        for (Py_ssize_t j = 0; j < d; j++) {
            int up = (int)((corner >> (d - 1 - j)) & 1);
            uppers += up;
            flat += up ? b_off[j] : a_off[j];
        }
        int64_t v = *P1(x->sat, int64_t, flat);
        total += ((d - uppers) % 2 == 0) ? v : -v; /* +1 for an even number of lower faces */
    }
    return total == 0;
}

/* a[j] >= b[j] for every j < n (a, b: n doubles at byte strides sa, sb); NaN fails, as in numpy. */
static int at_least(const double *a, Py_ssize_t sa, const double *b, Py_ssize_t sb, Py_ssize_t n) {
    for (Py_ssize_t j = 0; j < n; j++)
        if (!(*(const double *)((const char *)a + j * sa) >= *(const double *)((const char *)b + j * sb))) return 0;
    return 1;
}

/* Pairs.absorb of the entries [from, to) whose rows in todo are own[e - from] (-1: not searched here). */
static int absorb(const Ctx *x, const Cache *c, Py_ssize_t from, Py_ssize_t to, const int64_t *own) {
    Py_ssize_t n = to - from, d = x->d, t = x->t, m = x->m, nu = x->nu;
    char *valid = PyMem_Malloc(n > 0 ? (size_t)n : 1);
    char *rows = PyMem_Malloc((size_t)(t + m));
    if (!valid || !rows) {
        PyMem_Free(valid);
        PyMem_Free(rows);
        PyErr_NoMemory();
        return -1;
    }
    char *cols = rows + t;
    for (Py_ssize_t e = 0; e < n; e++) {
        Py_ssize_t g = from + e;
        int64_t i = *P1(c->inp, int64_t, g);
        valid[e] = !*P1(c->empty, char, g) && contains(x, c, g);
        if (own[e] >= 0) {
            if (valid[e]) *P2(x->known_valid, char, own[e], i) = 1;
            else *P2(x->alive, char, own[e], i) = 0;
        }
    }
    for (Py_ssize_t e = 0; x->prune && e < n; e++) {
        Py_ssize_t g = from + e;
        if (valid[e] || !*P1(c->bounded, char, g)) continue;
        int64_t iu = *P1(c->inp, int64_t, g);
        for (int k = 0; k < 4; k++) {
            int fails = 0;
            for (Py_ssize_t j = 0; j < d && !fails; j++) {
                int64_t col = *P2(x->kinds, int64_t, k, j);
                fails = *P2(c->keys, double, g, col) > *P1(x->thresholds, double, col);
            }
            if (!fails) continue;
            /* Kill every (row, input) whose corner and input are both beyond the entry's (kinds 0, 2
               upwards, 1, 3 downwards: zkeys and su2[1] negate), unless known valid. */
            int s = k & 1, any_row = 0, any_col = 0;
            for (Py_ssize_t r = 0; r < t; r++) {
                rows[r] = (char)at_least(P3(x->zrows, double, k, r, 0), x->zrows->strides[2],
                                         P3(c->zkeys, double, g, k, 0), c->zkeys->strides[2], d);
                any_row |= rows[r];
            }
            if (!any_row) continue;
            for (Py_ssize_t q = 0; q < m; q++) {
                cols[q] = (char)at_least(P3(x->su2, double, s, q, 0), x->su2->strides[2],
                                         P3(x->su2, double, s, iu, 0), x->su2->strides[2], nu);
                any_col |= cols[q];
            }
            if (!any_col) continue;
            for (Py_ssize_t r = 0; r < t; r++) {
                if (!rows[r]) continue;
                for (Py_ssize_t q = 0; q < m; q++)
                    if (cols[q] && !*P2(x->known_valid, char, r, q)) *P2(x->alive, char, r, q) = 0;
            }
        }
    }
    PyMem_Free(valid);
    PyMem_Free(rows);
    return 0;
}

static int check_inp(const Ctx *x, const Cache *c, Py_ssize_t from, Py_ssize_t to) {
    for (Py_ssize_t g = from; g < to; g++) {
        int64_t i = *P1(c->inp, int64_t, g);
        if (i < 0 || i >= x->m) return bad("input index out of range");
    }
    return 0;
}

static PyObject *py_evaluate(PyObject *self, PyObject *args) {
    PyObject *bufs, *rows_o, *inp_o, *lo_o, *hi_o, *ctx;
    Py_ssize_t start;
    if (!PyArg_ParseTuple(args, "OnOOOOO", &bufs, &start, &rows_o, &inp_o, &lo_o, &hi_o, &ctx)) return NULL;
    Views vs = {.n = 0};
    Ctx x;
    Cache c;
    int64_t *own = NULL;
    if (parse_ctx(&vs, ctx, &x) < 0) goto fail;
    Py_buffer *rows = view(&vs, rows_o, 'q', 1, 0), *inp = rows ? view(&vs, inp_o, 'q', 1, 0) : NULL;
    Py_buffer *lo = inp ? view(&vs, lo_o, 'd', 2, 0) : NULL, *hi = lo ? view(&vs, hi_o, 'd', 2, 0) : NULL;
    if (!hi) goto fail;
    Py_ssize_t n = rows->shape[0], d = x.d, nfull = lo->shape[1];
    if (start < 0 || inp->shape[0] != n || lo->shape[0] != n || hi->shape[0] != n || hi->shape[1] != nfull) {
        bad("rows, inp, lo, hi: lengths");
        goto fail;
    }
    if (parse_cache(&vs, bufs, &c, d, start + n) < 0) goto fail;
    for (Py_ssize_t j = 0; j < d; j++) {
        int64_t col = *P1(x.modelled, int64_t, j);
        if (col < 0 || col >= nfull) {
            bad("modelled out of range");
            goto fail;
        }
    }
    own = PyMem_Malloc(n > 0 ? (size_t)n * sizeof(int64_t) : 1);
    if (!own) {
        PyErr_NoMemory();
        goto fail;
    }
    for (Py_ssize_t e = 0; e < n; e++) {
        int64_t r = *P1(rows, int64_t, e), i = *P1(inp, int64_t, e);
        if (r < 0 || r >= x.t || i < 0 || i >= x.m) {
            bad("rows or inp out of range");
            goto fail;
        }
        own[e] = r;
    }
    for (Py_ssize_t e = 0; e < n; e++) {
        Py_ssize_t g = start + e;
        int64_t r = own[e], i = *P1(inp, int64_t, e);
        *P1(c.sym, int64_t, g) = *P1(x.ids, int64_t, r);
        *P1(c.inp, int64_t, g) = i;
        int empty = 0, fin_clip = 1, fin_raw = 1;
        for (Py_ssize_t j = 0; j < d; j++) {
            int64_t col = *P1(x.modelled, int64_t, j);
            double rl = *P2(lo, double, e, col), rh = *P2(hi, double, e, col), l = rl, h = rh;
            if (*P1(x.observed, char, j)) { /* np.maximum / np.minimum as numpy 2 computes them here: NaN
                                                propagates (the first if both), equal values (+-0) give the second (numpy's x86-64 loops; other
                                                targets may differ in a zero's sign only, which no verdict reads) */
                double cl = *P1(x.clip_lo, double, j), ch = *P1(x.clip_hi, double, j);
                l = isnan(l) ? l : isnan(cl) ? cl : l > cl ? l : cl;
                h = isnan(h) ? h : isnan(ch) ? ch : h < ch ? h : ch;
            }
            *P2(c.z_up, double, g, j) = *P2(x.z_up, double, r, j);
            *P2(c.z_low, double, g, j) = *P2(x.z_low, double, r, j);
            *P2(c.lo, double, g, j) = l;
            *P2(c.hi, double, g, j) = h;
            *P2(c.raw_lo, double, g, j) = rl;
            *P2(c.raw_hi, double, g, j) = rh;
            *P2(c.keys, double, g, j) = h;
            *P2(c.keys, double, g, d + j) = -l;
            *P2(c.keys, double, g, 2 * d + j) = rl;
            *P2(c.keys, double, g, 3 * d + j) = -rh;
            double zu = *P2(x.z_up, double, r, j), zl = *P2(x.z_low, double, r, j);
            *P3(c.zkeys, double, g, 0, j) = zu;
            *P3(c.zkeys, double, g, 1, j) = -zl;
            *P3(c.zkeys, double, g, 2, j) = zl;
            *P3(c.zkeys, double, g, 3, j) = -zu;
            empty |= l > h;
            fin_clip &= isfinite(l) && isfinite(h);
            fin_raw &= isfinite(rl) && isfinite(rh);
        }
        *P1(c.empty, char, g) = (char)empty;
        *P1(c.ok, char, g) = (char)(fin_clip && !empty);
        *P1(c.bounded, char, g) = (char)fin_raw;
        *P2(x.evaluated, char, r, i) = 1;
    }
    if (absorb(&x, &c, start, start + n, own) < 0) goto fail;
    PyMem_Free(own);
    release(&vs);
    Py_RETURN_NONE;
fail:
    PyMem_Free(own);
    release(&vs);
    return NULL;
}

static PyObject *py_reuse(PyObject *self, PyObject *args) {
    PyObject *bufs, *ctx;
    Py_ssize_t n;
    if (!PyArg_ParseTuple(args, "OnO", &bufs, &n, &ctx)) return NULL;
    Views vs = {.n = 0};
    Ctx x;
    Cache c;
    int64_t *own = NULL, hits = 0;
    if (parse_ctx(&vs, ctx, &x) < 0 || n < 0 || parse_cache(&vs, bufs, &c, x.d, n) < 0 || check_inp(&x, &c, 0, n) < 0)
        goto fail;
    own = PyMem_Malloc(n > 0 ? (size_t)n * sizeof(int64_t) : 1);
    if (!own) {
        PyErr_NoMemory();
        goto fail;
    }
    for (Py_ssize_t e = 0; e < n; e++) { /* Pairs.row_of: searchsorted (left) in the sorted ids */
        int64_t sym = *P1(c.sym, int64_t, e);
        Py_ssize_t lo = 0, hi = x.t;
        while (lo < hi) {
            Py_ssize_t mid = (lo + hi) / 2;
            if (*P1(x.sorted_ids, int64_t, mid) < sym) lo = mid + 1;
            else hi = mid;
        }
        if (lo > x.t - 1) lo = x.t - 1;
        own[e] = (x.t > 0 && *P1(x.sorted_ids, int64_t, lo) == sym) ? *P1(x.order, int64_t, lo) : -1;
        if (own[e] >= 0) {
            *P2(x.evaluated, char, own[e], *P1(c.inp, int64_t, e)) = 1;
            hits++;
        }
    }
    if (absorb(&x, &c, 0, n, own) < 0) goto fail;
    PyMem_Free(own);
    release(&vs);
    return PyLong_FromLongLong(hits);
fail:
    PyMem_Free(own);
    release(&vs);
    return NULL;
}

static PyMethodDef methods[] = {
    {"evaluate", py_evaluate, METH_VARARGS, "evaluate(bufs, start, rows, inp, lo, hi, ctx): cache and absorb one batch."},
    {"reuse", py_reuse, METH_VARARGS, "reuse(bufs, n, ctx) -> hits: absorb the cache's first n entries."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_pairs", "The input search's bookkeeping, compiled.",
                                    -1, methods};

PyMODINIT_FUNC PyInit__pairs(void) { return PyModule_Create(&module); }
