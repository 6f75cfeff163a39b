#pragma once
// Eigen-decomposition of small symmetric matrices by cyclic Jacobi rotations.
//
// Jacobi with a relative off-diagonal test keeps high *relative* accuracy in every eigenvalue of
// a graded matrix H = D A D (D diagonal, A well conditioned), which is what accumulated BRDF
// Hessians are: eigenvalues spanning 1e-9 ... 1e7 come out with relative errors near machine
// precision, where a tridiagonal QR solver loses the small ones to the large.

#include <algorithm>
#include <cmath>
#include <limits>

namespace gonio::planner {

// a: n x n symmetric, row-major (read only). Writes eigenvalues ascending to lambda[n] and the
// matching unit eigenvectors as the columns of v (row-major, n x n): a = v diag(lambda) v^T.
// work: at least n * n scalars. Returns the number of sweeps used.
template <typename T>
int symmetric_eigen(const T* a, int n, T* lambda, T* v, T* work) {
  T* m = work;
  std::copy(a, a + n * n, m);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) v[i * n + j] = (i == j) ? T(1) : T(0);

  constexpr T eps = std::numeric_limits<T>::epsilon();
  int sweep = 0;
  for (; sweep < 60; ++sweep) {
    bool rotated = false;
    for (int p = 0; p < n - 1; ++p) {
      for (int q = p + 1; q < n; ++q) {
        const T apq = m[p * n + q];
        const T app = m[p * n + p];
        const T aqq = m[q * n + q];
        // Relative test: negligible against the geometric mean of its diagonal pair.
        if (std::abs(apq) <= eps * std::sqrt(std::abs(app * aqq)) || apq == T(0)) {
          m[p * n + q] = m[q * n + p] = T(0);
          continue;
        }
        rotated = true;
        const T theta = (aqq - app) / (T(2) * apq);
        const T t = (theta >= T(0) ? T(1) : T(-1)) / (std::abs(theta) + std::sqrt(theta * theta + T(1)));
        const T c = T(1) / std::sqrt(t * t + T(1));
        const T s = t * c;
        for (int k = 0; k < n; ++k) {
          const T mkp = m[k * n + p];
          const T mkq = m[k * n + q];
          m[k * n + p] = c * mkp - s * mkq;
          m[k * n + q] = s * mkp + c * mkq;
        }
        for (int k = 0; k < n; ++k) {
          const T mpk = m[p * n + k];
          const T mqk = m[q * n + k];
          m[p * n + k] = c * mpk - s * mqk;
          m[q * n + k] = s * mpk + c * mqk;
        }
        // The rotation zeroes the pair exactly; set it so rounding cannot leave a residue.
        m[p * n + p] = app - t * apq;
        m[q * n + q] = aqq + t * apq;
        m[p * n + q] = m[q * n + p] = T(0);
        for (int k = 0; k < n; ++k) {
          const T vkp = v[k * n + p];
          const T vkq = v[k * n + q];
          v[k * n + p] = c * vkp - s * vkq;
          v[k * n + q] = s * vkp + c * vkq;
        }
      }
    }
    if (!rotated) break;
  }

  // Selection sort of eigenpairs, ascending (n is tiny).
  for (int i = 0; i < n; ++i) lambda[i] = m[i * n + i];
  for (int i = 0; i < n - 1; ++i) {
    int best = i;
    for (int j = i + 1; j < n; ++j)
      if (lambda[j] < lambda[best]) best = j;
    if (best != i) {
      std::swap(lambda[i], lambda[best]);
      for (int k = 0; k < n; ++k) std::swap(v[k * n + i], v[k * n + best]);
    }
  }
  return sweep;
}

}  // namespace gonio::planner
