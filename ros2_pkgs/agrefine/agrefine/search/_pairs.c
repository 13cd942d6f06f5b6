/* The input search's bookkeeping, compiled (agrefine.search.pairs.Pairs, agrefine.search.guided).
 *
 * CPython API only (no numpy headers): every array arrives through the buffer protocol, any strides.
 * Each function is the compiled twin of one numpy reference, with the same comparisons, copies, sign flips and
 * (the centre rule) floating-point operations in the same order:
 *
 *   Context(*, alive, known_valid, evaluated, ids, z_up, z_low, sorted_ids, order, modelled, observed, clip_lo,
 *           clip_hi, thresholds, kinds, zrows, su2, coords, ints, sat, prune)  the search's arrays
 *       (Pairs.context), checked once: alive, known_valid, evaluated (t, m) bool (written by the calls below);
 *       ids (t,); z_up, z_low (t, d); sorted_ids, order (t,): ids[order], ascending; modelled (d,) (columns
 *       of the reach boxes); observed (d,) bool; clip_lo, clip_hi (d,); thresholds (4d,); kinds (4, d)
 *       (columns of keys); zrows (4, t, d); su2 (2, m, |J|); the target union's coords (sum c_j,) the faces
 *       of every dimension in a row, ints (3d + 1,) [offsets (d + 1), tops (d), strides (d)] and sat
 *       (prod c_j,) its summed-area table in C order (BoxUnion.sat), or three Nones (the empty union); prune.
 *       Integers int64, reals float64. The integer arrays (order, kinds, modelled, ints) are copied, the
 *       others held as views for the context's life.
 *   evaluate(ctx, cache, start, rows, inp, lo, hi)  one batch of reach boxes (lo, hi (N, n)) of the pairs
 *       (todo[rows], inp) (N,): clip the observed dimensions to sigma^{k+1} (obligations.reach_ag2), write the
 *       cache entries start..start+N (ReachCache.add: the fields and the derived ok, bounded, keys, zkeys),
 *       mark the pairs evaluated and absorb the entries (Pairs.absorb with own = rows: the verdicts against
 *       the target as BoxUnion.contains, bisections on the faces and the summed-area table).
 *   reuse(ctx, cache, n) -> hits  Pairs.reuse of the cache's first n entries.
 *   undecided(ctx, rows, choice) -> count  Pairs.undecided: each row (rows (k,) int64, writable, of todo)
 *       with a known valid input gets the first in choice (t,) int64, a row with none alive -1; the others,
 *       in order, are compacted to the front of rows, and their count returned.
 *   centre(ctx, rows, unit, picks)  search.guided.centre_rule of alive[rows] (rows (k,) int64) for the
 *       inputs scaled into [0, 1], unit (m, nu) float64, into picks (k,) int64.
 *   union_table(coords, ints, lo, hi, sat)  BoxUnion.sat of the boxes lo, hi (M, d) float64 on the grid
 *       coords, ints (as a Context's) into sat (prod c_j,) int64.
 *
 * cache: the ReachCache buffers by name (ReachCache.reserve: sym, z_up, z_low, inp, lo, hi, raw_lo, raw_hi,
 * empty, ok, bounded, keys, zkeys), all of E rows, E at least the entries written.
 * Every array's element kind (format, itemsize), dimensions and exact shape is checked, every index read
 * from an array against what it indexes, every sum and product of sizes for overflow, before anything is
 * written: TypeError (kind, dimensions, a missing argument) or ValueError (shape, range) naming the argument.
 * MAXD: the most dimensions d of a context or a union (the 2^d table corners per box); search.pairs reads it
 * (the module's MAXD) and uses numpy beyond.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#define MAXD 24

/* "%s: %s: ..." errors name the function and the argument. */
static int bad(PyObject *type, const char *fn, const char *what) {
    PyErr_Format(type, "_pairs.%s: %s", fn, what);
    return -1;
}

static const char *kind_name(char kind) { return kind == 'd' ? "float64" : kind == 'q' ? "int64" : "bool"; }

/* b: a view of o with ndim dimensions of kind 'd' (float64), 'q' (int64) or '?' (bool), any strides (writable:
 * also writable); 0, or -1 with a TypeError naming the argument and b released. b->obj is NULL unless held. */
static int view(Py_buffer *b, PyObject *o, const char *fn, const char *name, char kind, int ndim, int writable) {
    b->obj = NULL;
    if (PyObject_GetBuffer(o, b, PyBUF_STRIDES | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0)) < 0) {
        b->obj = NULL;
        if (PyErr_ExceptionMatches(PyExc_MemoryError)) return -1;
        PyObject *type, *value, *tb;
        PyErr_Fetch(&type, &value, &tb);
        PyErr_NormalizeException(&type, &value, &tb);
        PyErr_Format(PyExc_TypeError, "_pairs.%s: %s: expected a %s%d-d %s array, got %.100s (%S)", fn, name,
                     writable ? "writable " : "", ndim, kind_name(kind), Py_TYPE(o)->tp_name,
                     value ? value : Py_None);
        Py_XDECREF(type), Py_XDECREF(value), Py_XDECREF(tb);
        return -1;
    }
    const char *f = b->format ? b->format : "B";
#if __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    while (*f == '@' || *f == '=' || *f == '<') f++;
#else
    while (*f == '@' || *f == '=' || *f == '>' || *f == '!') f++;
#endif
    int ok = b->ndim == ndim && f[0] && !f[1];
    if (ok && kind == 'd') ok = f[0] == 'd' && b->itemsize == 8;
    else if (ok && kind == 'q') ok = (f[0] == 'q' || f[0] == 'l') && b->itemsize == 8;
    else if (ok) ok = f[0] == '?' && b->itemsize == 1;
    if (!ok) {
        PyErr_Format(PyExc_TypeError, "_pairs.%s: %s: expected a %d-d %s array, got %d-d of format '%.20s'", fn,
                     name, ndim, kind_name(kind), b->ndim, b->format ? b->format : "B");
        PyBuffer_Release(b);
        return -1;
    }
    return 0;
}

/* The shape of b is (n0, n1, n2)[:ndim] (-1: any); else -1 with a ValueError naming the argument. */
static int shaped(const Py_buffer *b, const char *fn, const char *name, Py_ssize_t n0, Py_ssize_t n1,
                  Py_ssize_t n2) {
    const Py_ssize_t want[3] = {n0, n1, n2};
    for (int i = 0; i < b->ndim; i++)
        if (want[i] >= 0 && b->shape[i] != want[i]) {
            char got[80], exp[80];
            int g = 0, e = 0;
            for (int j = 0; j < b->ndim; j++) {
                g += snprintf(got + g, sizeof got - g, j ? ", %zd" : "%zd", b->shape[j]);
                e += want[j] >= 0 ? snprintf(exp + e, sizeof exp - e, j ? ", %zd" : "%zd", want[j])
                                  : snprintf(exp + e, sizeof exp - e, j ? ", *" : "*");
            }
            PyErr_Format(PyExc_ValueError, "_pairs.%s: %s: shape (%s), expected (%s)", fn, name, got, exp);
            return -1;
        }
    return 0;
}

#define P1(b, T, i) ((T *)((char *)(b)->buf + (i) * (b)->strides[0]))
#define P2(b, T, i, j) ((T *)((char *)(b)->buf + (i) * (b)->strides[0] + (j) * (b)->strides[1]))
#define P3(b, T, i, j, k) \
    ((T *)((char *)(b)->buf + (i) * (b)->strides[0] + (j) * (b)->strides[1] + (k) * (b)->strides[2]))

/* ---- Context: the search's arrays, checked once ---- */

typedef struct {
    PyObject_HEAD
    Py_buffer alive, known_valid, evaluated, ids, z_up, z_low, sorted_ids, order_v, modelled_v, observed, clip_lo,
        clip_hi, thresholds, kinds_v, zrows, su2, coords, ints_v, sat;
    int64_t *order, *kinds, *modelled, *ints; /* copies: order (t,), kinds (4d,) row-major, modelled (d,), ints */
    int prune, has_union;
    Py_ssize_t t, m, d, nu;
} Context;

typedef struct {
    const char *name;
    char kind;
    int ndim, writable;
    size_t at;
} Spec;

#define NCTX 19
static const Spec CONTEXT[NCTX] = {
    {"alive", '?', 2, 1, offsetof(Context, alive)}, {"known_valid", '?', 2, 1, offsetof(Context, known_valid)},
    {"evaluated", '?', 2, 1, offsetof(Context, evaluated)}, {"ids", 'q', 1, 0, offsetof(Context, ids)},
    {"z_up", 'd', 2, 0, offsetof(Context, z_up)},           {"z_low", 'd', 2, 0, offsetof(Context, z_low)},
    {"sorted_ids", 'q', 1, 0, offsetof(Context, sorted_ids)}, {"order", 'q', 1, 0, offsetof(Context, order_v)},
    {"modelled", 'q', 1, 0, offsetof(Context, modelled_v)}, {"observed", '?', 1, 0, offsetof(Context, observed)},
    {"clip_lo", 'd', 1, 0, offsetof(Context, clip_lo)},     {"clip_hi", 'd', 1, 0, offsetof(Context, clip_hi)},
    {"thresholds", 'd', 1, 0, offsetof(Context, thresholds)}, {"kinds", 'q', 2, 0, offsetof(Context, kinds_v)},
    {"zrows", 'd', 3, 0, offsetof(Context, zrows)},         {"su2", 'd', 3, 0, offsetof(Context, su2)},
    {"coords", 'd', 1, 0, offsetof(Context, coords)},       {"ints", 'q', 1, 0, offsetof(Context, ints_v)},
    {"sat", 'q', 1, 0, offsetof(Context, sat)}};
#define UNION 16 /* coords, ints, sat: the last three */

#define SLOT(x, i) ((Py_buffer *)((char *)(x) + CONTEXT[i].at))

static void Context_dealloc(Context *x) {
    for (int i = 0; i < NCTX; i++) PyBuffer_Release(SLOT(x, i));
    PyMem_Free(x->order);
    Py_TYPE(x)->tp_free((PyObject *)x);
}

/* The union's arrays describe its table exactly: offsets 0 = o_0 < o_1 < ... < o_d = nc = len(coords), each
 * dimension c_j = o_{j+1} - o_j >= 2 faces, tops c_j - 2, strides of the C-order table of shape (c_j),
 * nsat = len(sat) its size. Then every flat index contains() forms (at most sum (top_j + 1) stride_j) is in
 * sat, and so is every index of the table (union_table). */
static int check_grid(const char *fn, Py_ssize_t d, const int64_t *ints, Py_ssize_t nc, Py_ssize_t nsat) {
    const int64_t *off = ints, *top = ints + d + 1, *stride = ints + 2 * d + 1;
    if (off[0] != 0 || off[d] != nc) return bad(PyExc_ValueError, fn, "ints: offsets must run from 0 to len(coords)");
    for (Py_ssize_t j = 0; j < d; j++) {
        if (off[j + 1] < off[j] || off[j + 1] - off[j] < 2)
            return bad(PyExc_ValueError, fn, "ints: offsets: every dimension needs 2 faces or more");
        if (top[j] != off[j + 1] - off[j] - 2)
            return bad(PyExc_ValueError, fn, "ints: tops must be the faces per dimension - 2");
    }
    int64_t size = 1;
    for (Py_ssize_t j = d - 1; j >= 0; j--) {
        if (stride[j] != size) return bad(PyExc_ValueError, fn, "ints: strides are not those of the C-order table");
        if (__builtin_mul_overflow(size, off[j + 1] - off[j], &size))
            return bad(PyExc_ValueError, fn, "ints: the table's size overflows");
    }
    if (size != nsat) return bad(PyExc_ValueError, fn, "sat: length is not the product of the faces per dimension");
    return 0;
}

static PyObject *Context_new(PyTypeObject *type, PyObject *args, PyObject *kwds) {
    static char *kw[NCTX + 2] = {NULL};
    if (!kw[0]) {
        for (int i = 0; i < NCTX; i++) kw[i] = (char *)CONTEXT[i].name;
        kw[NCTX] = "prune";
    }
    const char *fn = "Context";
    PyObject *o[NCTX] = {NULL};
    int prune = -1;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "|$OOOOOOOOOOOOOOOOOOOp:Context", kw, &o[0], &o[1], &o[2], &o[3],
                                     &o[4], &o[5], &o[6], &o[7], &o[8], &o[9], &o[10], &o[11], &o[12], &o[13], &o[14],
                                     &o[15], &o[16], &o[17], &o[18], &prune))
        return NULL;
    for (int i = 0; i <= NCTX; i++)
        if (i == NCTX ? prune < 0 : o[i] == NULL) {
            PyErr_Format(PyExc_TypeError, "_pairs.Context: missing keyword argument '%s'", kw[i]);
            return NULL;
        }
    int has_union = o[UNION] != Py_None;
    for (int i = UNION; i < NCTX; i++)
        if ((o[i] != Py_None) != has_union) {
            PyErr_SetString(PyExc_TypeError, "_pairs.Context: coords, ints, sat: three arrays or three Nones");
            return NULL;
        }
    Context *x = (Context *)type->tp_alloc(type, 0); /* zeroed: every view's obj NULL */
    if (!x) return NULL;
    x->prune = prune;
    x->has_union = has_union;
    for (int i = 0; i < NCTX; i++) {
        if (i >= UNION && !has_union) continue;
        if (view(SLOT(x, i), o[i], fn, CONTEXT[i].name, CONTEXT[i].kind, CONTEXT[i].ndim, CONTEXT[i].writable) < 0)
            goto fail;
    }
    Py_ssize_t t = x->t = x->alive.shape[0], m = x->m = x->alive.shape[1], d = x->d = x->modelled_v.shape[0];
    x->nu = x->su2.shape[2];
    if (d > MAXD) {
        PyErr_Format(PyExc_ValueError, "_pairs.Context: modelled: %zd dimensions, at most %d (MAXD)", d, MAXD);
        goto fail;
    }
    /* d <= MAXD: 4d, 3d + 1 cannot overflow; t is the length of a real int64 array, t + 8d + 1 neither */
    if (shaped(&x->known_valid, fn, "known_valid", t, m, -1) || shaped(&x->evaluated, fn, "evaluated", t, m, -1) ||
        shaped(&x->ids, fn, "ids", t, -1, -1) || shaped(&x->z_up, fn, "z_up", t, d, -1) ||
        shaped(&x->z_low, fn, "z_low", t, d, -1) || shaped(&x->sorted_ids, fn, "sorted_ids", t, -1, -1) ||
        shaped(&x->order_v, fn, "order", t, -1, -1) || shaped(&x->observed, fn, "observed", d, -1, -1) ||
        shaped(&x->clip_lo, fn, "clip_lo", d, -1, -1) || shaped(&x->clip_hi, fn, "clip_hi", d, -1, -1) ||
        shaped(&x->thresholds, fn, "thresholds", 4 * d, -1, -1) || shaped(&x->kinds_v, fn, "kinds", 4, d, -1) ||
        shaped(&x->zrows, fn, "zrows", 4, t, d) || shaped(&x->su2, fn, "su2", 2, m, -1) ||
        (has_union && shaped(&x->ints_v, fn, "ints", 3 * d + 1, -1, -1)))
        goto fail;
    size_t count = (size_t)t + 8 * (size_t)d + 1;
    x->order = PyMem_Malloc(count * sizeof(int64_t));
    if (!x->order) {
        PyErr_NoMemory();
        goto fail;
    }
    x->kinds = x->order + t;
    x->modelled = x->kinds + 4 * d;
    x->ints = x->modelled + d;
    for (Py_ssize_t r = 0; r < t; r++) x->order[r] = *P1(&x->order_v, int64_t, r);
    for (Py_ssize_t k = 0; k < 4; k++)
        for (Py_ssize_t j = 0; j < d; j++) x->kinds[k * d + j] = *P2(&x->kinds_v, int64_t, k, j);
    for (Py_ssize_t j = 0; j < d; j++) x->modelled[j] = *P1(&x->modelled_v, int64_t, j);
    for (Py_ssize_t j = 0; has_union && j < 3 * d + 1; j++) x->ints[j] = *P1(&x->ints_v, int64_t, j);
    PyBuffer_Release(&x->order_v), PyBuffer_Release(&x->kinds_v), PyBuffer_Release(&x->modelled_v);
    PyBuffer_Release(&x->ints_v); /* copied: not held */
    for (Py_ssize_t k = 0; k < 4 * d; k++)
        if (x->kinds[k] < 0 || x->kinds[k] >= 4 * d) {
            bad(PyExc_ValueError, fn, "kinds: out of range (columns of 4d keys)");
            goto fail;
        }
    for (Py_ssize_t j = 0; j < d; j++)
        if (x->modelled[j] < 0) {
            bad(PyExc_ValueError, fn, "modelled: out of range (negative)");
            goto fail;
        }
    /* order: a permutation of the rows (each marked once by a sign flip of its copy, then undone) */
    for (Py_ssize_t r = 0; r < t; r++)
        if (x->order[r] < 0 || x->order[r] >= t) {
            bad(PyExc_ValueError, fn, "order: out of range");
            goto fail;
        }
    int twice = 0;
    for (Py_ssize_t r = 0; r < t && !twice; r++) {
        int64_t o_r = x->order[r] < 0 ? -x->order[r] - 1 : x->order[r];
        twice = x->order[o_r] < 0;
        x->order[o_r] = twice ? x->order[o_r] : -x->order[o_r] - 1;
    }
    for (Py_ssize_t r = 0; r < t; r++) x->order[r] = x->order[r] < 0 ? -x->order[r] - 1 : x->order[r];
    if (twice) {
        bad(PyExc_ValueError, fn, "order: not a permutation of the rows");
        goto fail;
    }
    for (Py_ssize_t r = 0; r < t; r++) {
        int64_t s = *P1(&x->sorted_ids, int64_t, r);
        if (s != *P1(&x->ids, int64_t, x->order[r]) || (r > 0 && s < *P1(&x->sorted_ids, int64_t, r - 1))) {
            bad(PyExc_ValueError, fn, "sorted_ids: not ids[order] in ascending order");
            goto fail;
        }
    }
    if (has_union && check_grid(fn, d, x->ints, x->coords.shape[0], x->sat.shape[0]) < 0) goto fail;
    return (PyObject *)x;
fail:
    Py_DECREF(x);
    return NULL;
}

static PyTypeObject ContextType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "agrefine.search._pairs.Context",
    .tp_basicsize = sizeof(Context),
    .tp_dealloc = (destructor)Context_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Context(*, alive, ..., prune): the arrays of one input search (Pairs.context), checked; see the C "
              "source's header.",
    .tp_new = Context_new,
};

/* ---- the cache's buffers, per call ---- */

#define NBUF 13
static const char *const CACHE[NBUF] = {"sym", "z_up", "z_low", "inp", "lo", "hi", "raw_lo",
                                        "raw_hi", "empty", "ok", "bounded", "keys", "zkeys"};
static PyObject *cache_keys[NBUF]; /* interned, made at import */

typedef union {
    Py_buffer v[NBUF]; /* in the order of CACHE */
    struct {
        Py_buffer sym, z_up, z_low, inp, lo, hi, raw_lo, raw_hi, empty, ok, bounded, keys, zkeys;
    };
} Cache;

static void release_cache(Cache *c) {
    for (int i = 0; i < NBUF; i++) PyBuffer_Release(&c->v[i]);
}

/* The buffers of the dict `cache`, each of E rows, E >= end; -1 with an error (every view released). */
static int parse_cache(const char *fn, PyObject *cache, Cache *c, Py_ssize_t d, Py_ssize_t end) {
    static const char kinds[NBUF] = {'q', 'd', 'd', 'q', 'd', 'd', 'd', 'd', '?', '?', '?', 'd', 'd'};
    static const int ndims[NBUF] = {1, 2, 2, 1, 2, 2, 2, 2, 1, 1, 1, 2, 3};
    Py_buffer *v = c->v;
    for (int i = 0; i < NBUF; i++) v[i].obj = NULL;
    if (!PyDict_Check(cache)) return bad(PyExc_TypeError, fn, "cache: a dict of the ReachCache buffers by name");
    for (int i = 0; i < NBUF; i++) {
        PyObject *o = PyDict_GetItemWithError(cache, cache_keys[i]);
        if (!o) {
            if (!PyErr_Occurred()) PyErr_Format(PyExc_TypeError, "_pairs.%s: cache: no '%s'", fn, CACHE[i]);
            goto fail;
        }
        if (view(&v[i], o, fn, CACHE[i], kinds[i], ndims[i], 1) < 0) goto fail;
        Py_ssize_t e = v[0].shape[0];
        if (shaped(&v[i], fn, CACHE[i], e, i == 11 ? 4 * d : i == 12 ? 4 : d, d) < 0) goto fail;
    }
    if (c->sym.shape[0] < end) {
        PyErr_Format(PyExc_ValueError, "_pairs.%s: cache: buffers too short: %zd rows for %zd entries", fn,
                     c->sym.shape[0], end);
        goto fail;
    }
    return 0;
fail:
    release_cache(c);
    return -1;
}

static Py_ssize_t bisect_right(const Py_buffer *c, Py_ssize_t lo, Py_ssize_t hi, double x) {
    Py_ssize_t base = lo;
    while (lo < hi) {
        Py_ssize_t mid = lo + (hi - lo) / 2;
        if (x < *P1(c, double, mid)) hi = mid;
        else lo = mid + 1;
    }
    return lo - base;
}

static Py_ssize_t bisect_left(const Py_buffer *c, Py_ssize_t lo, Py_ssize_t hi, double x) {
    Py_ssize_t base = lo;
    while (lo < hi) {
        Py_ssize_t mid = lo + (hi - lo) / 2;
        if (*P1(c, double, mid) < x) lo = mid + 1;
        else hi = mid;
    }
    return lo - base;
}

/* BoxUnion.contains of the entry e's clipped box (check_grid: every flat index within sat). */
static int contains(const Context *x, const Cache *c, Py_ssize_t e) {
    if (!x->has_union) return 0;
    Py_ssize_t d = x->d;
    int64_t a_off[MAXD], b_off[MAXD];
    for (Py_ssize_t j = 0; j < d; j++) {
        double lo = *P2(&c->lo, double, e, j), hi = *P2(&c->hi, double, e, j);
        Py_ssize_t s = (Py_ssize_t)x->ints[j], f = (Py_ssize_t)x->ints[j + 1];
        if (!(lo <= hi && *P1(&x->coords, double, s) <= lo && hi <= *P1(&x->coords, double, f - 1)))
            return 0; /* empty, or beyond the grid (NaN fails too) */
        int64_t top = x->ints[d + 1 + j], stride = x->ints[2 * d + 1 + j];
        int64_t a = (int64_t)bisect_right(&x->coords, s, f, lo) - 1;
        a = a < 0 ? 0 : a;
        a = a < top ? a : top;
        int64_t b = (int64_t)bisect_left(&x->coords, s, f, hi) - 1;
        b = b < a ? a : b;
        b = (b < top ? b : top) + 1;
        a_off[j] = a * stride;
        b_off[j] = b * stride;
    }
    uint64_t total = 0; /* modulo 2^64: the table's values are the caller's (a true table's sums are small) */
    for (uint64_t corner = 0; corner < ((uint64_t)1 << d); corner++) {
        int64_t flat = 0;
        int uppers = 0;
        for (Py_ssize_t j = 0; j < d; j++) {
            int up = (int)((corner >> (d - 1 - j)) & 1);
            uppers += up;
            flat += up ? b_off[j] : a_off[j];
        }
        uint64_t v = (uint64_t)*P1(&x->sat, int64_t, flat);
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

/* Pairs.absorb of the entries [from, to) whose rows in todo are own[e - from] (-1: not searched here);
 * every entry's inp in [0, m), every own in [-1, t). */
static int absorb(const Context *x, const Cache *c, Py_ssize_t from, Py_ssize_t to, const int64_t *own) {
    Py_ssize_t n = to - from, d = x->d, t = x->t, m = x->m, nu = x->nu;
    int pruning = x->prune && t > 0; /* no rows: nothing to prune (alive (0, m) may have any m) */
    char *valid = PyMem_Malloc(n > 0 ? (size_t)n : 1);
    char *rows = pruning ? PyMem_Malloc((size_t)t + (size_t)m) : NULL; /* t * m bools exist: no overflow */
    if (!valid || (pruning && !rows)) {
        PyMem_Free(valid);
        PyMem_Free(rows);
        PyErr_NoMemory();
        return -1;
    }
    char *cols = rows + t;
    for (Py_ssize_t e = 0; e < n; e++) {
        Py_ssize_t g = from + e;
        int64_t i = *P1(&c->inp, int64_t, g);
        valid[e] = !*P1(&c->empty, char, g) && contains(x, c, g);
        if (own[e] >= 0) {
            if (valid[e]) *P2(&x->known_valid, char, own[e], i) = 1;
            else *P2(&x->alive, char, own[e], i) = 0;
        }
    }
    for (Py_ssize_t e = 0; pruning && e < n; e++) {
        Py_ssize_t g = from + e;
        if (valid[e] || !*P1(&c->bounded, char, g)) continue;
        int64_t iu = *P1(&c->inp, int64_t, g);
        for (int k = 0; k < 4; k++) {
            int fails = 0;
            for (Py_ssize_t j = 0; j < d && !fails; j++) {
                int64_t col = x->kinds[k * d + j];
                fails = *P2(&c->keys, double, g, col) > *P1(&x->thresholds, double, col);
            }
            if (!fails) continue;
            /* Kill every (row, input) whose corner and input are both beyond the entry's (kinds 0, 2
               upwards, 1, 3 downwards: zkeys and su2[1] negate), unless known valid. */
            int s = k & 1, any_row = 0, any_col = 0;
            for (Py_ssize_t r = 0; r < t; r++) {
                rows[r] = (char)at_least(P3(&x->zrows, double, k, r, 0), x->zrows.strides[2],
                                         P3(&c->zkeys, double, g, k, 0), c->zkeys.strides[2], d);
                any_row |= rows[r];
            }
            if (!any_row) continue;
            for (Py_ssize_t q = 0; q < m; q++) {
                cols[q] = (char)at_least(P3(&x->su2, double, s, q, 0), x->su2.strides[2],
                                         P3(&x->su2, double, s, iu, 0), x->su2.strides[2], nu);
                any_col |= cols[q];
            }
            if (!any_col) continue;
            for (Py_ssize_t r = 0; r < t; r++) {
                if (!rows[r]) continue;
                for (Py_ssize_t q = 0; q < m; q++)
                    if (cols[q] && !*P2(&x->known_valid, char, r, q)) *P2(&x->alive, char, r, q) = 0;
            }
        }
    }
    PyMem_Free(valid);
    PyMem_Free(rows);
    return 0;
}

static PyObject *py_evaluate(PyObject *self, PyObject *args, PyObject *kwds) {
    static char *kw[] = {"ctx", "cache", "start", "rows", "inp", "lo", "hi", NULL};
    const char *fn = "evaluate";
    PyObject *cache, *rows_o, *inp_o, *lo_o, *hi_o;
    Context *x;
    Py_ssize_t start, end;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "O!OnOOOO:evaluate", kw, &ContextType, &x, &cache, &start, &rows_o,
                                     &inp_o, &lo_o, &hi_o))
        return NULL;
    Py_buffer rows = {0}, inp = {0}, lo = {0}, hi = {0};
    Cache c;
    int have_cache = 0;
    int64_t *own = NULL;
    if (view(&rows, rows_o, fn, "rows", 'q', 1, 0) || view(&inp, inp_o, fn, "inp", 'q', 1, 0) ||
        view(&lo, lo_o, fn, "lo", 'd', 2, 0) || view(&hi, hi_o, fn, "hi", 'd', 2, 0))
        goto fail;
    Py_ssize_t n = rows.shape[0], d = x->d, nfull = lo.shape[1];
    if (shaped(&inp, fn, "inp", n, -1, -1) || shaped(&lo, fn, "lo", n, -1, -1) || shaped(&hi, fn, "hi", n, nfull, -1))
        goto fail;
    if (start < 0) {
        bad(PyExc_ValueError, fn, "start: negative");
        goto fail;
    }
    if (__builtin_add_overflow(start, n, &end)) {
        bad(PyExc_ValueError, fn, "start + len(rows) overflows");
        goto fail;
    }
    if (parse_cache(fn, cache, &c, d, end) < 0) goto fail;
    have_cache = 1;
    for (Py_ssize_t j = 0; j < d; j++)
        if (x->modelled[j] >= nfull) {
            bad(PyExc_ValueError, fn, "lo, hi: fewer columns than the context's modelled dimensions read");
            goto fail;
        }
    own = PyMem_Malloc(n > 0 ? (size_t)n * sizeof(int64_t) : 1); /* n int64 rows exist: no overflow */
    if (!own) {
        PyErr_NoMemory();
        goto fail;
    }
    for (Py_ssize_t e = 0; e < n; e++) {
        int64_t r = *P1(&rows, int64_t, e), i = *P1(&inp, int64_t, e);
        if (r < 0 || r >= x->t || i < 0 || i >= x->m) {
            bad(PyExc_ValueError, fn, "rows or inp out of range");
            goto fail;
        }
        own[e] = r;
    }
    for (Py_ssize_t e = 0; e < n; e++) {
        Py_ssize_t g = start + e;
        int64_t r = own[e], i = *P1(&inp, int64_t, e);
        *P1(&c.sym, int64_t, g) = *P1(&x->ids, int64_t, r);
        *P1(&c.inp, int64_t, g) = i;
        int empty = 0, fin_clip = 1, fin_raw = 1;
        for (Py_ssize_t j = 0; j < d; j++) {
            int64_t col = x->modelled[j];
            double rl = *P2(&lo, double, e, col), rh = *P2(&hi, double, e, col), l = rl, h = rh;
            if (*P1(&x->observed, char, j)) { /* np.maximum / np.minimum as numpy 2 computes them here: NaN
                                                propagates (the first if both), equal values (+-0) give the second (numpy's x86-64 loops; other
                                                targets may differ in a zero's sign only, which no verdict reads) */
                double cl = *P1(&x->clip_lo, double, j), ch = *P1(&x->clip_hi, double, j);
                l = isnan(l) ? l : isnan(cl) ? cl : l > cl ? l : cl;
                h = isnan(h) ? h : isnan(ch) ? ch : h < ch ? h : ch;
            }
            *P2(&c.z_up, double, g, j) = *P2(&x->z_up, double, r, j);
            *P2(&c.z_low, double, g, j) = *P2(&x->z_low, double, r, j);
            *P2(&c.lo, double, g, j) = l;
            *P2(&c.hi, double, g, j) = h;
            *P2(&c.raw_lo, double, g, j) = rl;
            *P2(&c.raw_hi, double, g, j) = rh;
            *P2(&c.keys, double, g, j) = h;
            *P2(&c.keys, double, g, d + j) = -l;
            *P2(&c.keys, double, g, 2 * d + j) = rl;
            *P2(&c.keys, double, g, 3 * d + j) = -rh;
            double zu = *P2(&x->z_up, double, r, j), zl = *P2(&x->z_low, double, r, j);
            *P3(&c.zkeys, double, g, 0, j) = zu;
            *P3(&c.zkeys, double, g, 1, j) = -zl;
            *P3(&c.zkeys, double, g, 2, j) = zl;
            *P3(&c.zkeys, double, g, 3, j) = -zu;
            empty |= l > h;
            fin_clip &= isfinite(l) && isfinite(h);
            fin_raw &= isfinite(rl) && isfinite(rh);
        }
        *P1(&c.empty, char, g) = (char)empty;
        *P1(&c.ok, char, g) = (char)(fin_clip && !empty);
        *P1(&c.bounded, char, g) = (char)fin_raw;
        *P2(&x->evaluated, char, r, i) = 1;
    }
    if (absorb(x, &c, start, end, own) < 0) goto fail;
    PyMem_Free(own);
    release_cache(&c);
    PyBuffer_Release(&rows), PyBuffer_Release(&inp), PyBuffer_Release(&lo), PyBuffer_Release(&hi);
    Py_RETURN_NONE;
fail:
    PyMem_Free(own);
    if (have_cache) release_cache(&c);
    PyBuffer_Release(&rows), PyBuffer_Release(&inp), PyBuffer_Release(&lo), PyBuffer_Release(&hi);
    return NULL;
}

static PyObject *py_reuse(PyObject *self, PyObject *args, PyObject *kwds) {
    static char *kw[] = {"ctx", "cache", "n", NULL};
    const char *fn = "reuse";
    PyObject *cache;
    Context *x;
    Py_ssize_t n;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "O!On:reuse", kw, &ContextType, &x, &cache, &n)) return NULL;
    if (n < 0) {
        bad(PyExc_ValueError, fn, "n: negative");
        return NULL;
    }
    Cache c;
    int64_t *own = NULL, hits = 0;
    if (parse_cache(fn, cache, &c, x->d, n) < 0) return NULL;
    for (Py_ssize_t g = 0; g < n; g++) {
        int64_t i = *P1(&c.inp, int64_t, g);
        if (i < 0 || i >= x->m) {
            bad(PyExc_ValueError, fn, "cache: inp out of range");
            goto fail;
        }
    }
    own = PyMem_Malloc(n > 0 ? (size_t)n * sizeof(int64_t) : 1); /* n <= E int64 rows exist: no overflow */
    if (!own) {
        PyErr_NoMemory();
        goto fail;
    }
    for (Py_ssize_t e = 0; e < n; e++) { /* Pairs.row_of: searchsorted (left) in the sorted ids */
        int64_t sym = *P1(&c.sym, int64_t, e);
        Py_ssize_t lo = 0, hi = x->t;
        while (lo < hi) {
            Py_ssize_t mid = lo + (hi - lo) / 2;
            if (*P1(&x->sorted_ids, int64_t, mid) < sym) lo = mid + 1;
            else hi = mid;
        }
        if (lo > x->t - 1) lo = x->t - 1;
        own[e] = (x->t > 0 && *P1(&x->sorted_ids, int64_t, lo) == sym) ? x->order[lo] : -1;
        if (own[e] >= 0) {
            *P2(&x->evaluated, char, own[e], *P1(&c.inp, int64_t, e)) = 1;
            hits++;
        }
    }
    if (absorb(x, &c, 0, n, own) < 0) goto fail;
    PyMem_Free(own);
    release_cache(&c);
    return PyLong_FromLongLong(hits);
fail:
    PyMem_Free(own);
    release_cache(&c);
    return NULL;
}

/* ---- undecided: Pairs.undecided ---- */

static PyObject *py_undecided(PyObject *self, PyObject *args, PyObject *kwds) {
    static char *kw[] = {"ctx", "rows", "choice", NULL};
    const char *fn = "undecided";
    PyObject *rows_o, *choice_o;
    Context *x;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "O!OO:undecided", kw, &ContextType, &x, &rows_o, &choice_o))
        return NULL;
    Py_buffer rows = {0}, choice = {0};
    PyObject *result = NULL;
    if (view(&rows, rows_o, fn, "rows", 'q', 1, 1) || view(&choice, choice_o, fn, "choice", 'q', 1, 1) ||
        shaped(&choice, fn, "choice", x->t, -1, -1))
        goto done;
    Py_ssize_t n = rows.shape[0], left = 0, m = x->m;
    for (Py_ssize_t e = 0; e < n; e++) {
        int64_t r = *P1(&rows, int64_t, e);
        if (r < 0 || r >= x->t) {
            bad(PyExc_ValueError, fn, "rows: out of range");
            goto done;
        }
    }
    for (Py_ssize_t e = 0; e < n; e++) { /* rows[left] is rows[e] or one read before: compacted in place */
        int64_t r = *P1(&rows, int64_t, e), first = -1;
        int alive = 0;
        for (Py_ssize_t q = 0; q < m && first < 0; q++)
            if (*P2(&x->known_valid, char, r, q)) first = q;
        for (Py_ssize_t q = 0; q < m && first < 0 && !alive; q++) alive = *P2(&x->alive, char, r, q) != 0;
        if (first >= 0 || !alive) *P1(&choice, int64_t, r) = first;
        else *P1(&rows, int64_t, left++) = r;
    }
    result = PyLong_FromSsize_t(left);
done:
    PyBuffer_Release(&rows), PyBuffer_Release(&choice);
    return result;
}

/* ---- centre: the guided search's centre rule (search.guided.centre_rule) ---- */

/* numpy's pairwise summation of a[0..n) (numpy/_core/src/umath/loops_utils.h.src, @TYPE@_pairwise_sum), which
 * its add.reduce runs over a contiguous axis: below 8 terms in order, up to 128 in 8 interleaved partial sums
 * combined as ((0+1)+(2+3))+((4+5)+(6+7)) and the rest in order, beyond that the two halves (the first a
 * multiple of 8) summed so and added. The terms here are >= 0 or NaN, so the sign of a zero start is moot. */
static double pairwise(const double *a, Py_ssize_t n) {
    if (n < 8) {
        double res = 0.0;
        for (Py_ssize_t i = 0; i < n; i++) res += a[i];
        return res;
    }
    if (n <= 128) {
        double r[8], res;
        Py_ssize_t i;
        for (int j = 0; j < 8; j++) r[j] = a[j];
        for (i = 8; i < n - (n % 8); i += 8)
            for (int j = 0; j < 8; j++) r[j] += a[i + j];
        res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; i++) res += a[i];
        return res;
    }
    Py_ssize_t n2 = n / 2;
    n2 -= n2 % 8;
    return pairwise(a, n2) + pairwise(a + n2, n - n2);
}

/* picks[e] = the centre rule of the row rows[e] of alive (t, m), as numpy evaluates
 *     centre = (alive[:, :, None] * unit[None]).sum(axis=1) / alive.sum(axis=1)[:, None]
 *     dist = np.where(alive, ((unit[None] - centre[:, None, :]) ** 2).sum(axis=2), np.inf)
 *     picks = dist.argmin(axis=1)
 * for unit (m, nu) C-contiguous there: the sum over the inputs in input order for nu > 1 (numpy's outer
 * loop), pairwise for nu = 1 (then the inner loop); each distance pairwise over nu; argmin the first
 * least, or the first NaN. */
static PyObject *py_centre(PyObject *self, PyObject *args, PyObject *kwds) {
    static char *kw[] = {"ctx", "rows", "unit", "picks", NULL};
    const char *fn = "centre";
    PyObject *rows_o, *unit_o, *picks_o;
    Context *x;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "O!OOO:centre", kw, &ContextType, &x, &rows_o, &unit_o, &picks_o))
        return NULL;
    Py_buffer rows = {0}, unit = {0}, picks = {0};
    PyObject *result = NULL;
    double *work = NULL;
    if (view(&rows, rows_o, fn, "rows", 'q', 1, 0) || view(&unit, unit_o, fn, "unit", 'd', 2, 0) ||
        view(&picks, picks_o, fn, "picks", 'q', 1, 1))
        goto done;
    Py_ssize_t n = rows.shape[0], m = x->m, nu = unit.shape[1];
    if (shaped(&unit, fn, "unit", m, -1, -1) || shaped(&picks, fn, "picks", n, -1, -1)) goto done;
    if (m == 0 || nu == 0) {
        bad(PyExc_ValueError, fn, "unit: no inputs, or inputs of no component");
        goto done;
    }
    for (Py_ssize_t e = 0; e < n; e++) {
        int64_t r = *P1(&rows, int64_t, e);
        if (r < 0 || r >= x->t) {
            bad(PyExc_ValueError, fn, "rows: out of range");
            goto done;
        }
    }
    /* m + 2 nu doubles: m (t, m) bools and m nu doubles exist, so no overflow */
    work = PyMem_Malloc(((size_t)m + 2 * (size_t)nu) * sizeof(double));
    if (!work) {
        PyErr_NoMemory();
        goto done;
    }
    double *terms = work, *centre = work + m, *sq = centre + nu;
    for (Py_ssize_t e = 0; e < n; e++) {
        int64_t r = *P1(&rows, int64_t, e), count = 0;
        for (Py_ssize_t q = 0; q < m; q++) count += *P2(&x->alive, char, r, q) != 0;
        for (Py_ssize_t k = 0; k < nu; k++) {
            for (Py_ssize_t q = 0; q < m; q++) /* alive * unit: 1.0 or 0.0 times the value, as numpy */
                terms[q] = (*P2(&x->alive, char, r, q) ? 1.0 : 0.0) * *P2(&unit, double, q, k);
            double sum;
            if (nu == 1) {
                sum = pairwise(terms, m);
            } else {
                sum = terms[0];
                for (Py_ssize_t q = 1; q < m; q++) sum += terms[q];
            }
            centre[k] = sum / (double)count; /* no survivor: NaN, and every distance below is inf */
        }
        int64_t best = 0;
        double least = 0.0;
        for (Py_ssize_t q = 0; q < m; q++) {
            double dist = INFINITY;
            if (*P2(&x->alive, char, r, q)) {
                for (Py_ssize_t k = 0; k < nu; k++) {
                    double diff = *P2(&unit, double, q, k) - centre[k];
                    sq[k] = diff * diff;
                }
                dist = pairwise(sq, nu);
            }
            if (dist != dist) { /* argmin: the first NaN */
                best = q;
                break;
            }
            if (q == 0 || dist < least) {
                best = q;
                least = dist;
            }
        }
        *P1(&picks, int64_t, e) = best;
    }
    result = Py_NewRef(Py_None);
done:
    PyMem_Free(work);
    PyBuffer_Release(&rows), PyBuffer_Release(&unit), PyBuffer_Release(&picks);
    return result;
}

/* ---- union_table: BoxUnion.sat ---- */

/* sat = the summed-area table of the cells of the grid (coords, ints: as Context's) that no box [lo_i, hi_i]
 * (M, d) covers, flat in C order with a zero border (BoxUnion.sat, numpy's construction: the boxes' corners
 * +-1 in a difference array, prefix sums along each dimension give every cell's cover count, then the
 * uncovered cells' prefix sums). Every box non-empty, its faces within the grid (else ValueError, sat as
 * it was); work M 2^d + d len(sat). */
static PyObject *py_union_table(PyObject *self, PyObject *args, PyObject *kwds) {
    static char *kw[] = {"coords", "ints", "lo", "hi", "sat", NULL};
    const char *fn = "union_table";
    PyObject *coords_o, *ints_o, *lo_o, *hi_o, *sat_o;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "OOOOO:union_table", kw, &coords_o, &ints_o, &lo_o, &hi_o, &sat_o))
        return NULL;
    Py_buffer coords = {0}, ints_v = {0}, lo = {0}, hi = {0}, sat = {0};
    PyObject *result = NULL;
    if (view(&coords, coords_o, fn, "coords", 'd', 1, 0) || view(&ints_v, ints_o, fn, "ints", 'q', 1, 0) ||
        view(&lo, lo_o, fn, "lo", 'd', 2, 0) || view(&hi, hi_o, fn, "hi", 'd', 2, 0) ||
        view(&sat, sat_o, fn, "sat", 'q', 1, 1))
        goto done;
    Py_ssize_t nbox = lo.shape[0], d = lo.shape[1], size = sat.shape[0];
    if (d < 1 || d > MAXD) {
        PyErr_Format(PyExc_ValueError, "_pairs.union_table: lo: %zd dimensions, 1 to %d (MAXD)", d, MAXD);
        goto done;
    }
    if (shaped(&hi, fn, "hi", nbox, d, -1) || shaped(&ints_v, fn, "ints", 3 * d + 1, -1, -1)) goto done;
    int64_t ints[3 * MAXD + 1];
    for (Py_ssize_t j = 0; j < 3 * d + 1; j++) ints[j] = *P1(&ints_v, int64_t, j);
    if (check_grid(fn, d, ints, coords.shape[0], size) < 0) goto done;
    const int64_t *off = ints, *stride = ints + 2 * d + 1;
    for (Py_ssize_t i = 0; i < nbox; i++)
        for (Py_ssize_t j = 0; j < d; j++) {
            double l = *P2(&lo, double, i, j), h = *P2(&hi, double, i, j);
            if (!(l <= h && *P1(&coords, double, off[j]) <= l && h <= *P1(&coords, double, off[j + 1] - 1))) {
                bad(PyExc_ValueError, fn, "lo, hi: a box empty or beyond the grid (or NaN)");
                goto done;
            }
        }
    for (Py_ssize_t e = 0; e < size; e++) *P1(&sat, int64_t, e) = 0;
    for (Py_ssize_t i = 0; i < nbox; i++) { /* +1 at the corners with an even number of upper faces, else -1 */
        int64_t a_off[MAXD], b_off[MAXD];
        for (Py_ssize_t j = 0; j < d; j++) {
            a_off[j] = (int64_t)bisect_left(&coords, off[j], off[j + 1], *P2(&lo, double, i, j)) * stride[j];
            b_off[j] = (int64_t)bisect_left(&coords, off[j], off[j + 1], *P2(&hi, double, i, j)) * stride[j];
        }
        for (uint64_t corner = 0; corner < ((uint64_t)1 << d); corner++) {
            int64_t flat = 0;
            int uppers = 0;
            for (Py_ssize_t j = 0; j < d; j++) {
                int up = (int)((corner >> (d - 1 - j)) & 1);
                uppers += up;
                flat += up ? b_off[j] : a_off[j];
            }
            *P1(&sat, int64_t, flat) += uppers % 2 ? -1 : 1;
        }
    }
    for (int pass = 0; pass < 2; pass++) {
        for (Py_ssize_t j = 0; j < d; j++) { /* prefix sums along dimension j */
            int64_t c = off[j + 1] - off[j], st = stride[j], span = c * st;
            for (int64_t base = 0; base < size; base += span)
                for (int64_t k = 1; k < c; k++)
                    for (int64_t s = 0; s < st; s++)
                        *P1(&sat, int64_t, base + k * st + s) += *P1(&sat, int64_t, base + (k - 1) * st + s);
        }
        if (pass) break;
        /* The cover counts of the cells (indices < c_j - 1) as 0/1 "uncovered", one index up in every
         * dimension (a zero border below): from the last entry down, each read below where it is written. */
        int64_t idx[MAXD], below = 0;
        for (Py_ssize_t j = 0; j < d; j++) {
            idx[j] = off[j + 1] - off[j] - 1;
            below += stride[j];
        }
        for (Py_ssize_t e = size - 1; e >= 0; e--) {
            int inner = 1;
            for (Py_ssize_t j = 0; j < d; j++) inner &= idx[j] >= 1;
            *P1(&sat, int64_t, e) = inner ? *P1(&sat, int64_t, e - below) <= 0 : 0;
            for (Py_ssize_t j = d - 1; j >= 0; j--) { /* the previous index in C order */
                if (idx[j]-- > 0) break;
                idx[j] = off[j + 1] - off[j] - 1;
            }
        }
    }
    result = Py_NewRef(Py_None);
done:
    PyBuffer_Release(&coords), PyBuffer_Release(&ints_v), PyBuffer_Release(&lo), PyBuffer_Release(&hi);
    PyBuffer_Release(&sat);
    return result;
}

static PyMethodDef methods[] = {
    {"evaluate", (PyCFunction)(void (*)(void))py_evaluate, METH_VARARGS | METH_KEYWORDS,
     "evaluate(ctx, cache, start, rows, inp, lo, hi): cache and absorb one batch (see the C source's header)."},
    {"reuse", (PyCFunction)(void (*)(void))py_reuse, METH_VARARGS | METH_KEYWORDS,
     "reuse(ctx, cache, n) -> hits: absorb the cache's first n entries (see the C source's header)."},
    {"undecided", (PyCFunction)(void (*)(void))py_undecided, METH_VARARGS | METH_KEYWORDS,
     "undecided(ctx, rows, choice) -> count: decide the rows that can be (see the C source's header)."},
    {"centre", (PyCFunction)(void (*)(void))py_centre, METH_VARARGS | METH_KEYWORDS,
     "centre(ctx, rows, unit, picks): the guided search's centre rule (see the C source's header)."},
    {"union_table", (PyCFunction)(void (*)(void))py_union_table, METH_VARARGS | METH_KEYWORDS,
     "union_table(coords, ints, lo, hi, sat): a union's summed-area table (see the C source's header)."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_pairs", "The input search's bookkeeping, compiled.",
                                    -1, methods};

PyMODINIT_FUNC PyInit__pairs(void) {
    for (int i = 0; i < NBUF; i++)
        if (!cache_keys[i] && !(cache_keys[i] = PyUnicode_InternFromString(CACHE[i]))) return NULL;
    if (PyType_Ready(&ContextType) < 0) return NULL;
    PyObject *mod = PyModule_Create(&module);
    if (!mod) return NULL;
    if (PyModule_AddIntConstant(mod, "MAXD", MAXD) < 0 ||
        PyModule_AddObjectRef(mod, "Context", (PyObject *)&ContextType) < 0) {
        Py_DECREF(mod);
        return NULL;
    }
    return mod;
}
