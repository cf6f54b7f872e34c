// Process-wide allocator settings for a per-frame pipeline.
#pragma once

namespace lapose {

// Keeps memory that the process frees for its own reuse instead of handing
// it back to the kernel, so that the next frame's buffers of the same size
// come from the heap without fresh page faults (glibc only; elsewhere a
// no-op). Why: by default glibc serves a 1080p frame's buffers (6 MB each)
// with mmap and returns them with munmap, or trims the heap top, every
// frame; on the 2-core VM we measure on, those page faults made the contour
// stage 34-40 ms instead of 8-10 ms in some runs (docs/tracker.md). Costs a
// few MB of resident memory. Call once, first thing in main(); the
// environment variable LAPOSE_KEEP_FREED_MEMORY=0 turns it off.
void KeepFreedMemory();

}  // namespace lapose
