#include "spacevla/tinyvla/instruction_vocab.hpp"

#include <cctype>
#include <nlohmann/json.hpp>
#include <stdexcept>

namespace spacevla::tinyvla {

std::vector<std::string> InstructionVocab::split_words(const std::string& text) {
  std::vector<std::string> words;
  std::string word;
  for (unsigned char c : text) {
    if (std::isalnum(c)) {
      word.push_back(static_cast<char>(std::tolower(c)));
    } else if (!word.empty()) {
      words.push_back(std::move(word));
      word.clear();
    }
  }
  if (!word.empty()) words.push_back(std::move(word));
  return words;
}

void InstructionVocab::add(const std::string& instruction) {
  for (const std::string& w : split_words(instruction))
    if (ids_.find(w) == ids_.end()) ids_.emplace(w, static_cast<std::int64_t>(ids_.size()) + 2);
}

std::vector<std::int64_t> InstructionVocab::encode(const std::string& instruction) const {
  std::vector<std::int64_t> out(kMaxWords, kPad);
  const auto words = split_words(instruction);
  for (std::size_t i = 0; i < words.size() && i < kMaxWords; ++i) {
    const auto it = ids_.find(words[i]);
    out[i] = it == ids_.end() ? kUnknown : it->second;
  }
  return out;
}

nlohmann::json InstructionVocab::to_json() const {
  nlohmann::json words = nlohmann::json::object();
  for (const auto& [w, id] : ids_) words[w] = id;
  return words;
}

InstructionVocab InstructionVocab::from_json(const nlohmann::json& j) {
  if (!j.is_object()) throw std::invalid_argument("vocabulary: expected an object {word: id}");
  InstructionVocab v;
  for (const auto& [w, id] : j.items()) {
    if (!id.is_number_integer() || id.get<std::int64_t>() < 2)
      throw std::invalid_argument("vocabulary[\"" + w + "\"]: expected an integer id >= 2");
    v.ids_.emplace(w, id.get<std::int64_t>());
  }
  // Ids must be 2 .. size+1, each once (the embedding table has exactly that many rows).
  std::vector<bool> seen(v.ids_.size() + 2, false);
  for (const auto& [w, id] : v.ids_) {
    if (static_cast<std::size_t>(id) >= seen.size() || seen[static_cast<std::size_t>(id)])
      throw std::invalid_argument("vocabulary[\"" + w + "\"]: id " + std::to_string(id) + " is out of range or repeated");
    seen[static_cast<std::size_t>(id)] = true;
  }
  return v;
}

}  // namespace spacevla::tinyvla
