// A tinyvla checkpoint is a folder: tinyvla.json (format, network config, instruction vocabulary,
// proprioception normaliser, the unnorm_key and its action statistics, the default instruction, a
// training summary) and weights.pt (the network's parameters, torch::save). Everything needed to act:
// a checkpoint moves between machines as one folder.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "spacevla/policy/dataset_statistics.hpp"
#include "spacevla/tinyvla/features.hpp"
#include "spacevla/tinyvla/instruction_vocab.hpp"
#include "spacevla/tinyvla/model.hpp"

namespace spacevla::tinyvla {

inline constexpr const char* kCheckpointFormat = "spacevla.tinyvla/1";

struct Checkpoint {
  TinyVlaConfig config;
  InstructionVocab vocab;
  ProprioNormalizer proprio;
  std::string unnorm_key;
  std::string statistics_json;   // dataset_statistics.json text ({unnorm_key: {...}, ...})
  std::string instruction;       // the training data's instruction (used when a request sends none)
  nlohmann::json training = nlohmann::json::object();  // summary (epochs, losses, seed, data)
  TinyVlaNet net{nullptr};
};

// Writes dir/tinyvla.json and dir/weights.pt (creating dir), each through a temporary file and a rename.
void save_checkpoint(const Checkpoint& checkpoint, const std::string& dir);
// Throws std::runtime_error naming the file and the field for anything missing or inconsistent.
Checkpoint load_checkpoint(const std::string& dir);

// A copy of `checkpoint` with its own network (weights and buffers copied, eval mode): a Checkpoint
// shares its TinyVlaNet on copy, so anything that trains on, or acts from another thread, takes one.
Checkpoint clone_checkpoint(const Checkpoint& checkpoint);
// Copies `from`'s parameters and buffers into `to` (the same config).
void copy_weights(const TinyVlaNet& from, TinyVlaNet& to);
// Copies a smaller network's weights into the leading slice of each of `to`'s (the rest zeroed): a
// network without depth into one with it (model.hpp). std::invalid_argument naming the tensor that
// does not fit.
void grow_weights(const TinyVlaNet& from, TinyVlaNet& to);

nlohmann::json config_to_json(const TinyVlaConfig& c);
TinyVlaConfig config_from_json(const nlohmann::json& j);

}  // namespace spacevla::tinyvla
