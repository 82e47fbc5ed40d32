// How a training process hands memory back to the kernel, and why tinyvla's trainer asks it not to.
//
// A training step allocates and frees large blocks of the same sizes every step. glibc serves every
// block above its mmap threshold (dynamic, 32 MiB at most) with a fresh mmap and unmaps it on free,
// so each step faults in and zeroes those pages again. The trainer's step makes about four such
// blocks of 32 MiB + 4 KiB, just above the ceiling (strace), freed inside a convolution's backward
// (gdb: at::native::convolution_backward's workspace). Measured with `spacevla train` on the shipped
// network (2-core VM, 2026-12-25, 45 s from the shipped weights on data/clean200, alternated with
// the defaults on the idle VM; assets/policies/README.md): 12.5 M minor page faults, 35 s of 82 s
// CPU in the kernel, 186 samples/s with glibc's defaults; 0.6 M faults, 3 s, 254 samples/s with
// keep_freed_memory_for_reuse(). bench/bench_trainer measures it on the Trainer's step (synthetic
// data): 192 against 309 samples/s, 47,911 page faults a step against 0. bench_tinyvla's bare
// forward / backward makes no such block and shows no difference (why is open). The cost: the
// heap keeps its high-water mark until the process ends, which for training is its working set
// anyway.
#pragma once

namespace spacevla::tinyvla {

// For the rest of the process: large blocks come from the heap (no per-block mmap), and freed
// memory is not trimmed back to the kernel, so the next step reuses it without page faults.
// Returns false if the C library refused a setting (the process then runs as before, slower).
// Process-wide and not undone: call it where a process is for training (`spacevla train`), not in
// a library constructor.
bool keep_freed_memory_for_reuse();

}  // namespace spacevla::tinyvla
