#include "lapose/util/memory.h"

#include <cstdlib>
#include <cstring>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace lapose {

void KeepFreedMemory() {
  const char* env = std::getenv("LAPOSE_KEEP_FREED_MEMORY");
  if (env && !std::strcmp(env, "0")) return;
#if defined(__GLIBC__)
  // Fixed values also switch off glibc's sliding mmap threshold, which is
  // what made the default's timing bimodal (it depends on which buffer is
  // freed first).
  mallopt(M_MMAP_THRESHOLD, 32 << 20);   // blocks up to 32 MiB (glibc's maximum) from the heap
  mallopt(M_TRIM_THRESHOLD, 256 << 20);  // give back the heap top only past 256 MiB free
  mallopt(M_TOP_PAD, 64 << 20);          // grow the heap 64 MiB at a time
#endif
}

}  // namespace lapose
