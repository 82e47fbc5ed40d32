#include "spacevla/tinyvla/checkpoint.hpp"

#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace spacevla::tinyvla {
namespace fs = std::filesystem;
using nlohmann::json;

json config_to_json(const TinyVlaConfig& c) {
  json j = {{"image_size", c.image_size}, {"channels", {c.channels1, c.channels2, c.channels3}},
          {"keypoints", c.keypoints},   {"chunk", c.chunk},
          {"hidden", c.hidden},         {"mixture_components", c.mixture_components},
          {"word_dim", c.word_dim},     {"vocab_size", c.vocab_size},
          {"use_proprio", c.use_proprio},       {"keypoint_log_temperature", c.keypoint_log_temperature}};
  // Only when off: the checkpoints made before the option existed keep their exact form.
  if (!c.proprio_orientation) j["proprio_orientation"] = false;
  // Only when on: the checkpoints made before depth existed keep their exact form.
  if (c.use_depth) {
    j["use_depth"] = true;
    j["tan_half_fov"] = {c.tan_half_fov_x, c.tan_half_fov_y};
  }
  if (c.fovea_size > 0)
    j["fovea"] = {{"size", c.fovea_size}, {"keypoints", c.fovea_keypoints}, {"camera", camera_to_json(c.fovea_camera)}};
  if (c.mark_window_size > 0) j["mark_window"] = {{"size", c.mark_window_size}, {"keypoints", c.mark_window_keypoints}};
  return j;
}

TinyVlaConfig config_from_json(const json& j) {
  TinyVlaConfig c;
  try {
    c.image_size = j.at("image_size").get<int>();
    c.channels1 = j.at("channels").at(0).get<int>();
    c.channels2 = j.at("channels").at(1).get<int>();
    c.channels3 = j.at("channels").at(2).get<int>();
    c.keypoints = j.at("keypoints").get<int>();
    c.chunk = j.at("chunk").get<int>();
    c.hidden = j.at("hidden").get<int>();
    if (!j.contains("mixture_components") && j.contains("bin_embed"))
      throw std::invalid_argument(
          "a checkpoint of the earlier low-rank bin head (bin_embed); this build reads the mixture head: retrain it "
          "with spacevla train");
    c.mixture_components = j.at("mixture_components").get<int>();
    c.word_dim = j.at("word_dim").get<int>();
    c.vocab_size = j.at("vocab_size").get<int>();
    c.use_proprio = j.at("use_proprio").get<bool>();
    c.keypoint_log_temperature = j.value("keypoint_log_temperature", 0.0);
    c.proprio_orientation = j.value("proprio_orientation", true);
    c.use_depth = j.value("use_depth", false);
    if (c.use_depth) {
      c.tan_half_fov_x = j.at("tan_half_fov").at(0).get<double>();
      c.tan_half_fov_y = j.at("tan_half_fov").at(1).get<double>();
    }
    if (j.contains("fovea")) {
      c.fovea_size = j["fovea"].at("size").get<int>();
      c.fovea_keypoints = j["fovea"].at("keypoints").get<int>();
      c.fovea_camera = camera_from_json(j["fovea"].at("camera"), "config.fovea.camera");
    }
    if (j.contains("mark_window")) {
      c.mark_window_size = j["mark_window"].at("size").get<int>();
      c.mark_window_keypoints = j["mark_window"].at("keypoints").get<int>();
    }
  } catch (const json::exception& e) {
    throw std::invalid_argument(std::string("config: ") + e.what());
  }
  return c;
}

void copy_weights(const TinyVlaNet& from, TinyVlaNet& to) {
  torch::NoGradGuard no_grad;
  auto params = from->named_parameters();
  for (auto& p : to->named_parameters()) p.value().copy_(params[p.key()]);
  auto buffers = from->named_buffers();
  for (auto& b : to->named_buffers()) b.value().copy_(buffers[b.key()]);
}

void grow_weights(const TinyVlaNet& from, TinyVlaNet& to) {
  torch::NoGradGuard no_grad;
  auto params = from->named_parameters();
  auto buffers = from->named_buffers();
  auto copy_into = [](const std::string& name, const torch::Tensor& src, torch::Tensor dst) {
    if (src.sizes() == dst.sizes()) {
      dst.copy_(src);
      return;
    }
    if (src.dim() != dst.dim()) throw std::invalid_argument("--init: " + name + " has another rank");
    torch::Tensor slice = dst;
    for (int64_t d = 0; d < src.dim(); ++d) {
      if (src.size(d) > dst.size(d)) throw std::invalid_argument("--init: " + name + " is larger in the checkpoint");
      slice = slice.narrow(d, 0, src.size(d));
    }
    dst.zero_();
    slice.copy_(src);
  };
  for (auto& p : to->named_parameters()) {
    if (!params.contains(p.key())) {
      // A new module (the fovea or mark window encoder) keeps its fresh initialisation; what feeds fc1
      // from it starts at zero there (copy_into), so the grown network computes the checkpoint's function.
      if (p.key().rfind("fovea_", 0) == 0 || p.key().rfind("mark_", 0) == 0) continue;
      throw std::invalid_argument("--init: the checkpoint has no " + p.key());
    }
    copy_into(p.key(), params[p.key()], p.value());
  }
  for (auto& b : to->named_buffers())
    if (buffers.contains(b.key())) copy_into(b.key(), buffers[b.key()], b.value());
}

Checkpoint clone_checkpoint(const Checkpoint& checkpoint) {
  Checkpoint copy = checkpoint;
  copy.net = TinyVlaNet(checkpoint.config);
  copy_weights(checkpoint.net, copy.net);
  copy.net->eval();
  return copy;
}

void save_checkpoint(const Checkpoint& ck, const std::string& dir_str) {
  const fs::path dir(dir_str);
  fs::create_directories(dir);
  json meta = {{"format", kCheckpointFormat},
               {"config", config_to_json(ck.config)},
               {"vocabulary", ck.vocab.to_json()},
               {"proprio", ck.proprio.to_json()},
               {"unnorm_key", ck.unnorm_key},
               {"dataset_statistics", json::parse(ck.statistics_json)},
               {"instruction", ck.instruction},
               {"training", ck.training}};
  const fs::path weights_tmp = dir / "weights.pt.tmp", meta_tmp = dir / "tinyvla.json.tmp";
  torch::save(ck.net, weights_tmp.string());
  {
    std::ofstream out(meta_tmp);
    out << meta.dump(1) << "\n";
    if (!out) throw std::runtime_error(meta_tmp.string() + ": write failed");
  }
  fs::rename(weights_tmp, dir / "weights.pt");
  fs::rename(meta_tmp, dir / "tinyvla.json");
}

Checkpoint load_checkpoint(const std::string& dir_str) {
  const fs::path dir(dir_str);
  const fs::path meta_path = dir / "tinyvla.json", weights_path = dir / "weights.pt";
  std::ifstream in(meta_path);
  if (!in) throw std::runtime_error(meta_path.string() + ": cannot be read (not a tinyvla checkpoint folder?)");
  std::ostringstream ss;
  ss << in.rdbuf();
  Checkpoint ck;
  try {
    const json meta = json::parse(ss.str());
    if (meta.value("format", "") != kCheckpointFormat)
      throw std::invalid_argument("format: expected \"" + std::string(kCheckpointFormat) + "\"");
    ck.config = config_from_json(meta.at("config"));
    ck.vocab = InstructionVocab::from_json(meta.at("vocabulary"));
    if (ck.vocab.size() != ck.config.vocab_size)
      throw std::invalid_argument("vocabulary: " + std::to_string(ck.vocab.size()) + " ids, config.vocab_size " +
                                  std::to_string(ck.config.vocab_size));
    ck.proprio = ProprioNormalizer::from_json(meta.at("proprio"));
    ck.unnorm_key = meta.at("unnorm_key").get<std::string>();
    ck.statistics_json = meta.at("dataset_statistics").dump();
    ck.instruction = meta.value("instruction", "");
    ck.training = meta.value("training", json::object());
    // The statistics must hold the key (checked again by the policy).
    (void)policy::DatasetStatistics::parse(ck.statistics_json, meta_path.string()).at(ck.unnorm_key);
  } catch (const std::exception& e) {
    throw std::runtime_error(meta_path.string() + ": " + e.what());
  }
  ck.net = TinyVlaNet(ck.config);
  try {
    torch::load(ck.net, weights_path.string());
  } catch (const std::exception& e) {
    throw std::runtime_error(weights_path.string() + ": cannot load the weights (" +
                             std::string(e.what()).substr(0, 200) + ")");
  }
  ck.net->eval();
  return ck;
}

}  // namespace spacevla::tinyvla
