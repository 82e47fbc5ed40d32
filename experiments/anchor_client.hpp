// A small synchronous AnchorService client: every call carries a deadline and the optional bearer
// token, and a failed call throws RpcError with the method, status code and the server's message.
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <memory>
#include <stdexcept>
#include <string>

#include "spacevla/v1/anchor.grpc.pb.h"

namespace spacevla::experiments {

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
  AnchorClient(const std::string& address, std::string token = {},
               std::chrono::milliseconds deadline = std::chrono::seconds(10));
  // Calls stub method `fn` with a fresh context; throws RpcError on failure.
  template <typename Request, typename Response, typename Fn>
  Response call(const char* method, Fn fn, const Request& req) {
    grpc::ClientContext context;
    prepare(&context);
    Response resp;
    const grpc::Status status = (stub_.get()->*fn)(&context, req, &resp);
    if (!status.ok()) throw RpcError(method, status);
    return resp;
  }
  v1::AnchorService::Stub& stub() { return *stub_; }
  void prepare(grpc::ClientContext* context) const;

 private:
  std::unique_ptr<v1::AnchorService::Stub> stub_;
  std::string token_;
  std::chrono::milliseconds deadline_;
};

}  // namespace spacevla::experiments
