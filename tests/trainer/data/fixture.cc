#include "fixture.h"

#include <hdf5.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <stdexcept>

namespace smodp::test {
namespace {

void write_dataset(hid_t loc, const char* name, hid_t mem_type, std::vector<hsize_t> dims,
                   const void* data) {
  hid_t space = H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr);
  hid_t lcpl = H5Pcreate(H5P_LINK_CREATE);
  H5Pset_create_intermediate_group(lcpl, 1);
  hid_t ds = H5Dcreate2(loc, name, mem_type, space, lcpl, H5P_DEFAULT, H5P_DEFAULT);
  if (ds < 0) throw std::runtime_error(std::string("fixture: cannot create ") + name);
  H5Dwrite(ds, mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data);
  H5Dclose(ds);
  H5Pclose(lcpl);
  H5Sclose(space);
}

// A variable-length UTF-8 string attribute, as h5py writes a Python str.
void write_string_attr(hid_t obj, const char* name, const std::string& value) {
  hid_t type = H5Tcopy(H5T_C_S1);
  H5Tset_size(type, H5T_VARIABLE);
  H5Tset_cset(type, H5T_CSET_UTF8);
  hid_t space = H5Screate(H5S_SCALAR);
  hid_t attr = H5Acreate2(obj, name, type, space, H5P_DEFAULT, H5P_DEFAULT);
  const char* s = value.c_str();
  H5Awrite(attr, type, &s);
  H5Aclose(attr);
  H5Sclose(space);
  H5Tclose(type);
}

// Camera `v` of demo `d`: T frames of S x S RGB with fixture_pixel's values.
void write_images(hid_t loc, const std::string& key, int d, int v, int T, int S) {
  std::vector<uint8_t> img(static_cast<size_t>(T) * S * S * 3);
  for (int t = 0; t < T; ++t)
    for (int y = 0; y < S; ++y)
      for (int x = 0; x < S; ++x)
        for (int c = 0; c < 3; ++c)
          img[((static_cast<size_t>(t) * S + y) * S + x) * 3 + c] = fixture_pixel(d, v, t, y, x, c);
  write_dataset(loc, key.c_str(), H5T_NATIVE_UINT8, {hsize_t(T), hsize_t(S), hsize_t(S), 3},
                img.data());
}

}  // namespace

void write_fixture(const std::string& path, const FixtureOptions& o) {
  hid_t file = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  if (file < 0) throw std::runtime_error("fixture: cannot create " + path);
  hid_t data = H5Gcreate2(file, "data", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  if (!o.has_instruction) {
  } else if (o.problem_info)
    write_string_attr(data, "problem_info",
                      "{\"problem_name\": \"fixture\", \"domain_name\": \"test\", "
                      "\"language_instruction\": \"" +
                          o.instruction + "\"}");
  else
    write_string_attr(data, "language_instruction", o.instruction);
  if (o.control_freq > 0) {
    char buf[256];
    std::snprintf(buf, sizeof(buf),
                  "{\"env_name\": \"fixture\", \"type\": 1, \"env_kwargs\": {\"control_freq\": %g, "
                  "\"camera_heights\": %d}}",
                  o.control_freq, o.image_size);
    write_string_attr(data, "env_args", buf);
  }
  std::vector<int> numbers = o.demo_numbers;
  if (numbers.empty())
    for (int i = 0; i < o.demos; ++i) numbers.push_back(i);
  const int T = o.steps, S = o.image_size;
  for (size_t di = 0; di < numbers.size(); ++di) {
    const int d = numbers[di];
    const std::string g = "demo_" + std::to_string(d);
    hid_t demo = H5Gcreate2(data, g.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    auto want = [&](const std::string& key) { return key != o.drop_key; };
    for (int v = 0; v < 2; ++v) {
      const std::string key = v == 0 ? "obs/agentview_rgb" : "obs/eye_in_hand_rgb";
      if (!want(key)) continue;
      write_images(demo, key, d, v, T, S);
    }
    // LIBERO stores low-dimensional data as float64.
    const int jt = (di == 0 && o.short_key_steps >= 0) ? o.short_key_steps : T;
    std::vector<double> joints(static_cast<size_t>(jt) * 7), grip(T * 2), ee(T * 6), act(T * 7);
    for (int t = 0; t < jt; ++t)
      for (int j = 0; j < 7; ++j) joints[t * 7 + j] = fixture_joint(d, t, j);
    for (int t = 0; t < T; ++t) {
      for (int j = 0; j < 2; ++j) grip[t * 2 + j] = fixture_gripper(d, t, j);
      for (int j = 0; j < 6; ++j) ee[t * 6 + j] = 0.5 * j - 0.01 * t;
      for (int j = 0; j < 7; ++j) act[t * 7 + j] = fixture_action(d, t, j);
    }
    if (di == 0 && o.nan_action_step >= 0) act[o.nan_action_step * 7 + 3] = NAN;
    if (want("obs/joint_states"))
      write_dataset(demo, "obs/joint_states", H5T_NATIVE_DOUBLE, {hsize_t(jt), 7}, joints.data());
    if (want("obs/gripper_states"))
      write_dataset(demo, "obs/gripper_states", H5T_NATIVE_DOUBLE, {hsize_t(T), 2}, grip.data());
    write_dataset(demo, "obs/ee_states", H5T_NATIVE_DOUBLE, {hsize_t(T), 6}, ee.data());
    if (want("actions"))
      write_dataset(demo, "actions", H5T_NATIVE_DOUBLE, {hsize_t(T), 7}, act.data());
    std::vector<uint8_t> dones(T, 0);
    dones[T - 1] = 1;
    write_dataset(demo, "dones", H5T_NATIVE_UINT8, {hsize_t(T)}, dones.data());
    H5Gclose(demo);
  }
  H5Gclose(data);
  H5Fclose(file);
}

void write_aloha_fixture(const std::string& path, int episode, const FixtureOptions& o) {
  hid_t file = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  if (file < 0) throw std::runtime_error("fixture: cannot create " + path);
  if (o.has_instruction) write_string_attr(file, "language_instruction", o.instruction);
  const int T = o.steps, S = o.image_size, d = episode;
  auto want = [&](const std::string& key) { return key != o.drop_key; };
  const char* cams[] = {"cam_high", "cam_low", "cam_left_wrist", "cam_right_wrist"};
  for (int v = 0; v < 4; ++v) {
    const std::string key = std::string("observations/images/") + cams[v];
    if (!want(key)) continue;
    write_images(file, key, d, v, T, S);
  }
  std::vector<float> qpos(static_cast<size_t>(T) * 14), qvel(qpos.size()), act(qpos.size());
  for (int t = 0; t < T; ++t)
    for (int j = 0; j < 14; ++j) {
      qpos[t * 14 + j] = fixture_joint(d, t, j);
      qvel[t * 14 + j] = 0.02f;
      act[t * 14 + j] = fixture_action(d, t, j);
    }
  if (o.nan_action_step >= 0) act[o.nan_action_step * 14 + 3] = NAN;
  if (want("observations/qpos"))
    write_dataset(file, "observations/qpos", H5T_NATIVE_FLOAT, {hsize_t(T), 14}, qpos.data());
  if (want("observations/qvel"))
    write_dataset(file, "observations/qvel", H5T_NATIVE_FLOAT, {hsize_t(T), 14}, qvel.data());
  if (want("action")) write_dataset(file, "action", H5T_NATIVE_FLOAT, {hsize_t(T), 14}, act.data());
  H5Fclose(file);
}

std::string fixture_annotations(const std::string& file_stem, const FixtureOptions& o) {
  std::vector<int> numbers = o.demo_numbers;
  if (numbers.empty())
    for (int i = 0; i < o.demos; ++i) numbers.push_back(i);
  const double f = o.control_freq > 0 ? o.control_freq : 20.0;
  const double half = (o.steps / 2) / f, end = o.steps / f;
  std::string s = "{";
  for (size_t i = 0; i < numbers.size(); ++i) {
    char buf[512];
    std::snprintf(buf, sizeof(buf),
                  "%s\"%s/demo_%d\": {\"task_skill_count\": 2, \"skill_details\": ["
                  "{\"skill_number\": 1, \"temporal_boundary\": [0, %g], \"description\": "
                  "\"pick up red cup\"}, {\"skill_number\": 2, \"temporal_boundary\": [%g, %g], "
                  "\"description\": \"place red cup on plate\"}]}",
                  i ? ", " : "", file_stem.c_str(), numbers[i], half, half, end);
    s += buf;
  }
  return s + "}";
}

std::string temp_dir(const std::string& name) {
  // Per process under the system's temporary folder: ctest runs test processes side by side,
  // and a run from the source tree must not leave files there.
  const auto p = std::filesystem::temp_directory_path() /
                 ("smodp_trainer_data_" + std::to_string(::getpid())) / name;
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p.string();
}

}  // namespace smodp::test
