/* Three kernels: the condensed QP (below), cond(H) of a stack of matrices and the box-QP
 * solve of control.qp.DaqpBoxQP (each with its own comment further down).
 *
 * The condensed QP (3.43)-(3.48) of an affine prediction model with one input, by the
 * backward recursion of studies/auv/model_casadi._condensed_sx (no Gamma (3.42) is formed):
 *
 *     e_i = A_i e_(i-1) + c_i, e_(-1) = z0          (the prediction under U = 0)
 *     M_j = W_j + A_(j+1)' M_(j+1) A_(j+1),  lambda_j = W_j e_j + A_(j+1)' lambda_(j+1)
 *     H_jj = 2 (B_j' M_j B_j + R),  H_jk = 2 B_j' M_j A_j ... A_(k+1) B_k = H_kj (k < j)
 *     g_j = 2 B_j' lambda_j,  const = z0' Q z0 + sum_j e_j' W_j e_j
 *
 * with W_j = Q (j < Np - 1), S (j = Np - 1); held (one model): H_jk = 2 B' M_j A^(j-k) B with
 * the A^d B formed once, as _condensed_sx. Pure dense linear algebra, no model: A (Np, n, n)
 * row-major, B (Np, n), c (Np, n), or one model (n x n, n, n) held over the horizon; the
 * output is [H (Np x Np, row-major); g (Np); const], the layout of
 * control.condensed.condensed_from_flat. H is exactly symmetric (each H_jk = H_kj is one
 * value, M_j is mirrored from its upper triangle). control.condensed.condense is the test
 * oracle (tests/test_condense_kernel.py).
 * Built by setup.py with -O3 -fno-math-errno -ffp-contract=off: no reassociation and no
 * fused multiply-add, so every sum runs in the order written. The kernel is written for any
 * n and inlined once with n = 5 (the AUV's reduced state) so that its loops unroll. If the
 * build fails, the module is absent and its callers use the all-CasADi condensed QP.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#if defined(__unix__) || defined(__APPLE__)
#include <dlfcn.h>
#define HAVE_DLOPEN 1
#endif
#include <float.h>
#include <limits.h>
#include <math.h>
#include <string.h>

#define MAX_N 16 /* the largest state dimension */

/* a' M a for a symmetric M (n x n, row-major) into out: the upper triangle, mirrored */
static inline __attribute__((always_inline)) void congruence(const double *restrict a,
                                                             const double *restrict M,
                                                             double *restrict T,
                                                             double *restrict out, int n) {
    for (int r = 0; r < n; r++) /* T = M a */
        for (int col = 0; col < n; col++) {
            double s = 0.0;
            for (int m = 0; m < n; m++)
                s += M[r * n + m] * a[m * n + col];
            T[r * n + col] = s;
        }
    for (int r = 0; r < n; r++) /* a' T, r <= col */
        for (int col = r; col < n; col++) {
            double s = 0.0;
            for (int m = 0; m < n; m++)
                s += a[m * n + r] * T[m * n + col];
            out[r * n + col] = out[col * n + r] = s;
        }
}

static inline __attribute__((always_inline)) double quadratic(const double *restrict W,
                                                              const double *restrict x, int n) {
    double s = 0.0;
    for (int r = 0; r < n; r++) {
        double t = 0.0;
        for (int m = 0; m < n; m++)
            t += W[r * n + m] * x[m];
        s += x[r] * t;
    }
    return s;
}

/* the recursion; sa, sv: the step between the models' A and their B, c (0: one model held).
 * scratch: 2 Np n + 3 n^2 + 2 n doubles */
static inline __attribute__((always_inline)) void
condense_n(const double *restrict A, const double *restrict B, const double *restrict c,
           Py_ssize_t sa, Py_ssize_t sv, const double *restrict z0, const double *restrict Q,
           const double *restrict S, double R, double *restrict out, Py_ssize_t Np, int n,
           double *restrict scratch) {
    double *e = scratch, *rows = e + Np * n, *M = rows + Np * n, *Mn = M + n * n;
    double *T = Mn + n * n, *lam = T + n * n, *lam_next = lam + n;
    double *H = out, *g = out + Np * Np;
    const double *prev = z0;
    for (Py_ssize_t i = 0; i < Np; i++) { /* e_i = A_i e_(i-1) + c_i */
        const double *a = A + i * sa, *ci = c + i * sv;
        for (int r = 0; r < n; r++) {
            double s = 0.0;
            for (int m = 0; m < n; m++)
                s += a[r * n + m] * prev[m];
            e[i * n + r] = s + ci[r];
        }
        prev = e + i * n;
    }
    double constant = quadratic(Q, z0, n);
    for (Py_ssize_t j = Np - 1; j >= 0; j--) {
        const double *W = j == Np - 1 ? S : Q, *ej = e + j * n, *b = B + j * sv;
        if (j == Np - 1) {
            for (int r = 0; r < n * n; r++)
                M[r] = W[r];
            for (int r = 0; r < n; r++) {
                double s = 0.0;
                for (int m = 0; m < n; m++)
                    s += 2.0 * W[r * n + m] * ej[m];
                lam[r] = s; /* 2 lambda_j */
            }
        } else {
            const double *a = A + (j + 1) * sa;
            congruence(a, M, T, Mn, n);
            for (int r = 0; r < n * n; r++)
                M[r] = W[r] + Mn[r];
            for (int r = 0; r < n; r++) {
                double s = 0.0, t = 0.0;
                for (int m = 0; m < n; m++) {
                    s += 2.0 * W[r * n + m] * ej[m];
                    t += a[m * n + r] * lam[m];
                }
                lam_next[r] = s + t;
            }
            for (int r = 0; r < n; r++)
                lam[r] = lam_next[r];
        }
        constant += quadratic(W, ej, n);
        double *v = rows + j * n, hjj = 0.0, gj = 0.0;
        for (int col = 0; col < n; col++) { /* the row 2 B_j' M_j */
            double s = 0.0;
            for (int m = 0; m < n; m++)
                s += 2.0 * b[m] * M[m * n + col];
            v[col] = s;
        }
        for (int m = 0; m < n; m++) {
            hjj += v[m] * b[m];
            gj += b[m] * lam[m];
        }
        H[j * Np + j] = hjj + 2.0 * R;
        g[j] = gj;
    }
    if (sa == 0) { /* held: H_jk = v_j A^(j-k) B, the A^d B formed once (into e) */
        double *r = e;
        for (int m = 0; m < n; m++)
            r[m] = B[m];
        for (Py_ssize_t d = 1; d < Np; d++)
            for (int row = 0; row < n; row++) {
                double s = 0.0;
                for (int m = 0; m < n; m++)
                    s += A[row * n + m] * r[(d - 1) * n + m];
                r[d * n + row] = s;
            }
        for (Py_ssize_t j = 1; j < Np; j++)
            for (Py_ssize_t k = 0; k < j; k++) {
                double h = 0.0;
                for (int m = 0; m < n; m++)
                    h += rows[j * n + m] * r[(j - k) * n + m];
                H[j * Np + k] = H[k * Np + j] = h;
            }
        out[Np * Np + Np] = constant;
        return;
    }
    /* H_jk, k < j: v_j <- v_j A_(k+1), H_jk = v_j B_k, for k = j-1 down to 0 */
    for (Py_ssize_t j = 1; j < Np; j++) {
        double *v = rows + j * n;
        for (Py_ssize_t k = j - 1; k >= 0; k--) {
            const double *a = A + (k + 1) * sa, *b = B + k * sv;
            double w[MAX_N], h = 0.0;
            for (int col = 0; col < n; col++) { /* each sum over m in order */
                double s = 0.0;
                for (int m = 0; m < n; m++)
                    s += v[m] * a[m * n + col];
                w[col] = s;
            }
            for (int m = 0; m < n; m++) {
                v[m] = w[m];
                h += w[m] * b[m];
            }
            H[j * Np + k] = H[k * Np + j] = h;
        }
    }
    out[Np * Np + Np] = constant;
}

/* condense(A, B, c, z0, Q, S, R, out): see the file's comment; sizes from the buffers */
static PyObject *condense(PyObject *self, PyObject *args) {
    Py_buffer A, B, c, z0, Q, S, out;
    double R;
    if (!PyArg_ParseTuple(args, "y*y*y*y*y*y*dw*", &A, &B, &c, &z0, &Q, &S, &R, &out))
        return NULL;
    PyObject *result = NULL;
    const Py_ssize_t d = (Py_ssize_t)sizeof(double);
    Py_ssize_t n = z0.len / d, Np = 0, sa = n * n, sv = n;
    /* Np from out: Np^2 + Np + 1 doubles */
    Py_ssize_t size = out.len / d;
    while ((Np + 1) * (Np + 1) + (Np + 1) + 1 <= size)
        Np++;
    if (A.len == n * n * d && B.len == n * d && c.len == n * d)
        sa = sv = 0; /* one model, held */
    int ok = n >= 1 && n <= MAX_N && Np >= 1 && Np * Np + Np + 1 == size && z0.len == n * d &&
             Q.len == n * n * d && S.len == n * n * d &&
             (sa == 0 || (A.len == Np * n * n * d && B.len == Np * n * d && c.len == Np * n * d));
    if (!ok) {
        PyErr_SetString(PyExc_ValueError, "condense: wrong buffer sizes");
        goto done;
    }
    double *scratch = PyMem_Malloc((size_t)(2 * Np * n + 3 * n * n + 2 * n) * sizeof(double));
    if (scratch == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    if (n == 5)
        condense_n(A.buf, B.buf, c.buf, sa, sv, z0.buf, Q.buf, S.buf, R, out.buf, Np, 5, scratch);
    else
        condense_n(A.buf, B.buf, c.buf, sa, sv, z0.buf, Q.buf, S.buf, R, out.buf, Np, (int)n,
                   scratch);
    PyMem_Free(scratch);
    result = Py_NewRef(Py_None);
done:
    PyBuffer_Release(&A);
    PyBuffer_Release(&B);
    PyBuffer_Release(&c);
    PyBuffer_Release(&z0);
    PyBuffer_Release(&Q);
    PyBuffer_Release(&S);
    PyBuffer_Release(&out);
    return result;
}


/* ---- cond(H) (3.40) of a stack of symmetric matrices: largest over smallest eigenvalue ----
 * Each n x n matrix (row-major, symmetric) is reduced by Householder reflections to a
 * tridiagonal T with the same eigenvalues (Golub and Van Loan, algorithm 8.3.1; LAPACK's
 * dsytd2), then only the smallest and the largest eigenvalue of T are found, each by
 * Laguerre's iteration on det(T - x I) from its Gershgorin bound, safeguarded by the Sturm
 * count (LAPACK's dstebz: the number of negative pivots of T - x I is the number of
 * eigenvalues below x), to ~eps ||T||, the accuracy of dsyevd (numpy's eigvalsh). NaN for a
 * matrix with a non-finite entry, inf when the smallest eigenvalue is not positive.
 * control.condensed.cond_hessians_eigvalsh is the fallback and the test oracle
 * (tests/test_condense_kernel.py). */

/* the diagonal d and the squared off-diagonal e2 of T from the symmetric a (overwritten);
 * v, w: n doubles of scratch. symmetric: a is exactly symmetric (a_ij == a_ji bitwise; the
 * rank-2 updates keep it so: each entry is the same two products summed), so that A22 v can
 * be summed by columns, vectorised, with every sum in the same order as by rows. */
static inline __attribute__((always_inline)) void
tridiagonalize(double *restrict a, int n, double *restrict d, double *restrict e2,
               double *restrict v, double *restrict w, int symmetric) {
    for (int k = 0; k < n - 1; k++) {
        double alpha = a[(k + 1) * n + k], xnorm2 = 0.0;
        for (int i = k + 2; i < n; i++)
            xnorm2 += a[i * n + k] * a[i * n + k];
        d[k] = a[k * n + k];
        if (xnorm2 == 0.0) { /* this column is already tridiagonal */
            e2[k] = alpha * alpha;
            continue;
        }
        double beta = -copysign(sqrt(alpha * alpha + xnorm2), alpha);
        double tau = (beta - alpha) / beta, scale = 1.0 / (alpha - beta);
        e2[k] = beta * beta;
        v[k + 1] = 1.0; /* the reflector I - tau v v' on rows and columns k+1..n-1 */
        for (int i = k + 2; i < n; i++)
            v[i] = a[i * n + k] * scale;
        double wv = 0.0;
        if (symmetric) { /* w = tau A22 v by rows of A22 = its columns: each sum over j in
                          * order as below (bitwise), the loop over i vectorised */
            for (int i = k + 1; i < n; i++)
                w[i] = 0.0;
            for (int j = k + 1; j < n; j++) {
                const double vj = v[j], *row = a + j * n;
                for (int i = k + 1; i < n; i++)
                    w[i] += row[i] * vj;
            }
            for (int i = k + 1; i < n; i++) {
                w[i] *= tau;
                wv += w[i] * v[i];
            }
        } else
            for (int i = k + 1; i < n; i++) { /* w = tau A22 v */
                double s = 0.0;
                for (int j = k + 1; j < n; j++)
                    s += a[i * n + j] * v[j];
                w[i] = tau * s;
                wv += w[i] * v[i];
            }
        for (int i = k + 1; i < n; i++) /* w <- w - (tau / 2)(w'v) v */
            w[i] -= 0.5 * tau * wv * v[i];
        for (int i = k + 1; i < n; i++) /* A22 <- A22 - v w' - w v' */
            for (int j = k + 1; j < n; j++)
                a[i * n + j] -= v[i] * w[j] + w[i] * v[j];
    }
    d[n - 1] = a[(n - 1) * n + n - 1];
}

/* The extreme eigenvalues of T (d, e2), each by Laguerre's iteration on p(x) = det(T - x I)
 * = prod q_i(x) from a Gershgorin bound on its side: the pivots q_i = d_i - x - e2_(i-1) /
 * q_(i-1) of the Sturm count. From outside the spectrum of a symmetric T it moves
 * monotonically to the extreme eigenvalue, cubically near it. G = p'/p = sum q_i'/q_i and
 * p''/p come from the pivots' derivatives. Each iterate is kept in a bracket [a, b] updated by
 * the Sturm count at every evaluation (the number of negative pivots: eigenvalues below x);
 * an iterate outside it is replaced by its midpoint. The two iterations run side by side
 * (their pivot recurrences, each a chain of divisions, interleaved in one loop), each with
 * exactly its own operations. */
typedef struct {
    double x, a, b, result; /* iterate, bracket, the eigenvalue once done */
    int which, it, done;    /* 1 the smallest, n the largest; iterations so far; converged */
} laguerre;

/* the Sturm count below[s] and the sums g[s], h[s] at x[s] for each of k iterates (k = 1, 2) */
static inline __attribute__((always_inline)) void
pivot_sums(const double *restrict d, const double *restrict e2, int n, int k,
           const double *restrict x, double pivmin, int *restrict below, double *restrict g,
           double *restrict h) {
    /* 1 / q_(i-1) (1 / q_(-1) = 1): each reciprocal computed once, for both its uses */
    double rq[2] = {1.0, 1.0}, dq[2] = {0.0, 0.0}, ddq[2] = {0.0, 0.0};
    for (int s = 0; s < k; s++) {
        below[s] = 0;
        g[s] = h[s] = 0.0;
    }
    for (int i = 0; i < n; i++) {
        double c = i > 0 ? e2[i - 1] : 0.0;
        for (int s = 0; s < k; s++) {
            double r = rq[s];
            double t = c * r * r; /* e2_(i-1) / q_(i-1)^2 */
            double ddq_new = t * (ddq[s] - 2.0 * dq[s] * dq[s] * r);
            dq[s] = -1.0 + t * dq[s];
            ddq[s] = ddq_new;
            double qi = d[i] - x[s] - c * r;
            if (fabs(qi) < pivmin)
                qi = -pivmin;
            below[s] += qi < 0.0;
            double ri = 1.0 / qi, gi = dq[s] * ri;
            rq[s] = ri;
            g[s] += gi;                 /* (log |p|)' */
            h[s] += gi * gi - ddq[s] * ri; /* -(log |p|)'' */
        }
    }
}

/* one Laguerre step of the iterate s from the sums at its x (at most 128 steps) */
static inline __attribute__((always_inline)) void
laguerre_step(laguerre *s, int below, double g, double h, int n, double tol) {
    if (below >= s->which)
        s->b = s->x;
    else
        s->a = s->x;
    double root = sqrt(fmax((n - 1) * (n * h - g * g), 0.0));
    double denominator = g >= 0.0 ? g + root : g - root;
    double next = s->x - n / denominator;
    if (fabs(next - s->x) <= tol && next >= s->a && next <= s->b) {
        s->result = next; /* converged: the step is below the eigenvalue's accuracy */
        s->done = 1;
        return;
    }
    if (!(next > s->a && next < s->b)) /* outside the bracket (or NaN): bisect */
        next = 0.5 * (s->a + s->b);
    if (s->b - s->a <= tol) {
        s->result = next;
        s->done = 1;
        return;
    }
    s->x = next;
    if (++s->it == 128) {
        s->result = s->x;
        s->done = 1;
    }
}

/* the smallest (lo) and the largest (hi) eigenvalue of T (d, e2) */
static inline __attribute__((always_inline)) void
extreme_eigenvalues(const double *restrict d, const double *restrict e2, int n, double *lo,
                    double *hi) {
    double left = d[0], right = d[0], e2max = 0.0;
    for (int i = 0; i < n; i++) { /* Gershgorin interval */
        double r = (i > 0 ? sqrt(e2[i - 1]) : 0.0) + (i < n - 1 ? sqrt(e2[i]) : 0.0);
        left = fmin(left, d[i] - r);
        right = fmax(right, d[i] + r);
        if (i < n - 1)
            e2max = fmax(e2max, e2[i]);
    }
    const double pivmin = DBL_MIN * fmax(1.0, e2max);
    const double pad = 2.0 * DBL_EPSILON * n * fmax(fabs(left), fabs(right)) + 2.0 * pivmin;
    left -= pad;
    right += pad;
    /* the accuracy of any eigenvalue of T (that of the Sturm count, and of dsyevd) */
    const double tol = 2.0 * DBL_EPSILON * fmax(fabs(left), fabs(right)) + pivmin;
    laguerre s[2] = {{left, left, right, 0.0, 1, 0, 0}, {right, left, right, 0.0, n, 0, 0}};
    int below[2];
    double x[2], g[2], h[2];
    while (!s[0].done && !s[1].done) { /* both, interleaved */
        x[0] = s[0].x;
        x[1] = s[1].x;
        pivot_sums(d, e2, n, 2, x, pivmin, below, g, h);
        laguerre_step(&s[0], below[0], g[0], h[0], n, tol);
        laguerre_step(&s[1], below[1], g[1], h[1], n, tol);
    }
    for (int k = 0; k < 2; k++) /* the one not done yet */
        while (!s[k].done) {
            pivot_sums(d, e2, n, 1, &s[k].x, pivmin, below, g, h);
            laguerre_step(&s[k], below[0], g[0], h[0], n, tol);
        }
    *lo = s[0].result;
    *hi = s[1].result;
}

static inline __attribute__((always_inline)) double condition_n(const double *restrict m, int n,
                                                                double *restrict work) {
    double *a = work, *d = a + n * n, *e2 = d + n, *v = e2 + n, *w = v + n;
    double total = 0.0;
    for (int i = 0; i < n * n; i++) {
        a[i] = m[i];
        total += 0.0 * m[i]; /* NaN when an entry is not finite */
    }
    if (total != 0.0)
        return NAN;
    int symmetric = 1;
    for (int i = 0; i < n && symmetric; i++)
        for (int j = 0; j < i; j++)
            symmetric &= m[i * n + j] == m[j * n + i];
    double lo, hi;
    tridiagonalize(a, n, d, e2, v, w, symmetric);
    extreme_eigenvalues(d, e2, n, &lo, &hi);
    return lo > 0.0 ? hi / lo : INFINITY;
}

/* condition_n, n = 30 (the AUV's horizon) with its loops unrolled; with GCC on x86-64 glibc
 * compiled for AVX2 too, chosen at load by the CPU (target_clones, glibc's ifunc): only the
 * elementwise loops get wider vectors (no sum is reassociated and there is no FMA:
 * -ffp-contract=off), so the values are bitwise those of the default build */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__GLIBC__)
__attribute__((target_clones("avx2", "default")))
#endif
static double condition_any(const double *restrict m, int n, double *restrict work) {
    return n == 30 ? condition_n(m, 30, work) : condition_n(m, n, work);
}

/* conditions(matrices, out): cond of each matrix of a sequence of K C-contiguous n x n float64
 * arrays (e.g. the views of one stack, or the H of every MPC step as they came), into out (K) */
static PyObject *conditions(PyObject *self, PyObject *args) {
    PyObject *sequence;
    Py_buffer out;
    if (!PyArg_ParseTuple(args, "Ow*", &sequence, &out))
        return NULL;
    PyObject *result = NULL, *items = PySequence_Fast(sequence, "conditions: need a sequence");
    double *work = NULL;
    if (items == NULL)
        goto done;
    const Py_ssize_t K = PySequence_Fast_GET_SIZE(items);
    if (out.len != K * (Py_ssize_t)sizeof(double)) {
        PyErr_SetString(PyExc_ValueError, "conditions: out must hold one float64 per matrix");
        goto done;
    }
    double *cond = out.buf;
    Py_ssize_t n = -1;
    for (Py_ssize_t k = 0; k < K; k++) {
        Py_buffer m;
        if (PyObject_GetBuffer(PySequence_Fast_GET_ITEM(items, k), &m,
                               PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0)
            goto done;
        int ok = m.ndim == 2 && m.shape[0] == m.shape[1] && m.shape[0] >= 1 &&
                 m.format != NULL && strcmp(m.format, "d") == 0 && (n < 0 || m.shape[0] == n);
        if (ok && n < 0) {
            n = m.shape[0];
            work = PyMem_Malloc((size_t)(n * n + 4 * n) * sizeof(double));
            if (work == NULL) {
                PyBuffer_Release(&m);
                PyErr_NoMemory();
                goto done;
            }
        }
        if (!ok) {
            PyBuffer_Release(&m);
            PyErr_SetString(PyExc_ValueError,
                            "conditions: need square float64 matrices, all of one size");
            goto done;
        }
        cond[k] = condition_any(m.buf, (int)n, work);
        PyBuffer_Release(&m);
    }
    result = Py_NewRef(Py_None);
done:
    PyMem_Free(work);
    Py_XDECREF(items);
    PyBuffer_Release(&out);
    return result;
}


/* ---- The box QP of control.qp.DaqpBoxQP, by DAQP's own C functions ----
 * The daqp Python package (a Cython module) wraps a C library whose functions its shared
 * object exports; daqp_bind finds them there (dlopen of that already loaded object) so that
 * one call here does what DaqpBoxQP.solve's Python code did around daqp.solve and
 * daqp.Model: the same DAQP calls on the same data (so the same u, multipliers, exit flags
 * and iterations, bitwise), and the bookkeeping in C: the finiteness checks, "is H the
 * previous call's H", the warm start, the cold retry, the clip into the box and the optimal
 * active set. The three structs below declare the layout of DAQP 0.11's problem and result
 * (its types.h and api.h); control.qp binds them only to that version (anything else keeps
 * the Python path). The settings are DAQP's defaults, filled by daqp_default_settings into an
 * opaque buffer; the workspace of the repeated-H path is an opaque zeroed buffer (328 bytes
 * in 0.11) set up and freed only by DAQP's functions. */
typedef struct { /* DAQPProblem */
    int n, m, ms;
    double *H, *f, *A, *bupper, *blower;
    int *sense, *break_points;
    int nh, problem_type;
} daqp_problem;

typedef struct { /* DAQPResult */
    double *x, *lam, fval, soft_slack;
    int exitflag, iter, nodes;
    double solve_time, setup_time;
} daqp_result;

typedef void (*quadprog_fn)(daqp_result *, daqp_problem *, void *);
typedef void (*settings_fn)(void *);
typedef int (*setup_fn)(daqp_problem *, void *, double *, int);
typedef int (*update_fn)(int, void *, daqp_problem *);
typedef void (*solve_fn)(daqp_result *, void *);
typedef void (*free_fn)(void *);

static struct {
    quadprog_fn quadprog;
    settings_fn default_settings, allocate_settings;
    setup_fn setup;
    update_fn update;
    solve_fn solve;
    free_fn free_workspace, free_ldp;
} daqp_api;

#define DAQP_WORK_BYTES 4096 /* >= sizeof(DAQPWorkspace), 328 in daqp 0.11 */
#define DAQP_UPDATE_V_SENSE (4 | 16) /* DAQP_UPDATE_v | DAQP_UPDATE_sense */

/* daqp_bind(path): find DAQP's functions in the loaded daqp extension at path */
static PyObject *daqp_bind(PyObject *self, PyObject *args) {
    const char *path;
    if (!PyArg_ParseTuple(args, "s", &path))
        return NULL;
#ifndef HAVE_DLOPEN
    PyErr_SetString(PyExc_ImportError, "daqp_bind: no dlopen on this platform");
    return NULL;
#else
    void *lib = dlopen(path, RTLD_NOW | RTLD_NOLOAD);
    if (lib == NULL)
        lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        PyErr_Format(PyExc_ImportError, "daqp_bind: %s", dlerror());
        return NULL;
    }
    void *f[8];
    const char *names[8] = {"daqp_quadprog",   "daqp_default_settings", "allocate_daqp_settings",
                            "setup_daqp_main", "daqp_update_ldp",       "daqp_solve",
                            "free_daqp_workspace", "free_daqp_ldp"};
    for (int i = 0; i < 8; i++)
        if ((f[i] = dlsym(lib, names[i])) == NULL) {
            PyErr_Format(PyExc_ImportError, "daqp_bind: no %s in %s", names[i], path);
            return NULL;
        }
    daqp_api.quadprog = (quadprog_fn)f[0];
    daqp_api.default_settings = (settings_fn)f[1];
    daqp_api.allocate_settings = (settings_fn)f[2];
    daqp_api.setup = (setup_fn)f[3];
    daqp_api.update = (update_fn)f[4];
    daqp_api.solve = (solve_fn)f[5];
    daqp_api.free_workspace = (free_fn)f[6];
    daqp_api.free_ldp = (free_fn)f[7];
    return Py_NewRef(Py_None);
#endif
}

typedef struct {
    Py_ssize_t nu;
    int bounds_nan, has_H, has_work;
    double *H, *lb, *ub, *f, *lam; /* H: the previous call's; f: this call's g */
    int *sense;
    daqp_problem qp;                       /* the workspace's problem (repeated H) */
    double settings[64];                   /* DAQP's default settings (opaque) */
    double work[DAQP_WORK_BYTES / sizeof(double)]; /* DAQPWorkspace (opaque) */
} box_state;

static void box_free_work(box_state *s) {
    if (s->has_work) { /* as daqp.Model's dealloc */
        daqp_api.free_workspace(s->work);
        daqp_api.free_ldp(s->work);
        s->has_work = 0;
    }
}

static void box_destroy(PyObject *capsule) {
    box_state *s = PyCapsule_GetPointer(capsule, "empc.daqp_box");
    if (s == NULL)
        return;
    box_free_work(s);
    PyMem_Free(s->H);
    PyMem_Free(s);
}

/* daqp_box_new(lb, ub): the state of one DaqpBoxQP (bounds copied) as a capsule */
static PyObject *daqp_box_new(PyObject *self, PyObject *args) {
    Py_buffer lb, ub;
    if (daqp_api.quadprog == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "daqp_box_new: daqp_bind first");
        return NULL;
    }
    if (!PyArg_ParseTuple(args, "y*y*", &lb, &ub))
        return NULL;
    PyObject *capsule = NULL;
    const Py_ssize_t nu = lb.len / (Py_ssize_t)sizeof(double);
    if (nu < 1 || nu > INT_MAX / 8 || ub.len != lb.len) {
        PyErr_SetString(PyExc_ValueError, "daqp_box_new: need lb and ub of one size n >= 1");
        goto done;
    }
    box_state *s = PyMem_Calloc(1, sizeof(box_state));
    double *data = PyMem_Malloc((size_t)(nu * nu + 4 * nu) * sizeof(double) +
                                (size_t)nu * sizeof(int));
    if (s == NULL || data == NULL) {
        PyMem_Free(s);
        PyMem_Free(data);
        PyErr_NoMemory();
        goto done;
    }
    s->nu = nu;
    s->H = data;
    s->lb = data + nu * nu;
    s->ub = s->lb + nu;
    s->f = s->ub + nu;
    s->lam = s->f + nu;
    s->sense = (int *)(s->lam + nu);
    memcpy(s->lb, lb.buf, (size_t)lb.len);
    memcpy(s->ub, ub.buf, (size_t)ub.len);
    for (Py_ssize_t i = 0; i < nu; i++)
        s->bounds_nan |= isnan(s->lb[i]) || isnan(s->ub[i]);
    daqp_api.default_settings(s->settings);
    capsule = PyCapsule_New(s, "empc.daqp_box", box_destroy);
    if (capsule == NULL) {
        PyMem_Free(data);
        PyMem_Free(s);
    }
done:
    PyBuffer_Release(&lb);
    PyBuffer_Release(&ub);
    return capsule;
}

/* the sum in order: finite only if every entry is (or NaN, inf - inf; an overflow too) */
static inline double total(const double *a, Py_ssize_t n) {
    double s = 0.0;
    for (Py_ssize_t i = 0; i < n; i++)
        s += a[i];
    return s;
}

/* one DAQP solve from the sense flags in s->sense (0, or the warm start's 1 / 3), g in s->f:
 * daqp_quadprog for a new H (what daqp.solve calls), else the workspace set up for H once
 * and updated with g and sense (what daqp.Model.setup / update / solve call). The exit
 * flag; iterations added to *iterations. */
static int box_daqp(box_state *s, int same, double *u, int *iterations) {
    const int nu = (int)s->nu;
    daqp_result res = {u, s->lam, 0.0, 0.0, 0, 0, 0, 0.0, 0.0};
    if (!same) {
        daqp_problem qp = {nu, nu, nu, s->H, s->f, NULL, s->ub, s->lb, s->sense, NULL, 0, 0};
        daqp_api.quadprog(&res, &qp, s->settings);
        *iterations += res.iter;
        return res.exitflag;
    }
    int flag;
    if (!s->has_work) {
        memset(s->work, 0, sizeof(s->work));
        daqp_api.allocate_settings(s->work);
        s->qp = (daqp_problem){nu, nu, nu, s->H, s->f, NULL, s->ub, s->lb, s->sense, NULL, 0, 0};
        double setup_time = 0.0;
        s->has_work = 1;
        flag = daqp_api.setup(&s->qp, s->work, &setup_time, 0);
        if (flag < 0) /* as daqp.Model.setup after a failed setup_daqp */
            daqp_api.allocate_settings(s->work);
    } else
        flag = daqp_api.update(DAQP_UPDATE_V_SENSE, s->work, &s->qp);
    if (flag < 0) { /* setup or update failed: no workspace kept */
        box_free_work(s);
        return flag;
    }
    daqp_api.solve(&res, s->work);
    *iterations += res.iter;
    return res.exitflag;
}

/* DAQP exit flags (daqp constants.h) as control.status.Status: 1 optimal (0), 2 soft
 * optimum, -2 cycling, -4 iteration limit (1 inaccurate), -1 infeasible (2), else 3 */
static int box_status(int exitflag) {
    switch (exitflag) {
    case 1:
        return 0;
    case 2:
    case -2:
    case -4:
        return 1;
    case -1:
        return 2;
    default:
        return 3;
    }
}

/* a C-contiguous buffer of one element type ("d" float64, "i" intc), else ValueError */
static int typed_buffer(PyObject *obj, Py_buffer *view, const char *format) {
    if (PyObject_GetBuffer(obj, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0)
        return -1;
    if (view->format == NULL || strcmp(view->format, format) != 0) {
        PyBuffer_Release(view);
        view->obj = NULL;
        PyErr_Format(PyExc_ValueError, "daqp_box: need %s arrays", format);
        return -1;
    }
    return 0;
}

/* daqp_box(state, H, g, warm, u, active) -> (status, iterations): DaqpBoxQP.solve (see
 * control/qp.py) into u (n) and active (n, intc) when the status is 0 (optimal) */
static PyObject *daqp_box(PyObject *self, PyObject *args) {
    PyObject *capsule, *H_obj, *g_obj, *warm_obj;
    Py_buffer H = {0}, g = {0}, u, active, warm = {0};
    if (!PyArg_ParseTuple(args, "OOOOw*w*", &capsule, &H_obj, &g_obj, &warm_obj, &u, &active))
        return NULL;
    PyObject *result = NULL;
    const int has_warm = warm_obj != Py_None;
    box_state *s = PyCapsule_GetPointer(capsule, "empc.daqp_box");
    if (s == NULL || typed_buffer(H_obj, &H, "d") < 0 || typed_buffer(g_obj, &g, "d") < 0 ||
        (has_warm && typed_buffer(warm_obj, &warm, "i") < 0))
        goto done;
    const Py_ssize_t nu = s->nu, d = (Py_ssize_t)sizeof(double);
    if (H.len != nu * nu * d || g.len != nu * d || u.len != nu * d ||
        active.len != nu * (Py_ssize_t)sizeof(int) ||
        (has_warm && warm.len != nu * (Py_ssize_t)sizeof(int))) {
        PyErr_SetString(PyExc_ValueError, "daqp_box: wrong buffer sizes");
        goto done;
    }
    const double *h = H.buf, *gv = g.buf;
    int same = s->has_H, status = 4, iterations = 0; /* 4: non-finite data */
    for (Py_ssize_t i = 0; same && i < nu * nu; i++)
        same = h[i] == s->H[i];
    if (!isfinite(total(gv, nu)) || s->bounds_nan || (!same && !isfinite(total(h, nu * nu))))
        goto finish;
    if (!same) { /* a new H: daqp_quadprog; the workspace of the old one freed */
        memcpy(s->H, h, (size_t)H.len);
        s->has_H = 1;
        box_free_work(s);
    }
    memcpy(s->f, gv, (size_t)g.len);
    double *x = u.buf;
    int exitflag;
    Py_BEGIN_ALLOW_THREADS;
    if (has_warm)
        memcpy(s->sense, warm.buf, (size_t)warm.len);
    else
        memset(s->sense, 0, (size_t)nu * sizeof(int));
    exitflag = box_daqp(s, same, x, &iterations);
    if (exitflag != 1 && has_warm) { /* a warm start that did not end optimal: cold */
        memset(s->sense, 0, (size_t)nu * sizeof(int));
        exitflag = box_daqp(s, same, x, &iterations);
    }
    status = box_status(exitflag);
    if (status == 0 && !isfinite(total(x, nu)))
        status = 4; /* a non-finite solution */
    if (status == 0) {
        int *act = active.buf;
        for (Py_ssize_t i = 0; i < nu; i++) { /* into the box; the active bounds */
            double v = x[i] < s->lb[i] ? s->lb[i] : x[i];
            x[i] = v > s->ub[i] ? s->ub[i] : v;
            act[i] = s->lam[i] > 0.0 ? 1 : s->lam[i] < 0.0 ? 3 : 0;
        }
    }
    Py_END_ALLOW_THREADS;
finish:
    result = Py_BuildValue("ii", status, iterations);
done:
    if (warm.obj != NULL)
        PyBuffer_Release(&warm);
    if (H.obj != NULL)
        PyBuffer_Release(&H);
    if (g.obj != NULL)
        PyBuffer_Release(&g);
    PyBuffer_Release(&u);
    PyBuffer_Release(&active);
    return result;
}

static PyMethodDef methods[] = {
    {"condense", condense, METH_VARARGS,
     "The condensed QP [H; g; const] of affine models with one input, into out."},
    {"conditions", conditions, METH_VARARGS,
     "cond(H) of each symmetric matrix of a sequence of K (n, n) arrays, into out (K,)."},
    {"daqp_bind", daqp_bind, METH_VARARGS, "Find DAQP's C functions in the daqp extension."},
    {"daqp_box_new", daqp_box_new, METH_VARARGS, "The state of one DAQP box-QP solver."},
    {"daqp_box", daqp_box, METH_VARARGS, "One box-QP solve (control.qp.DaqpBoxQP.solve)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_condense", NULL, -1, methods};

PyMODINIT_FUNC PyInit__condense(void) { return PyModule_Create(&module); }
