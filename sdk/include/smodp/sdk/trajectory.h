// A chunk as trajectory points for a position controller such as ros2_control's
// joint_trajectory_controller: positions, velocities (so the controller interpolates cubically
// rather than linearly between points) and times, optionally upsampled to the controller's
// rate by cubic Hermite interpolation. No DDS; writes into caller storage.
#pragma once

#include <cstddef>

namespace smodp::sdk {

// Points a chunk of `horizon` actions gives with `upsample` points per action interval.
inline int trajectory_point_count(int horizon, int upsample) {
  return horizon <= 0 || upsample < 1 ? 0 : 1 + (horizon - 1) * upsample;
}

// Knot i (action i) is at time (i + 1) * dt from the trajectory's stamp, the moment the action
// that starts at the observation is due to be reached. Knot velocities are central differences
// (one-sided at the first knot); the last knot's velocity is zero, so a controller that gets
// no further trajectory comes to rest at the chunk's end instead of moving on past it.
// `positions` and `velocities` get trajectory_point_count() x action_dim values, `times` one
// value per point. Returns the number of points written.
int fill_trajectory(const float* actions, int horizon, int action_dim, double dt, int upsample,
                    double* positions, double* velocities, double* times);

}  // namespace smodp::sdk
