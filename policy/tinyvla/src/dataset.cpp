#include "spacevla/tinyvla/dataset.hpp"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <optional>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "spacevla/projection/image_io.hpp"

namespace spacevla::tinyvla {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::string read_text(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw DatasetError(path.string() + ": cannot be read (missing?)");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

json parse_json(const std::string& text, const std::string& where) {
  try {
    return json::parse(text);
  } catch (const json::exception& e) {
    throw DatasetError(where + ": not valid JSON (" + e.what() + ")");
  }
}

std::vector<json> read_jsonl(const fs::path& path) {
  std::ifstream in(path);
  if (!in) throw DatasetError(path.string() + ": cannot be read (missing?)");
  std::vector<json> lines;
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (line.empty()) continue;
    lines.push_back(parse_json(line, path.string() + ":" + std::to_string(n)));
  }
  return lines;
}

Eigen::Isometry3d pose_of(const json& j, const std::string& where) {
  if (!j.is_object() || !j.contains("p") || !j.contains("q_wxyz") || j["p"].size() != 3 || j["q_wxyz"].size() != 4)
    throw DatasetError(where + ": expected {\"p\": [3], \"q_wxyz\": [4]}");
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(j["p"][0].get<double>(), j["p"][1].get<double>(), j["p"][2].get<double>());
  Eigen::Quaterniond q(j["q_wxyz"][0].get<double>(), j["q_wxyz"][1].get<double>(), j["q_wxyz"][2].get<double>(),
                       j["q_wxyz"][3].get<double>());
  if (!std::isfinite(q.norm()) || q.norm() < 0.5) throw DatasetError(where + ".q_wxyz: not a unit quaternion");
  T.linear() = q.normalized().toRotationMatrix();
  return T;
}

// annotations.json (collect's per-frame camera and mask records) -> each frame's mark centres and
// camera. Absent: no targets (a dataset written before annotations existed); present but malformed: a
// DatasetError.
void read_annotations(const fs::path& path, std::vector<KeypointTargets>* marks,
                      std::vector<std::optional<projection::Camera>>* cameras) {
  if (!fs::exists(path)) return;
  const json a = parse_json(read_text(path), path.string());
  if (!a.contains("frames") || !a["frames"].is_array())
    throw DatasetError(path.string() + ": expected \"frames\": [...]");
  try {
    for (const json& f : a["frames"]) {
      const std::size_t step = f.at("step").get<std::size_t>();
      if (step >= marks->size()) continue;  // the final observation has no action
      projection::Camera camera;
      try {
        camera = camera_from_json(f.at("camera"), path.string() + ": frames[step " + std::to_string(step) + "].camera");
      } catch (const std::invalid_argument& e) {
        throw DatasetError(e.what());
      }
      (*cameras)[step] = camera;
      const int width = camera.intrinsics.width, height = camera.intrinsics.height;
      for (const json& m : f.at("masks")) {
        const std::string kind = m.at("kind").get<std::string>();
        if (kind != "GRASP" && kind != "PLACE") continue;
        set_mark(&(*marks)[step], kind == "GRASP", m.at("centre_px").at(0).get<double>(),
                 m.at("centre_px").at(1).get<double>(), m.at("pixel_count").get<int>(), width, height);
      }
    }
  } catch (const json::exception& e) {
    throw DatasetError(path.string() + ": " + e.what());
  }
}

struct EpisodeRef {
  std::string directory;
  bool train = true;
};

void load_episode(const fs::path& root, const EpisodeRef& ref, int image_size, bool depth, const FoveaLoad& fovea,
                  EpisodeFrames* out, cv::Size* frame_size, std::mutex* size_mutex) {
  const fs::path dir = root / ref.directory;
  const fs::path samples_path = dir / "openvla_train.jsonl";
  const fs::path trajectory_path = dir / "trajectory.jsonl";
  const auto samples = read_jsonl(samples_path);
  const auto trajectory = read_jsonl(trajectory_path);
  if (samples.empty()) throw DatasetError(samples_path.string() + ": no samples");
  if (trajectory.size() < samples.size())
    throw DatasetError(trajectory_path.string() + ": " + std::to_string(trajectory.size()) + " steps for " +
                       std::to_string(samples.size()) + " samples in openvla_train.jsonl");
  out->name = ref.directory;
  out->train = ref.train;
  out->images.resize(samples.size());
  out->proprio.resize(samples.size());
  out->labels.resize(samples.size());
  out->stages.resize(samples.size());
  out->keypoint_targets.assign(samples.size(), no_keypoint_targets());
  std::vector<std::optional<projection::Camera>> cameras(samples.size());
  read_annotations(dir / "annotations.json", &out->keypoint_targets, &cameras);
  if (cameras[0]) {
    const auto& k = cameras[0]->intrinsics;
    out->tan_half_fov_x = k.width / (2.0 * k.fx);
    out->tan_half_fov_y = k.height / (2.0 * k.fy);
    out->camera = cameras[0];
  } else if (depth || fovea.size > 0) {
    throw DatasetError((dir / "annotations.json").string() + ": needed with " + (depth ? "depth" : "a fovea") +
                       " (the recording camera)");
  }
  if (depth) out->depth.resize(samples.size());
  if (fovea.size > 0) {
    out->fovea.resize(samples.size());
    out->fovea_origin.resize(samples.size());
  }
  if (fovea.mark_size > 0) {
    out->mark_window.resize(samples.size());
    out->mark_window_origin.resize(samples.size());
  }
  cv::Mat3b small;
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const std::string where = samples_path.string() + ":" + std::to_string(i + 1);
    const json& s = samples[i];
    if (!s.contains("image") || !s.contains("action") || !s.contains("instruction"))
      throw DatasetError(where + ": expected image, action and instruction");
    if (!s["action"].is_array() || s["action"].size() != policy::kActionSize)
      throw DatasetError(where + ".action: expected " + std::to_string(policy::kActionSize) + " numbers");
    for (std::size_t d = 0; d < policy::kActionSize; ++d) out->labels[i][d] = s["action"][d].get<double>();
    if (const std::string e = policy::action_error(out->labels[i]); !e.empty()) throw DatasetError(where + ": " + e);
    if (i == 0) out->instruction = s["instruction"].get<std::string>();
    // The image path is relative to the dataset root (the top-level jsonl) or to the episode.
    fs::path image = dir / s["image"].get<std::string>();
    if (!fs::exists(image)) image = root / s["image"].get<std::string>();
    cv::Mat bgr = cv::imread(image.string(), cv::IMREAD_COLOR);
    if (bgr.empty()) throw DatasetError(image.string() + ": missing or not a readable image");
    {
      std::lock_guard<std::mutex> lock(*size_mutex);
      if (frame_size->width == 0) *frame_size = bgr.size();
      if (bgr.size() != *frame_size)
        throw DatasetError(image.string() + ": " + std::to_string(bgr.cols) + "x" + std::to_string(bgr.rows) +
                           ", the dataset's frames are " + std::to_string(frame_size->width) + "x" +
                           std::to_string(frame_size->height));
    }
    cv::Mat3b rgb;
    cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
    downsample_frame(rgb, image_size, &small);
    out->images[i] = small.clone();
    if (depth) {
      // frames/marked/NNNN.png -> frames/depth/NNNN.png
      const fs::path depth_path = image.parent_path().parent_path() / "depth" / image.filename();
      cv::Mat1f depth_m;
      try {
        depth_m = projection::read_png_depth_m(depth_path.string());
      } catch (const std::exception& e) {
        throw DatasetError(std::string(e.what()) + " (train --depth needs a dataset from collect --depth)");
      }
      if (depth_m.size() != bgr.size())
        throw DatasetError(depth_path.string() + ": " + std::to_string(depth_m.cols) + "x" + std::to_string(depth_m.rows) +
                           ", its colour frame is " + std::to_string(bgr.cols) + "x" + std::to_string(bgr.rows));
      downsample_depth(depth_m, image_size, &out->depth[i]);  // the file's 0 ("no surface") becomes far
    }
    const json& t = trajectory[i];
    const std::string twhere = trajectory_path.string() + ":" + std::to_string(i + 1);
    if (!t.contains("step") || t["step"].get<std::size_t>() != i)
      throw DatasetError(twhere + ": step " + (t.contains("step") ? t["step"].dump() : "missing") + ", expected " +
                         std::to_string(i));
    if (!t.contains("T_world_tcp") || !t.contains("gripper_opening") || !t.contains("stage"))
      throw DatasetError(twhere + ": expected T_world_tcp, gripper_opening and stage");
    const std::string stage = t["stage"].get<std::string>();
    out->stages[i] = stage == "POST_GRASP" ? policy::TaskStage::kPostGrasp : policy::TaskStage::kPreGrasp;
    const Eigen::Isometry3d T_world_tcp = pose_of(t["T_world_tcp"], twhere + ".T_world_tcp");
    out->proprio[i] = proprio_features(T_world_tcp, t["gripper_opening"].get<double>(), out->stages[i]);
    if (cameras[i]) set_tcp(&out->keypoint_targets[i], *cameras[i], T_world_tcp.translation());
    if (fovea.size > 0) {
      if (!cameras[i])
        throw DatasetError((dir / "annotations.json").string() + ": no camera for step " + std::to_string(i) +
                           " (a fovea is cut around the TCP's image)");
      if (cameras[i]->intrinsics.width != rgb.cols || cameras[i]->intrinsics.height != rgb.rows)
        throw DatasetError(image.string() + ": " + std::to_string(rgb.cols) + "x" + std::to_string(rgb.rows) +
                           ", its camera in annotations.json is " + std::to_string(cameras[i]->intrinsics.width) + "x" +
                           std::to_string(cameras[i]->intrinsics.height));
      out->fovea_origin[i] = fovea_origin(*cameras[i], T_world_tcp.translation(), fovea.size, fovea.margin);
      cut_window(rgb, out->fovea_origin[i], fovea.size + 2 * fovea.margin, &out->fovea[i]);
    }
    if (fovea.mark_size > 0) {
      bool on_mark = false;
      out->mark_window_origin[i] =
          mark_window_origin(*cameras[i], rgb, T_world_tcp.translation(), fovea.mark_size, fovea.margin, &on_mark);
      cut_window(rgb, out->mark_window_origin[i], fovea.mark_size + 2 * fovea.margin, &out->mark_window[i]);
      const KeypointTargets& k = out->keypoint_targets[i];
      const bool annotated = std::isfinite(k[0]) && std::isfinite(k[1]);
      MarkWindowCheck& c = out->mark_check;
      if (on_mark && annotated) {
        // Both in frame pixels: the window's centre pixel (size even: the pixel right / below the
        // middle, as fovea_origin rounds) against the annotation's centre.
        const double u = (k[0] + 1.0) * rgb.cols / 2.0 - 0.5, v = (k[1] + 1.0) * rgb.rows / 2.0 - 0.5;
        const cv::Point c0 = out->mark_window_origin[i] + cv::Point(fovea.margin + fovea.mark_size / 2,
                                                                    fovea.margin + fovea.mark_size / 2);
        const double d = std::hypot(c0.x - u, c0.y - v);
        ++c.both;
        c.offset_sum_px += d;
        c.offset_max_px = std::max(c.offset_max_px, d);
      } else if (on_mark) {
        ++c.found_only;
      } else if (annotated) {
        ++c.annotated_only;
      }
    }
  }
}

}  // namespace

void MarkWindowCheck::add(const MarkWindowCheck& o) {
  both += o.both;
  found_only += o.found_only;
  annotated_only += o.annotated_only;
  offset_sum_px += o.offset_sum_px;
  offset_max_px = std::max(offset_max_px, o.offset_max_px);
}

MarkWindowCheck LoadedDataset::mark_check() const {
  MarkWindowCheck c;
  for (const auto& e : episodes) c.add(e.mark_check);
  return c;
}

std::size_t LoadedDataset::frames(bool train) const {
  std::size_t n = 0;
  for (const auto& e : episodes)
    if (e.train == train) n += e.images.size();
  return n;
}

LoadedDataset load_dataset(const std::string& root_str, int image_size, int threads,
                           const std::function<void(int, int)>& progress, bool depth, FoveaLoad fovea) {
  if (fovea.size < 0 || fovea.margin < 0 || fovea.mark_size < 0 || (fovea.size == 0 && fovea.margin > 0) ||
      (fovea.size == 0 && fovea.mark_size > 0))
    throw std::invalid_argument("load_dataset: fovea size " + std::to_string(fovea.size) + ", margin " +
                                std::to_string(fovea.margin) + ", mark window " + std::to_string(fovea.mark_size) +
                                " (a mark window needs a fovea)");
  const fs::path root(root_str);
  if (!fs::is_directory(root)) throw DatasetError(root_str + ": not a directory");
  const fs::path manifest_path = root / "dataset.json";
  const json manifest = parse_json(read_text(manifest_path), manifest_path.string());
  if (!manifest.contains("name") || !manifest["name"].is_string() || !manifest.contains("episodes") ||
      !manifest["episodes"].is_array())
    throw DatasetError(manifest_path.string() + ": expected \"name\" and \"episodes\" (spacevla collect's manifest)");
  LoadedDataset data;
  data.root = root_str;
  data.unnorm_key = manifest["name"].get<std::string>();
  const fs::path stats_path = root / "dataset_statistics.json";
  data.statistics_json = read_text(stats_path);
  try {
    data.statistics = policy::DatasetStatistics::parse(data.statistics_json, stats_path.string());
    (void)data.statistics.at(data.unnorm_key);
  } catch (const std::exception& e) {
    throw DatasetError(e.what());
  }
  std::vector<EpisodeRef> refs;
  for (std::size_t i = 0; i < manifest["episodes"].size(); ++i) {
    const json& e = manifest["episodes"][i];
    if (!e.contains("directory") || !e.contains("split"))
      throw DatasetError(manifest_path.string() + ": episodes[" + std::to_string(i) + "]: expected directory and split");
    const std::string split = e["split"].is_string() ? e["split"].get<std::string>() : std::string();
    // collect keeps an episode whose every attempt failed in the manifest as "excluded": a failed
    // demonstration, in neither split (neither trained on nor scored as validation).
    if (split == "excluded") continue;
    if (split != "train" && split != "val")
      throw DatasetError(manifest_path.string() + ": episodes[" + std::to_string(i) + "].split: \"" + split +
                         "\" (expected train, val or excluded)");
    refs.push_back({e["directory"].get<std::string>(), split == "train"});
  }
  if (refs.empty()) throw DatasetError(manifest_path.string() + ": no episodes in the train or val split");
  data.episodes.resize(refs.size());
  std::atomic<std::size_t> next{0};
  std::atomic<int> done{0};
  std::mutex error_mutex, size_mutex, progress_mutex;
  std::string error;
  cv::Size frame_size(0, 0);
  auto work = [&] {
    for (;;) {
      const std::size_t i = next++;
      if (i >= refs.size()) return;
      {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (!error.empty()) return;
      }
      try {
        load_episode(root, refs[i], image_size, depth, fovea, &data.episodes[i], &frame_size, &size_mutex);
      } catch (const std::exception& e) {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (error.empty()) error = e.what();
        return;
      }
      const int d = ++done;
      if (progress) {
        std::lock_guard<std::mutex> lock(progress_mutex);
        progress(d, static_cast<int>(refs.size()));
      }
    }
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < std::max(1, threads); ++t) pool.emplace_back(work);
  for (auto& t : pool) t.join();
  if (!error.empty()) throw DatasetError(error);
  if (data.frames(true) == 0) throw DatasetError(manifest_path.string() + ": no episode in the train split");
  data.depth = depth;
  data.fovea = fovea;
  for (const auto& e : data.episodes) {
    if (!e.camera) continue;
    if (!data.camera) {
      data.camera = e.camera;
    } else if (fovea.size > 0 && !same_camera(*data.camera, *e.camera)) {
      throw DatasetError((root / e.name / "annotations.json").string() +
                         ": another camera than the first episode's; a fovea model assumes one static camera");
    }
  }
  for (const auto& e : data.episodes) {
    if (e.tan_half_fov_x <= 0) continue;
    if (data.tan_half_fov_x <= 0) {
      data.tan_half_fov_x = e.tan_half_fov_x;
      data.tan_half_fov_y = e.tan_half_fov_y;
    } else if (depth && (std::abs(e.tan_half_fov_x - data.tan_half_fov_x) > 1e-6 ||
                         std::abs(e.tan_half_fov_y - data.tan_half_fov_y) > 1e-6)) {
      throw DatasetError((root / e.name / "annotations.json").string() +
                         ": another field of view than the first episode's; a depth model assumes one camera");
    }
  }
  return data;
}

}  // namespace spacevla::tinyvla
