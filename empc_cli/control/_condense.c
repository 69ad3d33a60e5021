/* The condensed QP (3.43)-(3.48) of an affine prediction model with one input, by the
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

static PyMethodDef methods[] = {
    {"condense", condense, METH_VARARGS,
     "The condensed QP [H; g; const] of affine models with one input, into out."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_condense", NULL, -1, methods};

PyMODINIT_FUNC PyInit__condense(void) { return PyModule_Create(&module); }
