#include "fixture.h"

#include <hdf5.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <thread>

namespace smodp::annotate_test {
namespace {

void string_attr(hid_t obj, const char* name, const std::string& value) {
  hid_t type = H5Tcopy(H5T_C_S1);
  H5Tset_size(type, H5T_VARIABLE);
  H5Tset_cset(type, H5T_CSET_UTF8);
  hid_t space = H5Screate(H5S_SCALAR);
  hid_t attr = H5Acreate2(obj, name, type, space, H5P_DEFAULT, H5P_DEFAULT);
  const char* p = value.c_str();
  H5Awrite(attr, type, &p);
  H5Aclose(attr);
  H5Sclose(space);
  H5Tclose(type);
}

}  // namespace

void write_fixture(const FixtureFile& f) {
  hid_t file = H5Fcreate(f.path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  if (file < 0) throw std::runtime_error("cannot create " + f.path);
  hid_t data = H5Gcreate2(file, "data", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  string_attr(
      data, "problem_info",
      "{\"problem_name\": \"fixture\", \"language_instruction\": \"" + f.instruction + "\"}");
  if (f.control_freq > 0) {
    std::ostringstream env;
    env << "{\"env_name\": \"fixture\", \"env_kwargs\": {\"control_freq\": " << f.control_freq
        << "}}";
    string_attr(data, "env_args", env.str());
  }
  if (!f.bddl.empty()) string_attr(data, "bddl_file_content", f.bddl);
  const int s = f.image_size;
  for (size_t d = 0; d < f.lengths.size(); ++d) {
    const int t_len = f.lengths[d];
    const std::string name = "demo_" + std::to_string(d);
    hid_t demo = H5Gcreate2(data, name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    hid_t obs = H5Gcreate2(demo, "obs", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    std::vector<uint8_t> img(static_cast<size_t>(t_len) * s * s * 3);
    for (int t = 0; t < t_len; ++t)
      for (int i = 0; i < s * s * 3; ++i)
        img[static_cast<size_t>(t) * s * s * 3 + i] = static_cast<uint8_t>(t * 7 + i + d * 31);
    const hsize_t dims[4] = {static_cast<hsize_t>(t_len), static_cast<hsize_t>(s),
                             static_cast<hsize_t>(s), 3};
    hid_t space = H5Screate_simple(4, dims, nullptr);
    hid_t ds = H5Dcreate2(obs, "agentview_rgb", H5T_NATIVE_UINT8, space, H5P_DEFAULT, H5P_DEFAULT,
                          H5P_DEFAULT);
    H5Dwrite(ds, H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, img.data());
    H5Dclose(ds);
    H5Sclose(space);
    std::vector<float> actions(static_cast<size_t>(t_len) * 7, 0.1f);
    const hsize_t adims[2] = {static_cast<hsize_t>(t_len), 7};
    space = H5Screate_simple(2, adims, nullptr);
    ds =
        H5Dcreate2(demo, "actions", H5T_NATIVE_FLOAT, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    H5Dwrite(ds, H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, actions.data());
    H5Dclose(ds);
    H5Sclose(space);
    H5Gclose(obs);
    H5Gclose(demo);
  }
  H5Gclose(data);
  H5Fclose(file);
}

void write_aloha_fixture(const FixtureFile& f) {
  hid_t file = H5Fcreate(f.path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  if (file < 0) throw std::runtime_error("cannot create " + f.path);
  string_attr(file, "language_instruction", f.instruction);
  hid_t lcpl = H5Pcreate(H5P_LINK_CREATE);
  H5Pset_create_intermediate_group(lcpl, 1);
  auto write = [&](const char* name, hid_t type, std::vector<hsize_t> dims, const void* v) {
    hid_t space = H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr);
    hid_t ds = H5Dcreate2(file, name, type, space, lcpl, H5P_DEFAULT, H5P_DEFAULT);
    H5Dwrite(ds, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, v);
    H5Dclose(ds);
    H5Sclose(space);
  };
  const int t_len = f.lengths.at(0), s = f.image_size;
  const hsize_t T = static_cast<hsize_t>(t_len), S = static_cast<hsize_t>(s);
  for (int cam = 0; cam < 2; ++cam) {
    std::vector<uint8_t> img(static_cast<size_t>(t_len) * s * s * 3);
    for (int t = 0; t < t_len; ++t)
      for (int i = 0; i < s * s * 3; ++i)
        img[static_cast<size_t>(t) * s * s * 3 + i] = static_cast<uint8_t>(t * 7 + i + cam * 100);
    write(cam ? "observations/images/cam_low" : "observations/images/cam_high", H5T_NATIVE_UINT8,
          {T, S, S, 3}, img.data());
  }
  std::vector<float> v(static_cast<size_t>(t_len) * 14, 0.1f);
  write("observations/qpos", H5T_NATIVE_FLOAT, {T, 14}, v.data());
  write("action", H5T_NATIVE_FLOAT, {T, 14}, v.data());
  H5Pclose(lcpl);
  H5Fclose(file);
}

FakeVlm::FakeVlm(const std::string& scenario_json, const std::string& dir,
                 const std::string& script_name) {
  const std::string scenario = dir + "/scenario.json";
  const std::string port_file = dir + "/port";
  log_ = dir + "/requests.jsonl";
  std::ofstream(scenario) << scenario_json;
  std::remove(port_file.c_str());
  std::remove(log_.c_str());
  const std::string script = std::string(SMODP_SOURCE_DIR) + "/tests/apps/annotate/" + script_name;
  pid_ = fork();
  if (pid_ == 0) {
    execl("/usr/bin/python3", "python3", script.c_str(), "--scenario", scenario.c_str(),
          "--port-file", port_file.c_str(), "--log", log_.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  // Python's start takes seconds on a loaded machine (sanitizer builds beside other jobs), so
  // the wait is long; a server that exits is still reported at once.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (port_ == 0 && std::chrono::steady_clock::now() < deadline) {
    std::ifstream in(port_file);
    if (!(in >> port_)) {
      port_ = 0;
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        throw std::runtime_error(script_name + " exited");
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(25));
    }
  }
  if (port_ == 0) throw std::runtime_error(script_name + " did not start");
}

FakeVlm::~FakeVlm() {
  if (pid_ > 0) {
    kill(pid_, SIGTERM);
    waitpid(pid_, nullptr, 0);
  }
}

std::vector<std::string> FakeVlm::log_lines() const {
  std::vector<std::string> out;
  std::ifstream in(log_);
  for (std::string line; std::getline(in, line);)
    if (!line.empty()) out.push_back(line);
  return out;
}

}  // namespace smodp::annotate_test
