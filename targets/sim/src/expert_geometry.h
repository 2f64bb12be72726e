// Heights and tolerances of the scripted expert's path, shared with the state labeller that
// names the skill a state calls for (skill_from_state.cc).
#pragma once

namespace smodp::sim::geometry {

inline constexpr double kCarryHeight = 0.16;   // hand height while carrying
inline constexpr double kAboveObject = 0.10;   // hand above the object's top when approaching
inline constexpr double kGraspOffset = 0.048;  // hand above the object's centre when grasping
inline constexpr double kTolerance = 0.006;

}  // namespace smodp::sim::geometry
