<?xml version="1.0"?>
<!-- Lets a colcon workspace build the SDK as a plain CMake package (colcon build
     packages-select smodp); no ROS 2 build tooling is needed. -->
<package format="3">
  <name>smodp</name>
  <version>0.2.0</version>
  <description>SMoDP Edge SDK: mixture-of-experts diffusion policies on a robot's onboard CPU
    (runtime, C/C++ API, DDS policy node, trainer and converter).</description>
  <maintainer email="smodp@localhost">SMoDP Edge SDK maintainers</maintainer>
  <license>Proprietary</license>

  <buildtool_depend>cmake</buildtool_depend>
  <build_depend>flatbuffers-compiler</build_depend>
  <build_depend>libflatbuffers-dev</build_depend>
  <build_depend>nlohmann-json3-dev</build_depend>
  <build_depend>libcli11-dev</build_depend>
  <build_depend>eigen</build_depend>
  <build_depend>libhdf5-dev</build_depend>
  <build_depend>libopencv-dev</build_depend>
  <build_depend>cyclonedds</build_depend>
  <build_depend>libcurl4-openssl-dev</build_depend>
  <build_depend>mujoco</build_depend>
  <test_depend>gtest</test_depend>
  <test_depend>benchmark</test_depend>

  <export>
    <build_type>cmake</build_type>
  </export>
</package>
