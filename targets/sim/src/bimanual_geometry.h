// Dimensions of the bimanual scene, shared by the scene, the environment and the expert.
#pragma once

namespace smodp::sim::bimanual_geometry {

inline constexpr double kTableHalfX = 0.50, kTableHalfY = 0.34;
inline constexpr double kBaseX = 0.40;      // arm bases at x = -/+kBaseX on the table
inline constexpr double kShoulderZ = 0.10;  // shoulder axis above the table
inline constexpr double kUpperArm = 0.24;   // shoulder to elbow
inline constexpr double kForearm = 0.24;    // elbow to wrist (the roll joint halfway)
inline constexpr double kWrist = 0.03;      // wrist pitch axis to wrist roll / gripper base
inline constexpr double kPalmDepth = 0.04;  // gripper base to the fingers' root
inline constexpr double kFingerHalfLength = 0.03;
inline constexpr double kFingerHalfThickness = 0.004;  // along the closing direction
inline constexpr double kFingerHalfWidth = 0.01;
// The grasp site sits 1.5 cm short of the finger tips, kPalmDepth + 4.5 cm from the base: an
// object held at the site leaves room below the palm for the other gripper's finger.
inline constexpr double kSiteX = kPalmDepth + 2 * kFingerHalfLength - 0.015;
inline constexpr double kTipBeyondSite = 0.015;

inline constexpr double kCubeHalf = 0.02;
inline constexpr double kPegHalf = 0.012, kPegHalfLength = 0.06;
inline constexpr double kSocketInner = 0.019, kSocketWall = 0.005, kSocketHalfLength = 0.035;
inline constexpr double kSocketOuter = kSocketInner + kSocketWall;
inline constexpr double kPadHalf = 0.05, kPadThickness = 0.004;

}  // namespace smodp::sim::bimanual_geometry
