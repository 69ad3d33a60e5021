/* The filters' transition (5.53a-b) of the photobioreactor on many rows at once, in C with
 * glibc's vector math library (libmvec): the particle filter's map (docs/performance.md).
 *
 * The arithmetic is that of the Python reference in model.py, in the same order: growth_rate
 * (5.48)-(5.50), rhs (5.44)-(5.46), step_rows (RK4 stage by stage) and transition_rows
 * (scaling, noise), with rewritings that round differently (last ulps; the numba kernel, which
 * the EKF's finite-difference Jacobian uses, keeps the reference's form): X^C2 of (5.49) as
 * exp(C2 log X) (X >= X_floor > 0; libmvec's vector pow costs ~1.5x its log + exp), the two
 * exponentials of (5.50) as one, exp((1 - e) + (1 - s)), and the divisions by the constants
 * E_opt, TIC_opt, Y_XS and the carbonate factor as products by their reciprocals (hoisted out
 * of the loops; a vector division costs several products). Each took 12-17 % of the map's
 * time (docs/performance.md).
 * tests/test_pbr_model.py holds this kernel to the Python step to 1e-12. Built by setup.py
 * with -O3 -fno-math-errno -ffp-contract=off -fopenmp-simd: the loops over rows are
 * vectorised by `#pragma omp simd` without reassociating anything (no -ffast-math, no fused
 * multiply-add), and exp and log, declared below as SIMD functions, become libmvec's
 * vector functions (at most 4 ulp, against glibc's scalar ones at < 1 ulp). target_clones
 * compiles the kernel for AVX-512, AVX2 and the x86-64 baseline and picks one when the module
 * loads. If the build fails (no compiler, no libmvec), the module is absent and model.py uses
 * the numba kernel.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

/* glibc's math.h declares the SIMD variants only under -ffast-math; declared here instead */
#pragma omp declare simd notinbranch
extern double exp(double);
#pragma omp declare simd notinbranch
extern double log(double);
extern double pow(double, double); /* scalar: once per call, the carbonate factor */

/* the fields of model.PbrParams, in that order (model.params_array) */
typedef struct {
    double E_opt, TIC_opt, C1, C2, K1, K2, kLa, m, Y_XS, H, V, A_r, X_in, TIC_in, X_floor;
} PbrParams;
#define N_PARAMS 15
#define BLOCK 256 /* rows per block: the eight stage arrays stay in the L1 cache */

/* Python's max(a, b) for floats: b if b > a else a */
static inline double max2(double a, double b) { return b > a ? b : a; }

/* model.growth_rate, (5.48)-(5.50) */
static inline double growth_rate(double X, double TIC, double mu_max, double I_in,
                                 const PbrParams *p) {
    double Xl = max2(X, p->X_floor);
    double I_out = p->C1 * I_in * exp(p->C2 * log(Xl));                       /* (5.49) */
    double e = max2((I_in - I_out) * p->A_r / (p->V * Xl), 0.0) * (1.0 / p->E_opt); /* (5.48) */
    double s = max2(TIC, 0.0) * (1.0 / p->TIC_opt);
    return mu_max * e * s * exp((1.0 - e) + (1.0 - s));                         /* (5.50) */
}

/* model.rhs, (5.44) with F_in = F_out */
static inline void rhs(double X, double TIC, double mu_max, double F, double I_in, double PCO2,
                       double cf, const PbrParams *p, double *dX, double *dTIC) {
    double D = F / p->V;
    double mu = growth_rate(X, TIC, mu_max, I_in, p);
    double Xp = max2(X, 0.0);
    double co2_star = PCO2 / p->H; /* (5.45) */
    double co2 = TIC * (1.0 / cf); /* (5.46) */
    *dX = D * p->X_in + mu * Xp - D * X;
    *dTIC = D * p->TIC_in - D * TIC - mu * Xp * (1.0 / p->Y_XS) - p->m * Xp + p->kLa * (co2_star - co2);
}

/* model.step_rows on rows [0, n) of X, TIC, mu (n <= BLOCK), in place */
__attribute__((target_clones("avx512f", "avx2", "default"))) static void
step_block(double *restrict X, double *restrict TIC, const double *restrict mu, Py_ssize_t n,
           const double *u, double dt, int substeps, const PbrParams *p, double cf) {
    double k1x[BLOCK], k1c[BLOCK], k2x[BLOCK], k2c[BLOCK];
    double k3x[BLOCK], k3c[BLOCK], k4x[BLOCK], k4c[BLOCK];
    double h = dt / substeps, F = u[0], I_in = u[1], PCO2 = u[3];
    for (int sub = 0; sub < substeps; sub++) {
#pragma omp simd
        for (Py_ssize_t i = 0; i < n; i++)
            rhs(X[i], TIC[i], mu[i], F, I_in, PCO2, cf, p, &k1x[i], &k1c[i]);
#pragma omp simd
        for (Py_ssize_t i = 0; i < n; i++)
            rhs(X[i] + 0.5 * h * k1x[i], TIC[i] + 0.5 * h * k1c[i], mu[i], F, I_in, PCO2, cf, p,
                &k2x[i], &k2c[i]);
#pragma omp simd
        for (Py_ssize_t i = 0; i < n; i++)
            rhs(X[i] + 0.5 * h * k2x[i], TIC[i] + 0.5 * h * k2c[i], mu[i], F, I_in, PCO2, cf, p,
                &k3x[i], &k3c[i]);
#pragma omp simd
        for (Py_ssize_t i = 0; i < n; i++)
            rhs(X[i] + h * k3x[i], TIC[i] + h * k3c[i], mu[i], F, I_in, PCO2, cf, p, &k4x[i],
                &k4c[i]);
#pragma omp simd
        for (Py_ssize_t i = 0; i < n; i++) {
            X[i] += h / 6.0 * (k1x[i] + 2.0 * k2x[i] + 2.0 * k3x[i] + k4x[i]);
            TIC[i] += h / 6.0 * (k1c[i] + 2.0 * k2c[i] + 2.0 * k3c[i] + k4c[i]);
        }
    }
}

/* transition_rows(Z, W, u, dt, substeps, scale, mu_max, params, out, n, k): model.transition_rows
 * written into out; Z, W, out C-contiguous n x k float64 (k = 2 or 3), u 4, scale k, params 15 */
static PyObject *transition_rows(PyObject *self, PyObject *args) {
    Py_buffer Z, W, u, scale, params, out;
    double dt, mu_max;
    int substeps;
    Py_ssize_t n, k;
    if (!PyArg_ParseTuple(args, "y*y*y*diy*dy*w*nn", &Z, &W, &u, &dt, &substeps, &scale, &mu_max,
                          &params, &out, &n, &k))
        return NULL;
    PyObject *result = NULL;
    Py_ssize_t size = n * k * (Py_ssize_t)sizeof(double);
    if ((k != 2 && k != 3) || n < 0 || substeps < 1 || Z.len != size || W.len != size ||
        out.len != size || u.len != 4 * (Py_ssize_t)sizeof(double) ||
        scale.len != k * (Py_ssize_t)sizeof(double) ||
        params.len != N_PARAMS * (Py_ssize_t)sizeof(double)) {
        PyErr_SetString(PyExc_ValueError, "transition_rows: wrong buffer sizes");
        goto done;
    }
    const double *z = Z.buf, *w = W.buf, *uu = u.buf, *sc = scale.buf;
    double *o = out.buf;
    const PbrParams *p = params.buf;
    double h_ion = pow(10.0, -uu[2]); /* carbonate_factor (5.46)-(5.47), pH held */
    double cf = 1.0 + p->K1 / h_ion + p->K1 * p->K2 / (h_ion * h_ion);
    double X[BLOCK], TIC[BLOCK], mu[BLOCK];
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t start = 0; start < n; start += BLOCK) {
        Py_ssize_t m = n - start < BLOCK ? n - start : BLOCK;
        const double *zb = z + start * k, *wb = w + start * k;
        double *ob = o + start * k;
        for (Py_ssize_t i = 0; i < m; i++) {
            X[i] = zb[i * k] * sc[0];
            TIC[i] = zb[i * k + 1] * sc[1];
            mu[i] = k == 3 ? zb[i * k + 2] * sc[2] : mu_max;
        }
        step_block(X, TIC, mu, m, uu, dt, substeps, p, cf);
        for (Py_ssize_t i = 0; i < m; i++) {
            ob[i * k] = X[i] / sc[0] + wb[i * k];
            ob[i * k + 1] = TIC[i] / sc[1] + wb[i * k + 1];
            if (k == 3)
                ob[i * k + 2] = zb[i * k + 2] + wb[i * k + 2];
        }
    }
    Py_END_ALLOW_THREADS
    result = Py_NewRef(Py_None);
done:
    PyBuffer_Release(&Z);
    PyBuffer_Release(&W);
    PyBuffer_Release(&u);
    PyBuffer_Release(&scale);
    PyBuffer_Release(&params);
    PyBuffer_Release(&out);
    return result;
}

static PyMethodDef methods[] = {
    {"transition_rows", transition_rows, METH_VARARGS,
     "model.transition_rows into a preallocated output (vector exp and log)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_rk4_simd", NULL, -1, methods};

PyMODINIT_FUNC PyInit__rk4_simd(void) { return PyModule_Create(&module); }
