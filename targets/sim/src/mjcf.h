// Small helpers for writing MJCF text, shared by the single-arm and the bimanual scenes.
#pragma once

#include <cstdio>
#include <string>

namespace smodp::sim::mjcf {

// printf-style formatting of up to four numbers into a short attribute value.
inline std::string f(const char* fmt, double a = 0, double b = 0, double c = 0, double d = 0) {
  char buf[160];
  std::snprintf(buf, sizeof(buf), fmt, a, b, c, d);
  return buf;
}

inline std::string rgba(const float* c) {
  return f("%.3f %.3f %.3f %.3f", c[0], c[1], c[2], c[3]);
}

// The <visual> block: an offscreen buffer of the image size, no shadows, a soft headlight.
inline std::string visual(int image_size) {
  const std::string s = std::to_string(image_size > 0 ? image_size : 64);
  return "  <visual>\n    <global offwidth=\"" + s + "\" offheight=\"" + s +
         "\"/>\n    <quality shadowsize=\"0\"/>\n"
         "    <headlight ambient=\"0.45 0.45 0.45\" diffuse=\"0.5 0.5 0.5\" specular=\"0 0 0\"/>\n"
         "  </visual>\n";
}

}  // namespace smodp::sim::mjcf
