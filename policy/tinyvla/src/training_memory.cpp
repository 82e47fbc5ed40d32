#include "spacevla/tinyvla/training_memory.hpp"

#include <malloc.h>

namespace spacevla::tinyvla {

bool keep_freed_memory_for_reuse() {
  // M_MMAP_MAX 0: no block is mmap'd on its own (a thread arena that cannot grow still falls back to
  // mmap, so nothing fails for it). M_TRIM_THRESHOLD -1: the top of the heap is never returned.
  const bool no_mmap = mallopt(M_MMAP_MAX, 0) == 1;
  const bool no_trim = mallopt(M_TRIM_THRESHOLD, -1) == 1;
  return no_mmap && no_trim;
}

}  // namespace spacevla::tinyvla
