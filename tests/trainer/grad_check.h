// Central-difference gradient checks in double for the trainer's tests.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <random>
#include <string>
#include <vector>

namespace smodp::trainer::testing {

inline std::vector<double> randn(std::mt19937_64& rng, size_t n, double scale = 1.0) {
  std::normal_distribution<double> d(0.0, scale);
  std::vector<double> v(n);
  for (auto& x : v) x = d(rng);
  return v;
}

// Checks `analytic` against (f(x + h e_j) - f(x - h e_j)) / 2h for the coordinates `which`
// (all if empty): every coordinate within 1e-6 relative (plus 1e-8 absolute for
// near-zero entries) and the whole vector within 1e-6 normwise relative error.
inline void expect_gradient(const std::string& what, const std::function<double()>& f,
                            std::vector<double>& x, const std::vector<double>& analytic,
                            std::vector<size_t> which = {}, double h = 1e-5, double tol = 1e-6) {
  ASSERT_EQ(x.size(), analytic.size()) << what;
  if (which.empty()) {
    for (size_t j = 0; j < x.size(); ++j) which.push_back(j);
  }
  double diff2 = 0, ref2 = 0;
  int bad = 0;
  for (size_t j : which) {
    const double keep = x[j];
    x[j] = keep + h;
    const double fp = f();
    x[j] = keep - h;
    const double fm = f();
    x[j] = keep;
    const double num = (fp - fm) / (2 * h), a = analytic[j];
    diff2 += (num - a) * (num - a);
    ref2 += std::max(num * num, a * a);
    if (std::abs(num - a) > tol * std::max(std::abs(num), std::abs(a)) + 1e-8 && bad++ < 5) {
      ADD_FAILURE() << what << "[" << j << "]: analytic " << a << " numeric " << num;
    }
  }
  EXPECT_LE(std::sqrt(diff2), tol * std::sqrt(ref2) + 1e-12) << what;
  EXPECT_GT(ref2, 0.0) << what << ": an all-zero gradient checks nothing";
}

}  // namespace smodp::trainer::testing
