// OpenVLA's dataset_statistics.json, read with checks (docs/DESIGN.md §6):
//   {unnorm_key: {"action":  {"mean", "std", "min", "max", "q01", "q99": [d numbers], "mask": [d bools]},
//                 "proprio": {the same fields} (optional here: OpenVLA always writes one, our
//                            collect writes none yet),
//                 "num_transitions": n, "num_trajectories": n}}
// "mask" is optional (OpenVLA's default when absent: every dimension normalised). Keys other than these
// are ignored. The gripper's mask is false: it is not normalised.
#pragma once

#include <cstddef>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace spacevla::policy {

// A malformed statistics file: the message names the file and the field path
// ("stats.json: [\"my_data\"].action.q99: 6 values, expected 7 like action.q01").
class DatasetStatisticsError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// An unnorm_key the statistics do not hold: the message names it and the keys there are.
class UnknownUnnormKeyError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

// Per-dimension statistics of one quantity (the action, or the proprioception).
struct NormStatistics {
  std::vector<double> mean, std, min, max, q01, q99;
  std::vector<bool> mask;  // true: normalised with BOUNDS_Q99; false: passed through as is
  std::size_t dims() const { return q01.size(); }
};

struct DatasetStatisticsEntry {
  NormStatistics action;
  std::optional<NormStatistics> proprio;
  std::size_t num_transitions = 0;
  std::size_t num_trajectories = 0;
};

class DatasetStatistics {
 public:
  // Throws DatasetStatisticsError naming `path` (unreadable file, bad JSON, missing or malformed field).
  static DatasetStatistics load(const std::string& path);
  // The same for text already read; `source` names it in errors.
  static DatasetStatistics parse(const std::string& json_text, const std::string& source);

  // Throws UnknownUnnormKeyError naming `unnorm_key` and the keys there are. An empty key selects the
  // only entry when there is exactly one (OpenVLA's rule) and is an error otherwise.
  const DatasetStatisticsEntry& at(const std::string& unnorm_key) const;
  // `unnorm_key` resolved as at() does: the key itself, or the only key for "".
  std::string resolve(const std::string& unnorm_key) const;
  std::vector<std::string> keys() const;
  const std::string& source() const { return source_; }

 private:
  std::map<std::string, DatasetStatisticsEntry> entries_;
  std::string source_;
};

}  // namespace spacevla::policy
