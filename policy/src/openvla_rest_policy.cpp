#include "spacevla/policy/openvla_rest_policy.hpp"

#include <curl/curl.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include <mutex>
#include <stdexcept>

#include "spacevla/policy/json_numpy.hpp"

namespace spacevla::policy {

namespace {

using nlohmann::json;

std::once_flag curl_init_once;

std::size_t append_body(char* data, std::size_t size, std::size_t n, void* user) {
  static_cast<std::string*>(user)->append(data, size * n);
  return size * n;
}

std::string excerpt(const std::string& s, std::size_t max = 200) {
  return s.size() <= max ? s : s.substr(0, max) + "... (" + std::to_string(s.size()) + " bytes)";
}

bool starts_with(const std::string& s, const char* prefix) { return s.rfind(prefix, 0) == 0; }

}  // namespace

struct OpenVlaRestPolicy::Curl {
  CURL* handle = nullptr;
  curl_slist* headers = nullptr;
  char error[CURL_ERROR_SIZE] = {0};
  ~Curl() {
    if (headers) curl_slist_free_all(headers);
    if (handle) curl_easy_cleanup(handle);
  }
};

OpenVlaRestPolicy::OpenVlaRestPolicy(const OpenVlaRestOptions& options) : options_(options) {
  if (!starts_with(options_.url, "http://") && !starts_with(options_.url, "https://"))
    throw std::invalid_argument("openvla-rest: url '" + options_.url + "' is not http://host:port/act");
  if (options_.image_size < 0) throw std::invalid_argument("openvla-rest: image size " + std::to_string(options_.image_size) + " is negative");
  std::call_once(curl_init_once, [] { curl_global_init(CURL_GLOBAL_DEFAULT); });
  curl_ = std::make_unique<Curl>();
  curl_->handle = curl_easy_init();
  if (!curl_->handle) throw std::runtime_error("openvla-rest: curl_easy_init failed");
  curl_->headers = curl_slist_append(nullptr, "Content-Type: application/json");
  curl_easy_setopt(curl_->handle, CURLOPT_URL, options_.url.c_str());
  curl_easy_setopt(curl_->handle, CURLOPT_HTTPHEADER, curl_->headers);
  curl_easy_setopt(curl_->handle, CURLOPT_ERRORBUFFER, curl_->error);
  curl_easy_setopt(curl_->handle, CURLOPT_NOSIGNAL, 1L);  // timeouts without SIGALRM: safe with threads
  curl_easy_setopt(curl_->handle, CURLOPT_WRITEFUNCTION, append_body);
}

OpenVlaRestPolicy::~OpenVlaRestPolicy() = default;

std::string OpenVlaRestPolicy::request_body(const PolicyInput& input) const {
  cv::Mat3b rgb = input.rgb_marked;
  const int s = options_.image_size;
  if (s > 0 && (rgb.cols != s || rgb.rows != s)) {
    cv::Mat3b resized;
    const bool shrinking = rgb.cols >= s && rgb.rows >= s;
    cv::resize(rgb, resized, cv::Size(s, s), 0, 0, shrinking ? cv::INTER_AREA : cv::INTER_LINEAR);
    rgb = resized;
  }
  json body = {{"image", json_numpy_from_rgb(rgb)}, {"instruction", input.instruction}};
  if (!input.unnorm_key.empty()) body["unnorm_key"] = input.unnorm_key;
  return body.dump();
}

PolicyOutput OpenVlaRestPolicy::predict(const PolicyInput& input, Clock::time_point deadline) {
  const std::string who = "openvla-rest: " + options_.url;
  if (input.rgb_marked.empty()) throw PolicyError(PolicyErrorCode::kInvalidArgument, "openvla-rest: no image");
  const std::string body = request_body(input);

  std::lock_guard<std::mutex> lock(mutex_);
  const Clock::time_point start = Clock::now();
  if (start >= deadline) throw PolicyError(PolicyErrorCode::kDeadlineExceeded, who + ": the deadline passed before the request");
  const auto remaining = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - start);
  const long timeout_ms = static_cast<long>(std::max<long long>(1, std::min(remaining, options_.timeout).count()));
  std::string reply;
  CURL* h = curl_->handle;
  curl_->error[0] = '\0';
  curl_easy_setopt(h, CURLOPT_POSTFIELDS, body.data());
  curl_easy_setopt(h, CURLOPT_POSTFIELDSIZE_LARGE, static_cast<curl_off_t>(body.size()));
  curl_easy_setopt(h, CURLOPT_WRITEDATA, &reply);
  curl_easy_setopt(h, CURLOPT_TIMEOUT_MS, timeout_ms);
  curl_easy_setopt(h, CURLOPT_CONNECTTIMEOUT_MS, std::min<long>(timeout_ms, static_cast<long>(options_.connect_timeout.count())));
  const CURLcode rc = curl_easy_perform(h);
  const double elapsed_ms = std::chrono::duration<double, std::milli>(Clock::now() - start).count();
  if (rc != CURLE_OK) {
    const std::string detail = curl_->error[0] ? curl_->error : curl_easy_strerror(rc);
    if (rc == CURLE_OPERATION_TIMEDOUT)
      throw PolicyError(PolicyErrorCode::kDeadlineExceeded,
                        who + ": no reply within " + std::to_string(timeout_ms) + " ms (" + detail +
                            "; a model's first call can take longer: raise --timeout-ms)");
    throw PolicyError(PolicyErrorCode::kUnavailable, who + ": cannot reach it (" + detail + "; is vla-scripts/deploy.py running there?)");
  }
  long status = 0;
  curl_easy_getinfo(h, CURLINFO_RESPONSE_CODE, &status);
  if (status != 200)
    throw PolicyError(PolicyErrorCode::kUnknown, who + " answered HTTP " + std::to_string(status) + ": " + excerpt(reply));

  json value;
  try {
    value = json::parse(reply);
    // deploy.py's double-encoded mode answers the json_numpy text as a JSON string.
    if (value.is_string() && value.get<std::string>() != "error") value = json::parse(value.get<std::string>());
  } catch (const json::parse_error&) {
    throw PolicyError(PolicyErrorCode::kUnknown, who + " answered something that is not JSON: " + excerpt(reply, 64));
  }
  if (value.is_string())
    throw PolicyError(PolicyErrorCode::kUnknown,
                      who + " answered \"error\": the OpenVLA server failed on this request (its log has the traceback; "
                            "the usual cause is an unnorm_key its model has no statistics for: " +
                            (input.unnorm_key.empty() ? std::string("none was sent") : "'" + input.unnorm_key + "' was sent") + ")");
  PolicyOutput out;
  out.inference_ms = elapsed_ms;
  std::vector<double> values;
  std::vector<std::size_t> shape;
  if (value.is_array()) {  // plain JSON numbers (a server without json_numpy's patch)
    for (const auto& v : value) {
      if (!v.is_number()) throw PolicyError(PolicyErrorCode::kUnknown, who + " answered an array with a non-number: " + excerpt(reply, 64));
      values.push_back(v.get<double>());
    }
    shape = {values.size()};
  } else {
    try {
      JsonNumpyArray a = json_numpy_decode(value);
      values = std::move(a.values);
      shape = std::move(a.shape);
    } catch (const std::invalid_argument& e) {
      throw PolicyError(PolicyErrorCode::kUnknown, who + " answered no json_numpy action: " + e.what());
    }
  }
  const bool single = shape.size() == 1 && shape[0] == kActionSize;
  const bool chunk = shape.size() == 2 && shape[1] == kActionSize && shape[0] >= 1;
  if (!single && !chunk) {
    std::string s;
    for (std::size_t d : shape) s += (s.empty() ? "" : ", ") + std::to_string(d);
    throw PolicyError(PolicyErrorCode::kUnknown, who + " answered an array of shape [" + s + "], expected [7] (or [N, 7])");
  }
  for (std::size_t k = 0; k < values.size() / kActionSize; ++k) {
    Action a{};
    std::copy(values.begin() + static_cast<long>(k * kActionSize), values.begin() + static_cast<long>((k + 1) * kActionSize), a.begin());
    if (k == 0) out.action = a;
    if (chunk) out.chunk.push_back(a);
  }
  finalize_output(who, out);
  return out;
}

}  // namespace spacevla::policy
