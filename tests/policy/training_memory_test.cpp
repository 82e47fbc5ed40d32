// keep_freed_memory_for_reuse (training_memory.hpp): a freed large block is reused without page faults.
// Its own executable and process (gtest_discover_tests runs each test alone): the setting is
// process-wide and cannot be undone.
#include <sys/resource.h>

#include <cstdlib>
#include <cstring>

#include <gtest/gtest.h>

#include "spacevla/tinyvla/training_memory.hpp"

namespace {

long minor_faults() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_minflt;
}

// Called through volatile pointers so that the compiler cannot elide the allocation (it may drop a
// malloc / memset / free whose memory nobody reads).
void* (*volatile allocate)(std::size_t) = std::malloc;
void* (*volatile fill)(void*, int, std::size_t) = std::memset;
void (*volatile release)(void*) = std::free;

// Page faults of allocating, writing and freeing a block the size of one of training's activations.
long faults_of_one_step(std::size_t bytes) {
  const long before = minor_faults();
  void* p = allocate(bytes);
  EXPECT_NE(p, nullptr);
  fill(p, 1, bytes);
  release(p);
  return minor_faults() - before;
}

}  // namespace

TEST(TrainingMemory, AFreedActivationIsReusedWithoutPageFaults) {
  constexpr std::size_t kBytes = 64u * 16u * 128u * 128u * sizeof(float);  // 67 MB: batch 64, 16 channels, 128²
  constexpr long kPages = static_cast<long>(kBytes / 4096);
  // glibc's defaults: every step maps the block anew, so every page faults again (the premise).
  faults_of_one_step(kBytes);
  EXPECT_GT(faults_of_one_step(kBytes), kPages / 2);

  ASSERT_TRUE(spacevla::tinyvla::keep_freed_memory_for_reuse());
  faults_of_one_step(kBytes);  // the first faults the heap in
  const long again = faults_of_one_step(kBytes);
  EXPECT_LT(again, kPages / 100) << "of " << kPages << " pages";
}
