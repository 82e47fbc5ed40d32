// SimService over gRPC: a thin adapter over one Simulator (simulator.hpp). One episode at a time per
// server, shared by its clients (calls are serialised). Bad requests get INVALID_ARGUMENT naming the
// field; Step or GetObservation before the first Reset get FAILED_PRECONDITION.
#pragma once

#include <grpcpp/grpcpp.h>

#include <mutex>

#include "spacevla/sim_backend/simulator.hpp"
#include "spacevla/v1/sim.grpc.pb.h"

namespace spacevla::sim_backend {

// Fills `out` from the simulator's current observation (RGB8 raw; depth and segmentation when the
// episode asked for them).
void to_proto(const Simulator& sim, v1::Observation* out);

class SimServiceImpl final : public v1::SimService::Service {
 public:
  // `max_message_bytes`: the server's send limit; Reset refuses an image size whose observations
  // could not be sent under it.
  explicit SimServiceImpl(Simulator& sim, size_t max_message_bytes = kDefaultMaxMessageBytes)
      : sim_(sim), max_message_bytes_(max_message_bytes) {}
  static constexpr size_t kDefaultMaxMessageBytes = 64u << 20;
  grpc::Status Reset(grpc::ServerContext*, const v1::ResetRequest*, v1::Observation*) override;
  grpc::Status Step(grpc::ServerContext*, const v1::StepRequest*, v1::Observation*) override;
  grpc::Status GetObservation(grpc::ServerContext*, const v1::GetObservationRequest*, v1::Observation*) override;

 private:
  Simulator& sim_;
  const size_t max_message_bytes_;
  std::mutex mutex_;
};

}  // namespace spacevla::sim_backend
