// How a training process hands memory back to the kernel, and why tinyvla's trainer asks it not to.
//
// A training step allocates and frees large tensors of the same sizes every step. glibc serves
// every block above its mmap threshold (dynamic, 32 MB at most) with a fresh mmap and unmaps it on
// free, so each step faults in and zeroes those pages again. Measured with `spacevla train` on the shipped network (2-core VM,
// 2026-12-25, 45 s from the shipped weights on data/clean200): 12.5 M minor page faults and 35 s of
// 82 s CPU in the kernel, 186 samples/s; with keep_freed_memory_for_reuse() 0.6 M faults, 3 s,
// 254 samples/s, alternated with the defaults on the idle VM (assets/policies/README.md). The bare
// forward / backward of bench_tinyvla does not show it (no page faults there either way); the
// trainer's step does (strace: about four blocks of 32 MiB + 4 KiB per step, just above the
// threshold's ceiling; which tensors they are is not narrowed down). The cost: the heap keeps its high-water mark until the process
// ends, which for training is its working set anyway.
#pragma once

namespace spacevla::tinyvla {

// For the rest of the process: large blocks come from the heap (no per-block mmap), and freed
// memory is not trimmed back to the kernel, so the next step reuses it without page faults.
// Returns false if the C library refused a setting (the process then runs as before, slower).
bool keep_freed_memory_for_reuse();

}  // namespace spacevla::tinyvla
