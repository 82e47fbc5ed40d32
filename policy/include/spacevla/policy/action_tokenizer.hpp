// OpenVLA's action normalisation and tokenization, so our policies' outputs mean exactly what OpenVLA's
// would (facts from openvla/openvla: prismatic/vla/action_tokenizer.py, the BOUNDS_Q99 branch of
// prismatic/vla/datasets/rlds/utils/data_utils.py, and predict_action's un-normalisation):
//
// BOUNDS_Q99 normalisation, per dimension d with mask[d] true:
//     n = clip(2 (x - q01) / (q99 - q01 + 1e-8) - 1, -1, 1)    (0 where min == max: an unused dimension)
// un-normalisation:  x = 0.5 (n + 1) (q99 - q01) + q01
// Dimensions with mask false (the gripper) pass through both unchanged.
//
// Tokens: 256 uniformly spaced bin EDGES on [-1, 1] (numpy linspace(-1, 1, 256): edge i = -1 + i * 2/255,
// the last exactly 1), so 255 intervals and 255 bin CENTRES (edge i + edge i+1) / 2. A value is clipped
// to [-1, 1] and digitised as numpy.digitize does (the index of the first edge above it, 1..256); we keep
// that minus one, a bin index in [0, 255]. OpenVLA's token id is vocab_size - (bin + 1). Decoding
// clamps the bin to [0, 254] (bin 255 only holds exactly 1.0) and returns that bin's centre, so a
// round trip is off by at most half an interval, 1/255. Every dimension is tokenized this way,
// including the gripper's raw [0, 1] value (it occupies the upper half of the bins).
#pragma once

#include <array>
#include <cstddef>
#include <vector>

#include "spacevla/policy/action.hpp"
#include "spacevla/policy/dataset_statistics.hpp"

namespace spacevla::policy {

// BOUNDS_Q99 normaliser of the 7-D action (statistics of one unnorm_key's "action" block).
class ActionNormalizer {
 public:
  // Throws std::invalid_argument unless `stats` has kActionSize dimensions.
  explicit ActionNormalizer(const NormStatistics& stats);
  Action normalize(const Action& a) const;    // masked dims into [-1, 1]; others as they are
  Action unnormalize(const Action& n) const;  // the inverse on [-1, 1]
  bool normalized(std::size_t dim) const { return mask_[dim]; }

 private:
  Action q01_{}, q99_{};
  std::array<bool, kActionSize> mask_{};
  std::array<bool, kActionSize> unused_{};  // min == max
};

class ActionTokenizer {
 public:
  static constexpr int kBins = 256;                  // bin edges, as OpenVLA counts them
  static constexpr int kCentres = kBins - 1;         // 255 intervals
  static constexpr double kHalfBinWidth = 1.0 / 255.0;

  ActionTokenizer();
  int bin(double normalized) const;     // [0, 255]; non-finite values are not allowed (NaN -> 0)
  double centre(int bin) const;         // value of a bin: the centre of bin clamped to [0, 254]
  double edge(int i) const { return edges_[static_cast<std::size_t>(i)]; }

  std::array<int, kActionSize> encode(const Action& normalized) const;
  Action decode(const std::array<int, kActionSize>& bins) const;

  static int token_id(int bin, int vocab_size) { return vocab_size - (bin + 1); }
  static int bin_of_token_id(int token_id, int vocab_size) { return vocab_size - token_id - 1; }

 private:
  std::array<double, kBins> edges_{};
  std::array<double, kCentres> centres_{};
};

}  // namespace spacevla::policy
