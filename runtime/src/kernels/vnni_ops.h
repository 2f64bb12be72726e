// The vpdpbusd forms the AVX-512 VNNI kernels share (linear_avx512.cc, linear_i4_avx512.cc).
// Include only from files compiled for x86-64; the functions carry their own target attribute.
#pragma once

#if defined(__x86_64__)

#include <immintrin.h>

#include <cstdint>

#define SMODP_VNNI __attribute__((target("avx2,avx512f,avx512bw,avx512vnni")))

namespace smodp::runtime::kernels::vnni {

// 4 activation bytes read as one int32 (the broadcast operand); may alias the int8 rows.
typedef int32_t __attribute__((may_alias, aligned(1))) word_alias;

// acc += dot4(u, s) per lane. GCC 12 copies the accumulator around the vpdpbusd intrinsic
// (one extra register move per product instruction); the asm form keeps it in place.
SMODP_VNNI inline void dpbusd(__m512i& acc, __m512i u, __m512i s) {
#if defined(__GNUC__) && !defined(__clang__)
  __asm__("vpdpbusd %2, %1, %0" : "+v"(acc) : "v"(u), "v"(s));
#else
  acc = _mm512_dpbusd_epi32(acc, u, s);
#endif
}

// acc += dot4(u, the 4 signed bytes at s in every lane): the broadcast is the instruction's
// memory operand ({1to16}), so it costs no shuffle and no register.
SMODP_VNNI inline void dpbusd_bcast(__m512i& acc, __m512i u, const int8_t* s) {
  const word_alias* p = reinterpret_cast<const word_alias*>(s);
#if defined(__GNUC__) && !defined(__clang__)
  __asm__("vpdpbusd %2%{1to16%}, %1, %0" : "+v"(acc) : "v"(u), "m"(*p));
#else
  acc = _mm512_dpbusd_epi32(acc, u, _mm512_set1_epi32(*p));
#endif
}

}  // namespace smodp::runtime::kernels::vnni

#endif  // __x86_64__
