// `openvla-rest`: a client for OpenVLA's REST server (openvla/openvla vla-scripts/deploy.py), so a user
// with a GPU plugs a real OpenVLA in without writing code.
//
// The protocol (deploy.py): POST <url> (".../act") with a JSON body
//   {"image": <json_numpy H x W x 3 uint8>, "instruction": str, "unnorm_key": str (omitted when empty)}
// The server answers HTTP 200 with the action as a json_numpy array of 7 floats (its dtype "<f8" or
// "<f4"), or with the JSON string "error" when anything failed on its side (it logs the traceback;
// the usual cause is an unnorm_key its model has no statistics for). A [N, 7] array is taken as a chunk.
// The image is resized to image_size x image_size first when it has another size (area averaging when
// shrinking), which is what OpenVLA's own "resize-naive" transform does to any frame; 224 matches it.
// Depth, robot state and stage are not sent: OpenVLA does not take them.
//
// Errors (PolicyError): connection refused or unresolvable host -> kUnavailable ("is deploy.py running
// there?"); no reply within the deadline -> kDeadlineExceeded; "error", a non-200 status or a reply
// that is not a 7-float array -> kUnknown naming the URL; an action outside the envelope -> kInternal.
#pragma once

#include <chrono>
#include <memory>
#include <mutex>
#include <string>

#include "spacevla/policy/policy.hpp"

namespace spacevla::policy {

struct OpenVlaRestOptions {
  std::string url = "http://127.0.0.1:8000/act";
  std::chrono::milliseconds timeout{10000};          // per request, when the caller's deadline is later
  std::chrono::milliseconds connect_timeout{3000};
  int image_size = 224;                              // 0: send the frame as it is
};

class OpenVlaRestPolicy final : public Policy {
 public:
  // Throws std::invalid_argument for a URL that is not http(s)://... or a negative image size.
  explicit OpenVlaRestPolicy(const OpenVlaRestOptions& options);
  ~OpenVlaRestPolicy() override;
  PolicyOutput predict(const PolicyInput& input, Clock::time_point deadline) override;
  using Policy::predict;
  std::string name() const override { return "openvla-rest"; }

  // The request body predict() sends for `input` (after resizing), for tests and debugging.
  std::string request_body(const PolicyInput& input) const;

 private:
  struct Curl;
  OpenVlaRestOptions options_;
  std::mutex mutex_;             // one request at a time over the reused connection
  std::unique_ptr<Curl> curl_;
};

}  // namespace spacevla::policy
