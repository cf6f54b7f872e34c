// Live streaming of the tool pose over OpenIGTLink (the protocol of 3D Slicer
// and PLUS) as TRANSFORM messages, to any number of clients.
//
// The messages are packed by the OpenIGTLink library; the listening socket is
// our own, because igtl::ServerSocket (1.11, Debian 12) always binds every
// interface and a tracker should not expose itself to the network unless
// told to. Clients that vanish are dropped on the next send; whatever
// clients send is read and ignored (lapose only streams).
#pragma once

#include <Eigen/Core>
#include <atomic>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace lapose {

struct IgtlServerOptions {
  int port = 18944;                   // OpenIGTLink's registered port
  std::string bind_address = "127.0.0.1";
  std::string device_name = "lapose_tool";
  void Check() const;
};

class IgtlServer {
 public:
  // Listens at once; throws InputError when the address or port is unusable.
  explicit IgtlServer(const IgtlServerOptions& options);
  ~IgtlServer();
  IgtlServer(const IgtlServer&) = delete;
  IgtlServer& operator=(const IgtlServer&) = delete;
  // tool frame (conventions.md): origin at the tip, z along the axis,
  // x = normalize(axis × camera z); mm. `timestamp_s`: capture time.
  void SendPose(const Eigen::Vector3d& tip_in_cam_mm, const Eigen::Vector3d& axis_in_cam, double timestamp_s);
  int port() const { return port_; }  // the bound port (useful with port 0)
  int clients() const;
  int64_t messages_sent() const { return sent_; }

 private:
  void AcceptLoop();
  IgtlServerOptions o_;
  int listen_fd_ = -1, port_ = 0;
  std::atomic<bool> stop_{false};
  std::thread accept_thread_;
  mutable std::mutex mu_;
  std::vector<int> client_fds_;
  std::atomic<int64_t> sent_{0};
};

// cam_from_tool as a 4x4 matrix (row-major), as streamed.
Eigen::Matrix4d CamFromTool(const Eigen::Vector3d& tip_in_cam_mm, const Eigen::Vector3d& axis_in_cam);

}  // namespace lapose
