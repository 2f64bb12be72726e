// Offscreen rendering of a MuJoCo camera through OSMesa, shared by both robots.
#pragma once

#include <GL/osmesa.h>
#include <mujoco/mujoco.h>

#include <cstring>
#include <stdexcept>
#include <vector>

namespace smodp::sim {

// Offscreen rendering through OSMesa: each environment owns a context and makes it current
// before drawing, so several environments can live in one thread or in several threads.
struct Renderer {
  OSMesaContext gl = nullptr;
  std::vector<unsigned char> buffer;
  mjvScene scene;
  mjvCamera camera;
  mjvOption option;
  mjrContext context;
  int size = 0;
  bool ready = false;

  void init(const mjModel* m, int s) {
    size = s;
    gl = OSMesaCreateContextExt(OSMESA_RGBA, 24, 8, 0, nullptr);
    if (!gl) throw std::runtime_error("sim: cannot create an OSMesa context");
    buffer.resize(static_cast<size_t>(s) * s * 4);
    make_current();
    mjv_defaultScene(&scene);
    mjv_defaultCamera(&camera);
    mjv_defaultOption(&option);
    mjr_defaultContext(&context);
    mjv_makeScene(m, &scene, 500);
    mjr_makeContext(m, &context, mjFONTSCALE_100);
    mjr_setBuffer(mjFB_OFFSCREEN, &context);
    ready = true;
  }
  void make_current() {
    if (!OSMesaMakeCurrent(gl, buffer.data(), GL_UNSIGNED_BYTE, size, size))
      throw std::runtime_error("sim: cannot make the OSMesa context current");
  }
  void render(const mjModel* m, mjData* d, int cam, std::vector<uint8_t>* out) {
    make_current();
    mjr_setBuffer(mjFB_OFFSCREEN, &context);
    camera.type = mjCAMERA_FIXED;
    camera.fixedcamid = cam;
    const mjrRect vp = {0, 0, size, size};
    mjv_updateScene(m, d, &option, nullptr, &camera, mjCAT_ALL, &scene);
    mjr_render(vp, &scene, &context);
    std::vector<uint8_t> rgb(static_cast<size_t>(size) * size * 3);
    mjr_readPixels(rgb.data(), nullptr, vp, &context);
    out->resize(rgb.size());
    const size_t row = static_cast<size_t>(size) * 3;
    for (int y = 0; y < size; ++y)  // OpenGL's origin is the bottom row
      std::memcpy(out->data() + y * row, rgb.data() + (size - 1 - y) * row, row);
  }
  ~Renderer() {
    if (ready) {
      make_current();
      mjr_freeContext(&context);
      mjv_freeScene(&scene);
    }
    if (gl) OSMesaDestroyContext(gl);
  }
};

}  // namespace smodp::sim
