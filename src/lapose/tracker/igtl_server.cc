#include "lapose/tracker/igtl_server.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <igtlTransformMessage.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>

#include "lapose/util/error.h"

namespace lapose {

void IgtlServerOptions::Check() const {
  if (port < 0 || port > 65535) throw InputError("--igtl-port must be in 0..65535");
  in_addr a{};
  if (inet_pton(AF_INET, bind_address.c_str(), &a) != 1)
    throw InputError("--igtl-bind '" + bind_address + "': not an IPv4 address (127.0.0.1 = this machine only, "
                     "0.0.0.0 = every interface)");
  if (device_name.empty() || device_name.size() > 20) throw InputError("--igtl-device: 1 to 20 characters");
}

Eigen::Matrix4d CamFromTool(const Eigen::Vector3d& tip, const Eigen::Vector3d& axis_in) {
  const Eigen::Vector3d z = axis_in.normalized();
  Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ());
  // Looking straight along the camera axis, axis × z vanishes: any x
  // perpendicular to z will do (the roll is not observable anyway).
  if (x.norm() < 1e-9) x = Eigen::Vector3d::UnitX();
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.block<3, 1>(0, 0) = x;
  m.block<3, 1>(0, 1) = y;
  m.block<3, 1>(0, 2) = z;
  m.block<3, 1>(0, 3) = tip;
  return m;
}

IgtlServer::IgtlServer(const IgtlServerOptions& o) : o_(o) {
  o.Check();
  listen_fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
  if (listen_fd_ < 0) throw InputError(std::string("OpenIGTLink: socket(): ") + std::strerror(errno));
  int one = 1;
  ::setsockopt(listen_fd_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(o.port));
  inet_pton(AF_INET, o.bind_address.c_str(), &addr.sin_addr);
  if (::bind(listen_fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0 || ::listen(listen_fd_, 8) != 0) {
    const std::string why = std::strerror(errno);
    ::close(listen_fd_);
    throw InputError("OpenIGTLink: cannot listen on " + o.bind_address + ":" + std::to_string(o.port) + ": " + why +
                     " (is another server on that port? choose one with --igtl-port)");
  }
  socklen_t len = sizeof(addr);
  ::getsockname(listen_fd_, reinterpret_cast<sockaddr*>(&addr), &len);
  port_ = ntohs(addr.sin_port);
  accept_thread_ = std::thread([this] { AcceptLoop(); });
}

IgtlServer::~IgtlServer() {
  stop_ = true;
  if (accept_thread_.joinable()) accept_thread_.join();
  std::lock_guard<std::mutex> lock(mu_);
  for (int fd : client_fds_) ::close(fd);
  ::close(listen_fd_);
}

void IgtlServer::AcceptLoop() {
  while (!stop_) {
    std::vector<pollfd> fds{{listen_fd_, POLLIN, 0}};
    {
      std::lock_guard<std::mutex> lock(mu_);
      for (int fd : client_fds_) fds.push_back({fd, POLLIN, 0});
    }
    if (::poll(fds.data(), fds.size(), 100) <= 0) continue;
    if (fds[0].revents & POLLIN) {
      const int c = ::accept(listen_fd_, nullptr, nullptr);
      if (c >= 0) {
        ::fcntl(c, F_SETFL, ::fcntl(c, F_GETFL) | O_NONBLOCK);
        std::lock_guard<std::mutex> lock(mu_);
        client_fds_.push_back(c);
      }
    }
    // Whatever a client sends is drained and ignored; a closed or broken
    // connection is dropped.
    for (size_t i = 1; i < fds.size(); ++i) {
      if (!(fds[i].revents & (POLLIN | POLLHUP | POLLERR))) continue;
      char buf[4096];
      const ssize_t n = ::recv(fds[i].fd, buf, sizeof(buf), MSG_DONTWAIT);
      if (n == 0 || (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK)) {
        std::lock_guard<std::mutex> lock(mu_);
        auto it = std::find(client_fds_.begin(), client_fds_.end(), fds[i].fd);
        if (it != client_fds_.end()) {
          ::close(*it);
          client_fds_.erase(it);
        }
      }
    }
  }
}

int IgtlServer::clients() const {
  std::lock_guard<std::mutex> lock(mu_);
  return static_cast<int>(client_fds_.size());
}

void IgtlServer::SendPose(const Eigen::Vector3d& tip, const Eigen::Vector3d& axis, double timestamp_s) {
  const Eigen::Matrix4d m = CamFromTool(tip, axis);
  igtl::Matrix4x4 mat;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) mat[r][c] = static_cast<float>(m(r, c));
  igtl::TransformMessage::Pointer msg = igtl::TransformMessage::New();
  msg->SetDeviceName(o_.device_name.c_str());
  msg->SetMatrix(mat);
  igtl::TimeStamp::Pointer ts = igtl::TimeStamp::New();
  ts->SetTime(timestamp_s);
  msg->SetTimeStamp(ts);
  msg->Pack();
  const char* data = static_cast<const char*>(msg->GetPackPointer());
  const size_t size = msg->GetPackSize();
  std::lock_guard<std::mutex> lock(mu_);
  for (auto it = client_fds_.begin(); it != client_fds_.end();) {
    // A client that cannot take a whole message now (slow, or gone) is
    // dropped rather than allowed to stall the tracker.
    const ssize_t n = ::send(*it, data, size, MSG_NOSIGNAL | MSG_DONTWAIT);
    if (n != static_cast<ssize_t>(size)) {
      ::close(*it);
      it = client_fds_.erase(it);
    } else {
      ++it;
    }
  }
  ++sent_;
}

}  // namespace lapose
