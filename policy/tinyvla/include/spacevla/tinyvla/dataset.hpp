// A collected dataset (spacevla collect's paper layout, docs/DESIGN.md §6) in memory, ready to train on:
// every frame area-downsampled once to image_size² uint8 (the frames are the bulk: 17 k frames at 128²
// are 0.8 GB), its proprioception, and per episode the sequence of action labels from which the
// training chunks (actions t .. t+chunk-1) are cut.
//
// Read: dataset.json (name, episodes: directory, split; collect's "excluded" episodes, demonstrations
// whose every attempt failed, are skipped), dataset_statistics.json (the action statistics
// under the dataset's name = unnorm_key), and per episode openvla_train.jsonl (image, instruction, action
// per step), trajectory.jsonl (T_world_tcp, gripper_opening, stage of the same steps) and, when present,
// annotations.json (each frame's camera and mark centres: the keypoint loss's targets) and, asked
// for, frames/depth/NNNN.png beside each frames/marked/NNNN.png. Anything
// missing or inconsistent is a DatasetError naming the file (and line); nothing is written.
//
// DAgger rounds append episodes (add_episode) whose labels are the expert's actions at the states the
// policy visited.
#pragma once

#include <opencv2/core.hpp>

#include <cstdint>
#include <functional>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "spacevla/policy/action.hpp"
#include "spacevla/policy/dataset_statistics.hpp"
#include "spacevla/tinyvla/features.hpp"

namespace spacevla::tinyvla {

class DatasetError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The mark window's centre, found from the green pixels, against the grasp mark's centre that
// annotations.json records (the projection's, of the visible and hidden footprint): frames where both
// have it and the offset between them, frames where only one has it.
struct MarkWindowCheck {
  long both = 0, found_only = 0, annotated_only = 0;
  double offset_sum_px = 0, offset_max_px = 0;
  void add(const MarkWindowCheck& o);
};

struct EpisodeFrames {
  std::string name;                    // directory (or "dagger-r1-seed-7")
  std::string instruction;
  bool train = true;                   // split
  std::vector<cv::Mat3b> images;       // image_size², one per step with an action
  std::vector<Proprio> proprio;        // raw (not normalised)
  std::vector<policy::Action> labels;  // the action to take from that step's state
  std::vector<policy::TaskStage> stages;
  std::vector<KeypointTargets> keypoint_targets;  // per step; NaN where the dataset has no annotations
  std::vector<DepthMm> depth;          // loaded with depth: image_size², one per image (features.hpp)
  double tan_half_fov_x = 0, tan_half_fov_y = 0;  // of the first frame's camera (annotations.json); 0 unknown
  std::optional<projection::Camera> camera;        // the first frame's (annotations.json); none: unknown
  // Loaded with a fovea (FoveaLoad): per image, the (size + 2 margin)² window of the full frame around
  // the TCP's image and its top-left pixel there (features.hpp fovea_origin / cut_window).
  std::vector<cv::Mat3b> fovea;
  std::vector<cv::Point> fovea_origin;
  // Loaded with a mark window (FoveaLoad mark_size): per image, the (mark_size + 2 margin)² window
  // around the grasp mark the frame shows, else around the TCP (features.hpp mark_window_origin).
  std::vector<cv::Mat3b> mark_window;
  std::vector<cv::Point> mark_window_origin;
  MarkWindowCheck mark_check;  // how the pixel-found grasp mark agreed with annotations.json
};

// What load_dataset cuts around the TCP (model.hpp fovea_size): windows of size + 2 margin pixels, the
// margin being the training's random-shift room. size 0: none.
// mark_size: likewise around the grasp mark (model.hpp mark_window_size), with the same margin; it needs
// a fovea (the recording camera and the TCP fallback are the fovea's).
struct FoveaLoad {
  int size = 0;
  int margin = 0;
  int mark_size = 0;
};

struct LoadedDataset {
  std::string root;
  std::string unnorm_key;                       // dataset.json "name"
  policy::DatasetStatistics statistics;         // dataset_statistics.json
  std::string statistics_json;                  // its text (stored with the weights)
  std::vector<EpisodeFrames> episodes;
  bool depth = false;                           // every episode's depth frames are loaded
  double tan_half_fov_x = 0, tan_half_fov_y = 0;  // the recording camera's, the same in every episode
  std::optional<projection::Camera> camera;        // the first episode's (with a fovea: every episode's)
  FoveaLoad fovea;                                 // every episode's fovea windows are loaded so
  std::size_t frames(bool train) const;
  MarkWindowCheck mark_check() const;              // summed over the episodes
};

// Reads `root`. image_size: the side frames are downsampled to. `progress(done, total)` after each
// episode (may be empty). threads: PNG decoding in parallel. depth: also each step's frames/depth/
// PNG (collect --depth; a DatasetError naming the file where one is missing) and the camera's field
// of view from annotations.json (required then, and the same in every episode).
// fovea: also each frame's window around the TCP's image (annotations.json's camera, required then,
// the same in every episode, its size the frames').
LoadedDataset load_dataset(const std::string& root, int image_size, int threads,
                           const std::function<void(int, int)>& progress = {}, bool depth = false,
                           FoveaLoad fovea = {});

}  // namespace spacevla::tinyvla
