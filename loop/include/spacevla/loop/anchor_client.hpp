// A small synchronous AnchorService client, over gRPC or in process: every gRPC call carries a deadline
// and the optional bearer token, and a failed call throws RpcError with the method, status code and
// the server's message.
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <memory>
#include <stdexcept>
#include <string>

#include "spacevla/anchor_server/engine.hpp"
#include "spacevla/v1/anchor.grpc.pb.h"

namespace spacevla::loop {

class RpcError : public std::runtime_error {
 public:
  RpcError(const std::string& method, const grpc::Status& status)
      : std::runtime_error(method + " failed: " + code_name(status.error_code()) + ": " + status.error_message()),
        code(status.error_code()) {}
  static std::string code_name(grpc::StatusCode code);
  grpc::StatusCode code;
};

class AnchorClient {
 public:
  // Over gRPC, with `deadline` on every call and the bearer token when given.
  AnchorClient(const std::string& address, std::string token = {},
               std::chrono::milliseconds deadline = std::chrono::seconds(10));
  // In process: every call goes straight to `engine` (the same validation and answers, no transport).
  // The demo and collect use it for the anchor server they run themselves: over loopback gRPC the
  // marking step cost ~30x the masks themselves (bench/bench_loop_marks). `engine` must outlive this.
  explicit AnchorClient(anchor_server::AnchorEngine& engine) : engine_(&engine) {}

  // Calls stub method `fn` (or, in process, the engine's method of the same name); throws RpcError
  // on failure. `deadline` > 0 replaces the client's for this call (the episode runner's per-call
  // mark deadline); in process there is no transport to wait on and it does not apply.
  template <typename Request, typename Response, typename Fn>
  Response call(const char* method, Fn fn, const Request& req, std::chrono::milliseconds deadline = {}) {
    Response resp;
    grpc::Status status;
    if (engine_ != nullptr) {
      status = invoke(*engine_, req, &resp);
    } else {
      grpc::ClientContext context;
      prepare(&context, deadline);
      status = (stub_.get()->*fn)(&context, req, &resp);
    }
    if (!status.ok()) throw RpcError(method, status);
    return resp;
  }
  // The deadline (`deadline` > 0, else the client's) and the bearer token.
  void prepare(grpc::ClientContext* context, std::chrono::milliseconds deadline = {}) const;
  bool in_process() const { return engine_ != nullptr; }

 private:
  // The engine method for each request type (the RPCs and the engine share names and signatures).
#define SPACEVLA_INVOKE(Method, Request, Response)                                                       \
  static grpc::Status invoke(anchor_server::AnchorEngine& e, const v1::Request& r, v1::Response* out) { \
    return e.Method(r, out);                                                                             \
  }
  SPACEVLA_INVOKE(CreateScene, CreateSceneRequest, Scene)
  SPACEVLA_INVOKE(GetScene, GetSceneRequest, Scene)
  SPACEVLA_INVOKE(ListScenes, ListScenesRequest, ListScenesResponse)
  SPACEVLA_INVOKE(DeleteScene, DeleteSceneRequest, DeleteSceneResponse)
  SPACEVLA_INVOKE(AddObject, AddObjectRequest, Scene)
  SPACEVLA_INVOKE(SetObjectPoses, SetObjectPosesRequest, Scene)
  SPACEVLA_INVOKE(SetStage, SetStageRequest, Scene)
  SPACEVLA_INVOKE(CreateAnchor, CreateAnchorRequest, Anchor)
  SPACEVLA_INVOKE(GetAnchor, GetAnchorRequest, Anchor)
  SPACEVLA_INVOKE(ListAnchors, ListAnchorsRequest, ListAnchorsResponse)
  SPACEVLA_INVOKE(UpdateAnchor, UpdateAnchorRequest, Anchor)
  SPACEVLA_INVOKE(DeleteAnchor, DeleteAnchorRequest, DeleteAnchorResponse)
  SPACEVLA_INVOKE(Raycast, RaycastRequest, RaycastResponse)
  SPACEVLA_INVOKE(RenderMasks, RenderMasksRequest, RenderMasksResponse)
#undef SPACEVLA_INVOKE

  anchor_server::AnchorEngine* engine_ = nullptr;  // set: in process
  std::unique_ptr<v1::AnchorService::Stub> stub_;
  std::string token_;
  std::chrono::milliseconds deadline_{0};
};

}  // namespace spacevla::loop
