// Loading a generated MJCF string through MuJoCo's virtual file system, shared by both robots.
#pragma once

#include <mujoco/mujoco.h>

#include <cstdio>
#include <cstring>
#include <stdexcept>
#include <string>

namespace smodp::sim {

// MuJoCo's default handler appends warnings to MUJOCO_LOG.TXT in the working directory. Here
// they go to stderr; the one that matters to an episode (a diverged simulation) is also
// reported by the environments' unstable() and counted by the evaluation.
inline void warning_to_stderr(const char* msg) {
  std::fprintf(stderr, "\nmujoco: %s\n", msg);
}

inline mjModel* load_xml_string(const std::string& xml) {
  mju_user_warning = warning_to_stderr;
  mjVFS vfs;
  mj_defaultVFS(&vfs);
  mj_makeEmptyFileVFS(&vfs, "scene.xml", static_cast<int>(xml.size()));
  const int fi = mj_findFileVFS(&vfs, "scene.xml");
  std::memcpy(vfs.filedata[fi], xml.data(), xml.size());
  char err[1000] = {0};
  mjModel* m = mj_loadXML("scene.xml", &vfs, err, sizeof(err));
  mj_deleteVFS(&vfs);
  if (!m) throw std::runtime_error(std::string("sim: scene does not load: ") + err);
  return m;
}

}  // namespace smodp::sim
