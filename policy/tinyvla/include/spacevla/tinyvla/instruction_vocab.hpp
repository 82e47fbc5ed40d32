// Word-level instruction tokenizer: lower-cased runs of letters and digits are words; the vocabulary is
// built from the training split's instructions (id 0 = padding, 1 = a word the vocabulary lacks), so an
// instruction the model never saw still encodes (its known words count, the rest become "unknown").
#pragma once

#include <cstdint>
#include <map>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

namespace spacevla::tinyvla {

class InstructionVocab {
 public:
  static constexpr std::int64_t kPad = 0;
  static constexpr std::int64_t kUnknown = 1;
  static constexpr std::size_t kMaxWords = 32;  // longer instructions are cut (and say so in encode)

  static std::vector<std::string> split_words(const std::string& text);
  void add(const std::string& instruction);  // adds its words
  // kMaxWords ids, 0-padded. Unknown words map to kUnknown.
  std::vector<std::int64_t> encode(const std::string& instruction) const;
  int size() const { return static_cast<int>(ids_.size()) + 2; }

  nlohmann::json to_json() const;
  static InstructionVocab from_json(const nlohmann::json& j);

 private:
  std::map<std::string, std::int64_t> ids_;
};

}  // namespace spacevla::tinyvla
