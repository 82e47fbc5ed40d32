// sim_server: serves spacevla.v1.SimService (one MuJoCo UR3 tabletop episode at a time) over gRPC.
#include <CLI/CLI.hpp>

#include <iostream>
#include <thread>

#include "spacevla/sim_backend/sim_service.hpp"
#include "spacevla/wire/stop_signals.hpp"

int main(int argc, char** argv) {
  using namespace spacevla::sim_backend;
  std::string listen = "127.0.0.1:50052";
  SimOptions options;
  CLI::App app{"SpaceVLA simulator server: a MuJoCo 2.2 UR3 tabletop behind spacevla.v1.SimService\n"
               "(Reset / Step with 7-DoF incremental actions / GetObservation), rendered headless."};
  app.add_option("--listen", listen, "host:port to listen on (port 0 picks a free one)")->capture_default_str();
  app.add_option("--assets", options.assets_dir, "asset folder")->capture_default_str();
  app.add_option("--gl", options.gl_backend, "GL backend: auto, egl or osmesa ($SPACEVLA_GL overrides)")
      ->capture_default_str();
  app.add_flag("--shadows", options.shadows, "render shadows (several times slower on CPU)");
  CLI11_PARSE(app, argc, argv);

  const spacevla::wire::StopSignals stop_signals;  // before any thread starts
  try {
    Simulator sim(options);
    SimServiceImpl service(sim, SimServiceImpl::kDefaultMaxMessageBytes);
    grpc::ServerBuilder builder;
    int port = 0;
    builder.AddListeningPort(listen, grpc::InsecureServerCredentials(), &port);
    builder.RegisterService(&service);
    builder.SetMaxSendMessageSize(static_cast<int>(SimServiceImpl::kDefaultMaxMessageBytes));
    builder.AddChannelArgument("grpc.http2.max_frame_size", 1 << 20);
    std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
    if (!server || port == 0) throw std::runtime_error("cannot listen on '" + listen + "'");
    std::cout << "sim_server listening on port " << port << std::endl;
    std::thread stopper([&] {
      stop_signals.wait();
      server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
    });
    server->Wait();
    stopper.join();
  } catch (const std::exception& e) {
    std::cerr << "sim_server: " << e.what() << std::endl;
    return 1;
  }
  return 0;
}
