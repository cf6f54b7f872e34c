#include "lapose/util/memory.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <vector>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace lapose {
namespace {

#if defined(__GLIBC__) && (__GLIBC__ > 2 || (__GLIBC__ == 2 && __GLIBC_MINOR__ >= 33))
// After KeepFreedMemory a frame-size buffer comes from the heap, not from a
// fresh mmap, and freeing it leaves the memory with the process for the
// next frame.
TEST(KeepFreedMemory, ServesFrameSizeBuffersFromTheHeapAndKeepsThem) {
  KeepFreedMemory();
  const size_t frame_bytes = 1920 * 1080 * 3;
  const size_t mapped_before = mallinfo2().hblkhd;
  std::vector<unsigned char>* frame = new std::vector<unsigned char>(frame_bytes, 1);
  EXPECT_EQ(mallinfo2().hblkhd, mapped_before);  // not an mmap of its own
  const size_t heap_with_frame = mallinfo2().arena;
  EXPECT_GE(heap_with_frame, frame_bytes);
  delete frame;
  EXPECT_EQ(mallinfo2().arena, heap_with_frame);  // kept, not trimmed back to the kernel
  EXPECT_GE(mallinfo2().fordblks, frame_bytes);   // and free for the next one
}
#endif

}  // namespace
}  // namespace lapose
