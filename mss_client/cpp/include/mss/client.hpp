// A thin C++ client for the MSS protocol, version 1 (docs/protocol.md).
//
//   mss::Client client("tcp://127.0.0.1:5555");            // hello
//   mss::Subscriber frames = client.subscribe({"cam1"});    // frame/cam1/
//   mss::CameraSpec spec;  spec.name = "cam1";  spec.passes = {"rgb", "semantic"};
//   client.create_camera(spec);
//   if (auto frame = frames.recv(5.0)) mss::save_part(frame->part("rgb"), "rgb.ppm");
//
// Control requests follow the "Lazy Pirate" pattern: wait for the reply with a timeout; on
// silence close the DEALER socket, reconnect with the same identity and resend the same
// request (the server answers a resent id with the answer it already gave), a bounded number
// of times, then throw TransportError. Error replies throw ServerError (code, message, details).
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace mss {

using Json = nlohmann::json;
using Bytes = std::vector<std::uint8_t>;

inline constexpr int kProtocolVersion = 1;

// The server answered with an `error` reply; nothing changed on the server.
class ServerError : public std::runtime_error {
 public:
  ServerError(std::string code, std::string message, Json details);
  const std::string& code() const { return code_; }        // e.g. "bad_request", "not_found"
  const std::string& message() const { return message_; }
  const Json& details() const { return details_; }          // bad_request: one entry per invalid field

 private:
  std::string code_, message_;
  Json details_;
};

// No answer (server down, unreachable or too slow), or a message that breaks the protocol.
class TransportError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// What `create_camera` sends (the protocol's CameraSpec). Fields left unset take the
// server's defaults; `extra` is merged in last for any other CameraSpec field (ptz, ...).
struct CameraSpec {
  std::string name;
  std::string type = "fixed";  // fixed | mobile | ptz
  std::array<double, 3> position_m{0.0, 0.0, 0.0};
  double pan_deg = 0.0, tilt_deg = 0.0;
  std::optional<std::array<double, 3>> look_at_m;  // aims the camera instead of pan/tilt
  std::optional<std::string> parent, mount;         // ride an entity
  int width_px = 640, height_px = 480;
  double fps = 10.0, fov_deg = 60.0;
  std::string encoding = "raw";  // raw | jpeg | png
  std::vector<std::string> passes{"rgb"};  // rgb, semantic, instance, depth
  bool streaming = true;
  Json extra = Json::object();

  Json to_json() const;
};

// One binary part of a frame, as described by the header's `passes` entry.
struct Part {
  std::string name;      // rgb | semantic | instance | depth
  std::string encoding;  // raw | jpeg | png
  std::string dtype;     // uint8 | uint32 | float32 (raw parts: little-endian, C order)
  std::vector<std::int64_t> shape;
  Bytes data;  // raw: the array; jpeg/png: the encoded file
};

struct Frame {
  Json header;  // the whole FrameHeader (K, world_from_camera, entities, fields added later ...)
  std::string camera;
  std::int64_t seq = 0, tick = 0;
  double sim_time_s = 0.0;
  int width_px = 0, height_px = 0;
  std::vector<Part> parts;

  bool has(const std::string& pass) const;
  const Part& part(const std::string& pass) const;  // throws std::out_of_range
};

// Builds a Frame from a header and its binary parts, checking sizes against the header.
Frame decode_frame(const Json& header, std::vector<Bytes> parts);

// Writes a part to a file: raw uint8 H×W×3 as binary PPM (P6), raw uint8 H×W as PGM (P5),
// jpeg/png as the encoded file. Other raw parts (uint32, float32) throw std::invalid_argument.
void save_part(const Part& part, const std::string& path);
// The file name extension save_part's output should have: ".ppm", ".pgm", ".png" or ".jpg".
std::string file_extension(const Part& part);

struct Options {
  double timeout_s = 5.0;  // per try
  int retries = 3;         // resends after the first try
  std::string client_name = "mss-cpp";
};

namespace detail {
struct Context;  // a zmq context shared by the client and its subscribers
}

// Frames of some cameras, as they are broadcast. A gap in `seq` is a lost frame.
class Subscriber {
 public:
  Subscriber(std::shared_ptr<detail::Context> context, const std::string& endpoint,
             const std::vector<std::string>& cameras);
  ~Subscriber();
  Subscriber(Subscriber&& other) noexcept;
  Subscriber& operator=(Subscriber&& other) noexcept;
  Subscriber(const Subscriber&) = delete;
  Subscriber& operator=(const Subscriber&) = delete;

  // The next frame, or nullopt after timeout_s or once the server said `server_goodbye`.
  std::optional<Frame> recv(double timeout_s);
  bool server_gone() const { return server_gone_; }

 private:
  std::shared_ptr<detail::Context> context_;
  void* socket_ = nullptr;
  bool server_gone_ = false;
};

class Client {
 public:
  // Connects and says hello (throws TransportError if the server stays silent).
  explicit Client(std::string endpoint, Options options = {});
  ~Client();  // goodbye (the server deletes this client's cameras), then close
  Client(const Client&) = delete;
  Client& operator=(const Client&) = delete;

  // One request: fills in `id` and `v`, returns the reply (the binary parts that follow a
  // frame_reply go to *parts). timeout_s < 0: the client's per-try timeout.
  Json call(Json request, std::vector<Bytes>* parts = nullptr, double timeout_s = -1.0);

  const Json& server() const { return hello_; }  // the hello_reply: scene, classes, cameras ...
  const std::string& publish_endpoint() const { return publish_endpoint_; }

  Json create_camera(const CameraSpec& spec);               // the new CameraInfo
  Json set_camera(const std::string& name, const Json& changes);  // CameraInfo after the change
  Json get_camera(const std::string& name);
  Json list_cameras();
  void delete_camera(const std::string& name);
  Json get_status();
  Frame get_frame(const std::string& name, std::optional<std::int64_t> seq = std::nullopt);
  const std::vector<std::string>& last_notes() const { return last_notes_; }  // adjustments the server made
  Subscriber subscribe(const std::vector<std::string>& cameras);
  void goodbye();  // idempotent; the destructor calls it

 private:
  void connect();
  void close_socket();

  std::string endpoint_, identity_, publish_endpoint_;
  Options options_;
  std::shared_ptr<detail::Context> context_;
  void* socket_ = nullptr;
  std::int64_t next_id_ = 1;
  Json hello_;
  std::vector<std::string> last_notes_;
  bool said_goodbye_ = false;
};

// tcp://host:port of the publisher, reached on the host the control endpoint names (the
// server may announce a wildcard bind by its own host name).
std::string substitute_host(const std::string& publish_endpoint, const std::string& control_endpoint);

}  // namespace mss
