#include "spacevla/policy/action_tokenizer.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace spacevla::policy {

ActionNormalizer::ActionNormalizer(const NormStatistics& s) {
  if (s.dims() != kActionSize || s.q99.size() != kActionSize || s.mask.size() != kActionSize ||
      s.min.size() != kActionSize || s.max.size() != kActionSize)
    throw std::invalid_argument("ActionNormalizer: action statistics have " + std::to_string(s.dims()) +
                                " dimensions, expected 7 [dx dy dz droll dpitch dyaw gripper]");
  for (std::size_t d = 0; d < kActionSize; ++d) {
    q01_[d] = s.q01[d];
    q99_[d] = s.q99[d];
    mask_[d] = s.mask[d];
    unused_[d] = s.min[d] == s.max[d];
  }
}

Action ActionNormalizer::normalize(const Action& a) const {
  Action n = a;
  for (std::size_t d = 0; d < kActionSize; ++d) {
    if (!mask_[d]) continue;
    // OpenVLA's 1e-8 keeps a degenerate q01 == q99 finite; its unused dimensions (min == max) map to 0.
    n[d] = unused_[d] ? 0.0 : std::clamp(2.0 * (a[d] - q01_[d]) / (q99_[d] - q01_[d] + 1e-8) - 1.0, -1.0, 1.0);
  }
  return n;
}

Action ActionNormalizer::unnormalize(const Action& n) const {
  Action a = n;
  for (std::size_t d = 0; d < kActionSize; ++d)
    if (mask_[d]) a[d] = 0.5 * (n[d] + 1.0) * (q99_[d] - q01_[d]) + q01_[d];
  return a;
}

ActionTokenizer::ActionTokenizer() {
  // numpy.linspace(-1, 1, 256): start + i * step, the last edge set to stop exactly.
  const double step = 2.0 / static_cast<double>(kBins - 1);
  for (int i = 0; i < kBins; ++i) edges_[static_cast<std::size_t>(i)] = static_cast<double>(i) * step + -1.0;
  edges_.back() = 1.0;
  for (int i = 0; i < kCentres; ++i)
    centres_[static_cast<std::size_t>(i)] = (edges_[static_cast<std::size_t>(i)] + edges_[static_cast<std::size_t>(i) + 1]) / 2.0;
}

int ActionTokenizer::bin(double normalized) const {
  if (std::isnan(normalized)) return 0;
  const double x = std::clamp(normalized, -1.0, 1.0);
  // numpy.digitize (right=False): the index of the first edge strictly above x, 1..256 after the clip.
  const auto digitized = std::upper_bound(edges_.begin(), edges_.end(), x) - edges_.begin();
  return static_cast<int>(digitized) - 1;
}

double ActionTokenizer::centre(int b) const { return centres_[static_cast<std::size_t>(std::clamp(b, 0, kCentres - 1))]; }

std::array<int, kActionSize> ActionTokenizer::encode(const Action& normalized) const {
  std::array<int, kActionSize> bins{};
  for (std::size_t d = 0; d < kActionSize; ++d) bins[d] = bin(normalized[d]);
  return bins;
}

Action ActionTokenizer::decode(const std::array<int, kActionSize>& bins) const {
  Action a{};
  for (std::size_t d = 0; d < kActionSize; ++d) a[d] = centre(bins[d]);
  return a;
}

}  // namespace spacevla::policy
