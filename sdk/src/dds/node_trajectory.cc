// The node's JointTrajectory points: one per action (or `trajectory_upsample` per action
// interval), with velocities, in storage sized once at start.
#include "node_impl.h"
#include "smodp/sdk/trajectory.h"

namespace smodp::dds {

void PolicyNode::Impl::init_trajectory_points() {
  Messages& m = *msgs;
  const int A = mc.action_dim;
  const int n = sdk::trajectory_point_count(mc.horizon, cfg.trajectory_upsample);
  m.positions.assign(static_cast<size_t>(n) * A, 0.0);
  m.velocities.assign(m.positions.size(), 0.0);
  m.times.assign(n, 0.0);
  m.points.resize(n);
  for (int i = 0; i < n; ++i) {
    auto& p = m.points[i];
    p = {};
    borrow(&p.positions, m.positions.data() + static_cast<size_t>(i) * A, A);
    if (cfg.trajectory_velocities)
      borrow(&p.velocities, m.velocities.data() + static_cast<size_t>(i) * A, A);
  }
}

void PolicyNode::Impl::fill_trajectory_points(const runtime::ActResult& r) {
  Messages& m = *msgs;
  const int n =
      sdk::fill_trajectory(r.actions, r.horizon, r.action_dim, cfg.dt, cfg.trajectory_upsample,
                           m.positions.data(), m.velocities.data(), m.times.data());
  for (int i = 0; i < n; ++i) m.points[i].time_from_start = to_duration(m.times[i]);
}

}  // namespace smodp::dds
