// Shared by the C API's sources (capi.cc: the policy; capi_exec.cc: limits and scheduler).
#pragma once

#include <algorithm>
#include <cstring>
#include <string>

namespace smodp::capi {

// The message smodp_last_error(NULL) returns on this thread.
std::string& thread_error();

// A struct the caller passes in: the defaults, overwritten by the first struct_size bytes the
// caller's header knew of. False for a struct_size too small to hold struct_size itself.
template <typename T>
bool read_versioned(const T* in, T* out) {
  if (in->struct_size < sizeof(size_t)) return false;
  std::memcpy(static_cast<void*>(out), in, std::min(in->struct_size, sizeof(T)));
  out->struct_size = sizeof(T);
  return true;
}

// A struct the library fills: only the first struct_size bytes the caller has room for.
template <typename T>
bool write_versioned(const T& full, T* out) {
  const size_t n = out->struct_size;
  if (n < sizeof(size_t)) return false;
  std::memcpy(static_cast<void*>(out), &full, std::min(n, sizeof(T)));
  out->struct_size = n;
  return true;
}

}  // namespace smodp::capi
