#include "lapose/tracker/igtl_server.h"

#include <gtest/gtest.h>
#include <igtlClientSocket.h>
#include <igtlMessageHeader.h>
#include <igtlTransformMessage.h>

#include <chrono>
#include <cstring>
#include <thread>

#include "lapose/util/error.h"

namespace lapose {
namespace {

// Waits until the server has accepted `n` clients (its accept loop polls).
bool WaitForClients(const IgtlServer& s, int n) {
  for (int i = 0; i < 100 && s.clients() != n; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  return s.clients() == n;
}

// Receives one TRANSFORM with OpenIGTLink's own client code.
bool ReceiveTransform(igtl::ClientSocket::Pointer sock, igtl::Matrix4x4& m, std::string* device) {
  igtl::MessageHeader::Pointer header = igtl::MessageHeader::New();
  header->InitPack();
  bool timeout = false;
  if (sock->Receive(header->GetPackPointer(), header->GetPackSize(), timeout) != header->GetPackSize()) return false;
  header->Unpack();
  if (std::strcmp(header->GetDeviceType(), "TRANSFORM") != 0) return false;
  igtl::TransformMessage::Pointer msg = igtl::TransformMessage::New();
  msg->SetMessageHeader(header);
  msg->AllocatePack();
  sock->Receive(msg->GetPackBodyPointer(), msg->GetPackBodySize(), timeout);
  if (!(msg->Unpack(1) & igtl::MessageHeader::UNPACK_BODY)) return false;  // CRC checked
  msg->GetMatrix(m);
  *device = msg->GetDeviceName();
  return true;
}

TEST(IgtlServer, StreamsTransformsToSeveralClientsAndSurvivesBadOnes) {
  IgtlServerOptions o;
  o.port = 0;  // any free port
  IgtlServer server(o);
  ASSERT_GT(server.port(), 0);
  igtl::ClientSocket::Pointer a = igtl::ClientSocket::New(), b = igtl::ClientSocket::New();
  ASSERT_EQ(a->ConnectToServer("127.0.0.1", server.port()), 0);
  ASSERT_EQ(b->ConnectToServer("127.0.0.1", server.port()), 0);
  // A third client sends garbage and vanishes.
  {
    igtl::ClientSocket::Pointer c = igtl::ClientSocket::New();
    ASSERT_EQ(c->ConnectToServer("127.0.0.1", server.port()), 0);
    ASSERT_TRUE(WaitForClients(server, 3));
    const char junk[] = "GET / HTTP/1.1\r\n\r\n\xff\xfe garbage";
    c->Send(junk, sizeof(junk));
    c->CloseSocket();
  }
  ASSERT_TRUE(WaitForClients(server, 2));
  const Eigen::Vector3d tip(12.5, -3.0, 95.0), axis = Eigen::Vector3d(0.2, -0.5, 0.84).normalized();
  server.SendPose(tip, axis, 1.25);
  for (auto sock : {a, b}) {
    igtl::Matrix4x4 m;
    std::string device;
    ASSERT_TRUE(ReceiveTransform(sock, m, &device));
    EXPECT_EQ(device, "lapose_tool");
    EXPECT_NEAR(m[0][3], 12.5, 1e-4);
    EXPECT_NEAR(m[1][3], -3.0, 1e-4);
    EXPECT_NEAR(m[2][3], 95.0, 1e-4);
    for (int r = 0; r < 3; ++r) EXPECT_NEAR(m[r][2], axis[r], 1e-6);  // tool z = the shaft axis
    EXPECT_NEAR(m[0][0] * m[0][2] + m[1][0] * m[1][2] + m[2][0] * m[2][2], 0.0, 1e-6);
  }
  // One client leaves; the other keeps receiving.
  a->CloseSocket();
  ASSERT_TRUE(WaitForClients(server, 1));
  server.SendPose(tip, axis, 1.3);
  igtl::Matrix4x4 m;
  std::string device;
  EXPECT_TRUE(ReceiveTransform(b, m, &device));
  EXPECT_EQ(server.messages_sent(), 2);
}

TEST(IgtlServer, RefusesBadAddressesAndBusyPorts) {
  IgtlServerOptions o;
  o.bind_address = "localhost:1";
  EXPECT_THROW(IgtlServer{o}, InputError);
  o = IgtlServerOptions();
  o.port = 0;
  IgtlServer first(o);
  o.port = first.port();
  EXPECT_THROW(IgtlServer{o}, InputError);
}

}  // namespace
}  // namespace lapose
