/* The dense MPC back-end's active-set loop (rtvla.models.mpc.dense), in C.
   The same algorithm as DenseActiveSetBackend's numpy version: the same
   tolerances, warm start, merged y_0 row and refinement. Compiled on first
   use by rtvla.models.mpc.c_kernel.load(), loaded with ctypes. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define OK 0
#define INFEASIBLE 1
#define FAILED 2

typedef struct {
  int n, N, m4, npar, ncol, cap, max_iter;
  double tol;
  const double *W, *off, *sgn8, *mid, *half, *half_rel, *lohi, *lohi_rel, *S, *HCT, *diagS;
  const int *shift;
  int *wm, *wrows, *rows, *act;
  double *wsig, *sig, *Z, *c, *cstart, *tmp, *midj, *halfj, *lohij, *B, *SAsT, *u, *rt, *Czt, *M, *Lc, *beta;
} Ctx;

void *rtvla_create(const int *dims, double tol, const double *W, const double *off, const double *sgn8,
                   const double *mid, const double *half, const double *half_rel, const double *lohi,
                   const double *lohi_rel, const double *S, const double *HCT, const double *diagS,
                   const int *shift) {
  Ctx *k = (Ctx *)calloc(1, sizeof(Ctx));
  k->n = dims[0]; k->N = dims[1]; k->cap = dims[2]; k->max_iter = dims[3];
  k->m4 = 4 * k->N; k->npar = k->N + 4; k->ncol = k->N + k->m4 + 8; k->tol = tol;
  k->W = W; k->off = off; k->sgn8 = sgn8; k->mid = mid; k->half = half; k->half_rel = half_rel;
  k->lohi = lohi; k->lohi_rel = lohi_rel; k->S = S; k->HCT = HCT; k->diagS = diagS; k->shift = shift;
  int n = k->n, m4 = k->m4, cap = k->cap;
  k->wm = (int *)calloc(n, sizeof(int));
  k->wrows = (int *)calloc((size_t)n * cap, sizeof(int));
  k->wsig = (double *)calloc((size_t)n * cap, sizeof(double));
  k->rows = (int *)calloc(cap, sizeof(int));
  k->act = (int *)calloc(m4, sizeof(int));
  k->sig = (double *)calloc(cap, sizeof(double));
  k->Z = (double *)calloc(k->ncol, sizeof(double));
  k->c = (double *)calloc(m4, sizeof(double));
  k->cstart = (double *)calloc(m4, sizeof(double));
  k->tmp = (double *)calloc(m4, sizeof(double));
  k->midj = (double *)calloc(m4, sizeof(double));
  k->halfj = (double *)calloc(m4, sizeof(double));
  k->lohij = (double *)calloc(2 * m4, sizeof(double));
  k->B = (double *)calloc((size_t)cap * cap, sizeof(double));
  k->SAsT = (double *)calloc((size_t)cap * m4, sizeof(double));
  k->u = (double *)calloc(cap, sizeof(double));
  k->rt = (double *)calloc(cap, sizeof(double));
  k->Czt = (double *)calloc(m4, sizeof(double));
  k->M = (double *)calloc((size_t)cap * cap, sizeof(double));
  k->Lc = (double *)calloc((size_t)cap * cap, sizeof(double));
  k->beta = (double *)calloc(cap, sizeof(double));
  return k;
}

void rtvla_destroy(void *h) {
  Ctx *k = (Ctx *)h;
  if (!k) return;
  free(k->wm); free(k->wrows); free(k->wsig); free(k->rows); free(k->act); free(k->sig); free(k->Z);
  free(k->c); free(k->cstart); free(k->tmp); free(k->midj); free(k->halfj); free(k->lohij); free(k->B);
  free(k->SAsT); free(k->u); free(k->rt); free(k->Czt); free(k->M); free(k->Lc); free(k->beta);
  free(k);
}

void rtvla_reset(void *h) {
  Ctx *k = (Ctx *)h;
  memset(k->wm, 0, sizeof(int) * k->n);
}

/* Cholesky of the m x m matrix M (stride m) into L; returns 0 if not positive definite
   or if a pivot^2 is below rel * maxdiag. */
static int chol(const double *M, double *L, int m, double floor) {
  for (int i = 0; i < m; i++) {
    for (int j = 0; j <= i; j++) {
      double s = M[i * m + j];
      for (int q = 0; q < j; q++) s -= L[i * m + q] * L[j * m + q];
      if (i == j) {
        if (!(s > floor)) return 0;
        L[i * m + i] = sqrt(s);
      } else {
        L[i * m + j] = s / L[j * m + j];
      }
    }
  }
  return 1;
}

static void chol_solve(const double *L, int m, const double *b, double *x) {
  for (int i = 0; i < m; i++) {
    double s = b[i];
    for (int q = 0; q < i; q++) s -= L[i * m + q] * x[q];
    x[i] = s / L[i * m + i];
  }
  for (int i = m - 1; i >= 0; i--) {
    double s = x[i];
    for (int q = i + 1; q < m; q++) s -= L[q * m + i] * x[q];
    x[i] = s / L[i * m + i];
  }
}

/* Goldfarb-Idnani on one joint; see DenseActiveSetBackend._gi (the same steps). */
static int gi(Ctx *k, double *c, const double *mid, const double *half, const double *lohi, int *m_io,
              int *iters) {
  const int m4 = k->m4, cap = k->cap, nmax = k->N;
  const double *S = k->S, *diagS = k->diagS;
  int *rows = k->rows, *act = k->act;
  double *sig = k->sig, *u = k->u, *B = k->B, *SAsT = k->SAsT, *rt = k->rt, *Czt = k->Czt;
  int m = *m_io;
  /* Warm start: the EQP on the shifted set, made dual feasible. */
  while (m > 0) {
    double dmax = 0.0;
    for (int a = 0; a < m; a++) {
      if (diagS[rows[a]] > dmax) dmax = diagS[rows[a]];
      for (int b = 0; b < m; b++) k->M[a * m + b] = sig[a] * sig[b] * S[rows[a] * m4 + rows[b]];
    }
    if (!chol(k->M, k->Lc, m, 1e-10 * dmax)) { m = 0; break; }
    for (int a = 0; a < m; a++) k->beta[a] = sig[a] * (lohi[rows[a] + (sig[a] < 0 ? m4 : 0)] - c[rows[a]]);
    chol_solve(k->Lc, m, k->beta, u);
    int kmin = 0;
    for (int a = 1; a < m; a++) if (u[a] < u[kmin]) kmin = a;
    if (u[kmin] < -1e-12) {
      for (int a = kmin; a < m - 1; a++) { rows[a] = rows[a + 1]; sig[a] = sig[a + 1]; }
      m--;
      continue;
    }
    for (int a = 0; a < m; a++) if (u[a] < 0) u[a] = 0.0;
    for (int col = 0; col < m; col++) {  /* B = M^-1 */
      for (int a = 0; a < m; a++) k->beta[a] = (a == col) ? 1.0 : 0.0;
      chol_solve(k->Lc, m, k->beta, k->tmp);
      for (int a = 0; a < m; a++) B[a * cap + col] = k->tmp[a];
    }
    for (int a = 0; a < m; a++) {
      const double *Sr = S + rows[a] * m4;
      double *Sa = SAsT + a * m4;
      for (int i = 0; i < m4; i++) { Sa[i] = sig[a] * Sr[i]; c[i] += u[a] * Sa[i]; }
    }
    break;
  }
  for (int a = 0; a < m; a++) act[rows[a]] = 1;
  int it = 0, refined = 0, have_start = 0, st = OK;
  double *cstart = k->cstart, *tmp = k->tmp;
  for (;;) {
    int p = -1;
    double best = -INFINITY;
    for (int i = 0; i < m4; i++) {
      if (act[i]) continue;
      double t = fabs(c[i] - mid[i]) - half[i];
      if (t > best) { best = t; p = i; }
    }
    if (p < 0 || best <= k->tol) {
      if (it == 0 || refined >= 2) { st = OK; break; }
      /* Iterative refinement from the multipliers. */
      refined++;
      memcpy(tmp, cstart, sizeof(double) * m4);
      for (int a = 0; a < m; a++) {
        const double *Sr = S + rows[a] * m4;
        double w = sig[a] * u[a];
        for (int i = 0; i < m4; i++) tmp[i] += w * Sr[i];
      }
      for (int a = 0; a < m; a++)
        k->beta[a] = sig[a] * (lohi[rows[a] + (sig[a] < 0 ? m4 : 0)] - tmp[rows[a]]);
      for (int a = 0; a < m; a++) {
        double s = 0.0;
        for (int b = 0; b < m; b++) s += B[a * cap + b] * k->beta[b];
        u[a] += s;
        if (u[a] < 0) u[a] = 0.0;
      }
      memcpy(c, cstart, sizeof(double) * m4);
      for (int a = 0; a < m; a++) {
        const double *Sr = S + rows[a] * m4;
        double w = sig[a] * u[a];
        for (int i = 0; i < m4; i++) c[i] += w * Sr[i];
      }
      continue;
    }
    if (!have_start) {
      memcpy(cstart, c, sizeof(double) * m4);
      for (int a = 0; a < m; a++) {
        const double *Sr = S + rows[a] * m4;
        double w = sig[a] * u[a];
        for (int i = 0; i < m4; i++) cstart[i] -= w * Sr[i];
      }
      have_start = 1;
    }
    if (++it > k->max_iter) { st = FAILED; break; }
    double sp, bp;
    if (c[p] < mid[p]) { sp = 1.0; bp = lohi[p]; } else { sp = -1.0; bp = lohi[m4 + p]; }
    double up = 0.0;
    const double *Sp = S + p * m4;
    int added = 0;
    while (!added) {
      double t1 = INFINITY, gamma;
      int kk = -1;
      if (m) {
        for (int a = 0; a < m; a++) {
          double s = 0.0;
          for (int b = 0; b < m; b++) s += B[a * cap + b] * SAsT[b * m4 + p];
          rt[a] = s;
        }
        memcpy(Czt, Sp, sizeof(double) * m4);
        for (int a = 0; a < m; a++) {
          const double *Sa = SAsT + a * m4;
          double r = rt[a];
          for (int i = 0; i < m4; i++) Czt[i] -= r * Sa[i];
        }
        for (int a = 0; a < m; a++) {
          double ri = sp * rt[a];
          if (ri > 1e-12) {
            double q = u[a] / ri;
            if (q < t1) { t1 = q; kk = a; }
          }
        }
      } else {
        memcpy(Czt, Sp, sizeof(double) * m4);
      }
      gamma = Czt[p];
      double t2 = (m < nmax && gamma > 1e-10 * diagS[p]) ? sp * (bp - c[p]) / gamma : INFINITY;
      if (isinf(t2) && isinf(t1)) { st = INFEASIBLE; goto done; }
      if (t2 <= t1) {
        if (m + 1 >= cap) { st = FAILED; goto done; }
        double ts = t2 * sp;
        for (int i = 0; i < m4; i++) c[i] += ts * Czt[i];
        c[p] = bp;
        if (m) {
          double g = 1.0 / gamma;
          for (int a = 0; a < m; a++) u[a] -= ts * rt[a];
          for (int a = 0; a < m; a++)
            for (int b = 0; b < m; b++) B[a * cap + b] += rt[a] * rt[b] * g;
          for (int a = 0; a < m; a++) { double v = -sp * g * rt[a]; B[a * cap + m] = v; B[m * cap + a] = v; }
        }
        B[m * cap + m] = 1.0 / gamma;
        for (int i = 0; i < m4; i++) SAsT[m * m4 + i] = sp * Sp[i];
        rows[m] = p; sig[m] = sp; u[m] = up + t2; act[p] = 1;
        m++;
        added = 1;
        break;
      }
      /* Partial step, then drop the blocking constraint kk. */
      double ts = t1 * sp;
      if (!isinf(t2)) for (int i = 0; i < m4; i++) c[i] += ts * Czt[i];
      for (int a = 0; a < m; a++) { u[a] -= ts * rt[a]; if (u[a] < 0) u[a] = 0.0; }
      up += t1;
      int last = m - 1;
      if (kk != last) {
        for (int b = 0; b < m; b++) { double v = B[kk * cap + b]; B[kk * cap + b] = B[last * cap + b]; B[last * cap + b] = v; }
        for (int a = 0; a < m; a++) { double v = B[a * cap + kk]; B[a * cap + kk] = B[a * cap + last]; B[a * cap + last] = v; }
        for (int i = 0; i < m4; i++) { double v = SAsT[kk * m4 + i]; SAsT[kk * m4 + i] = SAsT[last * m4 + i]; SAsT[last * m4 + i] = v; }
        int ri = rows[kk]; rows[kk] = rows[last]; rows[last] = ri;
        double v = sig[kk]; sig[kk] = sig[last]; sig[last] = v;
        v = u[kk]; u[kk] = u[last]; u[last] = v;
      }
      if (last) {
        double d = B[last * cap + last];
        for (int a = 0; a < last; a++) {
          double ba = B[a * cap + last] / d;
          for (int b = 0; b < last; b++) B[a * cap + b] -= ba * B[last * cap + b];
        }
      }
      act[rows[last]] = 0;
      m = last;
      if (++it > k->max_iter) { st = FAILED; goto done; }
    }
  }
done:
  for (int a = 0; a < m; a++) act[rows[a]] = 0;
  *m_io = m;
  *iters = it;
  return st;
}

/* P: (N + 4) x n parameters, row-major (row q holds parameter q of every joint). */
int rtvla_solve(void *h, const double *P, const unsigned char *relax, const unsigned char *which, double *Y,
                int *status, int *iters) {
  Ctx *k = (Ctx *)h;
  const int n = k->n, N = k->N, m4 = k->m4, npar = k->npar, ncol = k->ncol, cap = k->cap;
  double *Z = k->Z;
  int worst = OK, total = 0;
  for (int j = 0; j < n; j++) {
    double *Yj = Y + j * N;
    status[j] = OK;
    iters[j] = 0;
    if (which && !which[j]) { memset(Yj, 0, sizeof(double) * N); continue; }
    for (int col = 0; col < ncol; col++) Z[col] = 0.0;
    for (int q = 0; q < npar; q++) {
      double pq = P[q * n + j];  /* P is (N + 4) x n: one column per joint */
      if (pq == 0.0) continue;
      const double *Wq = k->W + q * ncol;
      for (int col = 0; col < ncol; col++) Z[col] += pq * Wq[col];
    }
    const int rel = relax && relax[j];
    double E[8];
    for (int e = 0; e < 8; e++) E[e] = Z[N + m4 + e] + k->off[j * 8 + e];
    if (rel) { E[3] = -INFINITY; E[7] = INFINITY; }
    double l0 = E[0], h0 = E[4];
    for (int e = 1; e < 4; e++) { if (E[e] > l0) l0 = E[e]; if (E[4 + e] < h0) h0 = E[4 + e]; }
    const double *mid = k->mid + j * m4;
    const double *half = (rel ? k->half_rel : k->half) + j * m4;
    const double *lohi = (rel ? k->lohi_rel : k->lohi) + j * 2 * m4;
    double *c = k->c;
    memcpy(Yj, Z, sizeof(double) * N);
    memcpy(c, Z + N, sizeof(double) * m4);
    double y0 = Z[0];
    double viol = (l0 - y0 > y0 - h0) ? l0 - y0 : y0 - h0;
    for (int i = 0; i < m4; i++) { double t = fabs(c[i] - mid[i]) - half[i]; if (t > viol) viol = t; }
    int *wm = k->wm + j, *wrows = k->wrows + j * cap;
    double *wsig = k->wsig + j * cap;
    if (viol <= k->tol) {  /* the unconstrained optimum is feasible, hence optimal */
      *wm = 0;
      Yj[0] = y0 < l0 ? l0 : (y0 > h0 ? h0 : y0);
      continue;
    }
    if (l0 > h0 + k->tol) { status[j] = INFEASIBLE; *wm = 0; worst = INFEASIBLE; continue; }
    memcpy(k->midj, mid, sizeof(double) * m4);
    memcpy(k->halfj, half, sizeof(double) * m4);
    memcpy(k->lohij, lohi, sizeof(double) * 2 * m4);
    k->midj[0] = 0.5 * (l0 + h0);
    k->halfj[0] = 0.5 * (h0 - l0);
    k->lohij[0] = l0;
    k->lohij[m4] = h0;
    /* Warm start: last tick's active set, one step later. */
    int m = 0;
    for (int a = 0; a < *wm; a++) {
      int nr = k->shift[wrows[a]];
      if (nr < 0 || isinf(k->halfj[nr])) continue;
      int dup = 0;
      for (int b = 0; b < m; b++) if (k->rows[b] == nr) { dup = 1; break; }
      if (dup) continue;
      k->rows[m] = nr; k->sig[m] = wsig[a]; m++;
    }
    int it = 0;
    int st = gi(k, c, k->midj, k->halfj, k->lohij, &m, &it);
    status[j] = st;
    iters[j] = it;
    total += it;
    if (st == OK) {
      for (int a = 0; a < m; a++) {
        const double *Hr = k->HCT + k->rows[a] * N;
        double w = k->sig[a] * k->u[a];
        for (int i = 0; i < N; i++) Yj[i] += w * Hr[i];
        wrows[a] = k->rows[a];
        wsig[a] = k->sig[a];
      }
      *wm = m;
      Yj[0] = Yj[0] < l0 ? l0 : (Yj[0] > h0 ? h0 : Yj[0]);
    } else {
      *wm = 0;
      if (st > worst) worst = st;
    }
  }
  return worst + 16 * total;  /* the worst status, and the iterations of all joints */
}
