#include "smodp/sdk/trajectory.h"

namespace smodp::sdk {
namespace {

// Velocity of dimension d at knot i.
double knot_velocity(const float* a, int h, int dim, int d, int i, double dt) {
  if (h < 2 || i == h - 1) return 0.0;
  const double next = a[(i + 1) * dim + d];
  if (i == 0) return (next - a[d]) / dt;
  return (next - a[(i - 1) * dim + d]) / (2.0 * dt);
}

}  // namespace

int fill_trajectory(const float* a, int h, int dim, double dt, int upsample, double* pos,
                    double* vel, double* times) {
  const int n = trajectory_point_count(h, upsample);
  if (n == 0) return 0;
  for (int d = 0; d < dim; ++d) {
    pos[d] = a[d];
    vel[d] = knot_velocity(a, h, dim, d, 0, dt);
  }
  times[0] = dt;
  int p = 1;
  for (int i = 1; i < h; ++i) {
    for (int u = 1; u <= upsample; ++u, ++p) {
      const double s = static_cast<double>(u) / upsample;  // 0..1 across interval (i-1, i)
      // Cubic Hermite basis and its derivative (per unit s; divide by dt for time).
      const double h00 = 2 * s * s * s - 3 * s * s + 1, h10 = s * s * s - 2 * s * s + s;
      const double h01 = -2 * s * s * s + 3 * s * s, h11 = s * s * s - s * s;
      const double g00 = 6 * s * s - 6 * s, g10 = 3 * s * s - 4 * s + 1;
      const double g01 = -6 * s * s + 6 * s, g11 = 3 * s * s - 2 * s;
      for (int d = 0; d < dim; ++d) {
        const double p0 = a[(i - 1) * dim + d], p1 = a[i * dim + d];
        const double m0 = knot_velocity(a, h, dim, d, i - 1, dt) * dt;
        const double m1 = knot_velocity(a, h, dim, d, i, dt) * dt;
        pos[p * dim + d] = u == upsample ? p1 : h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1;
        vel[p * dim + d] = (g00 * p0 + g10 * m0 + g01 * p1 + g11 * m1) / dt;
      }
      times[p] = (i + s) * dt;
    }
  }
  return n;
}

}  // namespace smodp::sdk
