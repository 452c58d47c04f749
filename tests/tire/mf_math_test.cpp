// The scalar helpers of the Magic Formula: the double atan against the C
// library's, and the AutoDiff atan's derivative against 1 / (1 + x^2).
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <unsupported/Eigen/AutoDiff>

#include <cmath>
#include <limits>

#include "tire/magic_formula.hpp"

namespace griplab {
namespace {

TEST(MfMath, AtanMatchesLibmToTwoUlp) {
  const double tol = 2.0 * std::numeric_limits<double>::epsilon();  // relative
  double worst = 0.0;
  // Dense near the range-reduction thresholds (0.66, tan(3 pi/8)) and log-spaced over 1e-8..1e8.
  for (int i = -8000; i <= 8000; ++i) {
    const double x = std::pow(10.0, i / 1000.0);
    for (double s : {1.0, -1.0}) {
      const double v = s * x;
      const double ref = std::atan(v);
      const double err = std::abs(mf_detail::atan(v) - ref) / std::abs(ref);
      worst = std::max(worst, err);
    }
  }
  for (double v = 0.0; v < 4.0; v += 1e-4) {
    const double ref = std::atan(v);
    if (ref != 0.0) worst = std::max(worst, std::abs(mf_detail::atan(v) - ref) / ref);
  }
  EXPECT_LT(worst, tol);
  EXPECT_EQ(mf_detail::atan(0.0), 0.0);
  EXPECT_NEAR(mf_detail::atan(1e300), std::atan(1e300), 1e-16);
}

TEST(MfMath, AutoDiffAtanDerivative) {
  using AD = Eigen::AutoDiffScalar<Eigen::Matrix<double, 1, 1>>;
  for (double x : {-3.0, -0.5, 0.0, 0.2, 0.7, 2.5, 40.0}) {
    const AD r = mf_detail::atan(AD(x, 1, 0));
    EXPECT_DOUBLE_EQ(r.value(), std::atan(x));
    EXPECT_DOUBLE_EQ(r.derivatives()(0), 1.0 / (1.0 + x * x));
  }
}

}  // namespace
}  // namespace griplab
