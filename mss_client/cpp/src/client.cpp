// The MSS C++ client, written from docs/protocol.md with the plain libzmq C API.
#include "mss/client.hpp"

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <random>
#include <sstream>
#include <utility>

#include <zmq.h>

namespace mss {

namespace detail {
struct Context {
  void* handle = zmq_ctx_new();
  Context() {
    if (handle == nullptr) throw TransportError(std::string("zmq_ctx_new: ") + zmq_strerror(zmq_errno()));
  }
  ~Context() { zmq_ctx_term(handle); }  // every socket is closed first: they hold this context
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;
};
}  // namespace detail

namespace {

using Clock = std::chrono::steady_clock;

[[noreturn]] void throw_zmq(const char* what) {
  throw TransportError(std::string(what) + ": " + zmq_strerror(zmq_errno()));
}

void* open_socket(detail::Context& context, int type) {
  void* socket = zmq_socket(context.handle, type);
  if (socket == nullptr) throw_zmq("zmq_socket");
  int linger_ms = 0;  // closing never waits for unsent messages
  zmq_setsockopt(socket, ZMQ_LINGER, &linger_ms, sizeof linger_ms);
  return socket;
}

// Waits up to `deadline` for a message; false on timeout. A signal does not end the wait early.
bool wait_readable(void* socket, Clock::time_point deadline) {
  for (;;) {
    auto remaining = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
    if (remaining <= 0) return false;
    zmq_pollitem_t item{socket, 0, ZMQ_POLLIN, 0};
    int rc = zmq_poll(&item, 1, static_cast<long>(remaining));
    if (rc > 0) return true;
    if (rc < 0 && zmq_errno() != EINTR) throw_zmq("zmq_poll");
  }
}

std::vector<Bytes> recv_multipart(void* socket) {
  std::vector<Bytes> frames;
  int more = 1;
  while (more) {
    zmq_msg_t msg;
    zmq_msg_init(&msg);
    if (zmq_msg_recv(&msg, socket, 0) < 0) {
      zmq_msg_close(&msg);
      throw_zmq("zmq_msg_recv");
    }
    auto* data = static_cast<const std::uint8_t*>(zmq_msg_data(&msg));
    frames.emplace_back(data, data + zmq_msg_size(&msg));
    more = zmq_msg_more(&msg);
    zmq_msg_close(&msg);
  }
  return frames;
}

Json parse_json(const Bytes& frame, const char* what) {
  Json value = Json::parse(frame.begin(), frame.end(), nullptr, /*allow_exceptions=*/false);
  if (value.is_discarded() || !value.is_object()) throw TransportError(std::string(what) + " is not a JSON object");
  return value;
}

std::string random_identity() {
  // Stable for the client's lifetime: the server recognises a resent request by identity + id.
  std::random_device device;
  std::uniform_int_distribution<int> nibble(0, 15);
  std::string identity = "mss-cpp-";
  for (int i = 0; i < 24; ++i) identity += "0123456789abcdef"[nibble(device)];
  return identity;
}

std::size_t dtype_size(const std::string& dtype) {
  if (dtype == "uint8") return 1;
  if (dtype == "uint32" || dtype == "float32") return 4;
  throw TransportError("unknown dtype '" + dtype + "'");
}

void write_file(const std::string& path, const std::string& head, const Bytes& data) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(head.data(), static_cast<std::streamsize>(head.size()));
  out.write(reinterpret_cast<const char*>(data.data()), static_cast<std::streamsize>(data.size()));
  out.close();
  if (!out) throw std::runtime_error("cannot write " + path);
}

}  // namespace

ServerError::ServerError(std::string code, std::string message, Json details)
    : std::runtime_error("[" + code + "] " + message),
      code_(std::move(code)),
      message_(std::move(message)),
      details_(std::move(details)) {}

Json CameraSpec::to_json() const {
  Json spec = {{"name", name},         {"type", type},         {"position_m", position_m}, {"pan_deg", pan_deg},
               {"tilt_deg", tilt_deg}, {"width_px", width_px}, {"height_px", height_px},   {"fps", fps},
               {"fov_deg", fov_deg},   {"encoding", encoding}, {"passes", passes},         {"streaming", streaming}};
  if (look_at_m) spec["look_at_m"] = *look_at_m;
  if (parent) spec["parent"] = *parent;
  if (mount) spec["mount"] = *mount;
  spec.update(extra);
  return spec;
}

bool Frame::has(const std::string& pass) const {
  return std::any_of(parts.begin(), parts.end(), [&](const Part& p) { return p.name == pass; });
}

const Part& Frame::part(const std::string& pass) const {
  for (const Part& p : parts)
    if (p.name == pass) return p;
  throw std::out_of_range("frame " + camera + "#" + std::to_string(seq) + " has no '" + pass + "' pass");
}

Frame decode_frame(const Json& header, std::vector<Bytes> parts) {
  Frame frame;
  try {
    frame.camera = header.at("camera").get<std::string>();
    frame.seq = header.at("seq").get<std::int64_t>();
    frame.tick = header.at("tick").get<std::int64_t>();
    frame.sim_time_s = header.at("sim_time_s").get<double>();
    frame.width_px = header.at("width_px").get<int>();
    frame.height_px = header.at("height_px").get<int>();
    const Json& passes = header.at("passes");
    if (passes.size() != parts.size())
      throw TransportError("frame " + frame.camera + "#" + std::to_string(frame.seq) + ": " + std::to_string(parts.size()) +
                           " parts for " + std::to_string(passes.size()) + " passes");
    for (std::size_t i = 0; i < parts.size(); ++i) {
      const Json& info = passes[i];
      Part part{info.at("name").get<std::string>(), info.at("encoding").get<std::string>(),
                info.at("dtype").get<std::string>(), info.at("shape").get<std::vector<std::int64_t>>(), std::move(parts[i])};
      auto nbytes = info.at("nbytes").get<std::size_t>();
      if (part.data.size() != nbytes)
        throw TransportError(part.name + ": " + std::to_string(part.data.size()) + " bytes, header says " + std::to_string(nbytes));
      if (part.encoding == "raw") {
        std::size_t expected = dtype_size(part.dtype);
        for (auto n : part.shape) expected *= static_cast<std::size_t>(n);
        if (expected != nbytes) throw TransportError(part.name + ": shape × dtype is " + std::to_string(expected) + " bytes, not " + std::to_string(nbytes));
      }
      frame.parts.push_back(std::move(part));
    }
  } catch (const Json::exception& exc) {  // a missing or mistyped header field
    throw TransportError(std::string("bad frame header: ") + exc.what());
  }
  frame.header = header;  // unknown fields are kept, never an error
  return frame;
}

void save_part(const Part& part, const std::string& path) {
  if (part.encoding == "jpeg" || part.encoding == "png") return write_file(path, "", part.data);
  const auto& s = part.shape;
  if (part.encoding == "raw" && part.dtype == "uint8") {
    if (s.size() == 3 && s[2] == 3) return write_file(path, "P6\n" + std::to_string(s[1]) + " " + std::to_string(s[0]) + "\n255\n", part.data);
    if (s.size() == 2) return write_file(path, "P5\n" + std::to_string(s[1]) + " " + std::to_string(s[0]) + "\n255\n", part.data);
  }
  throw std::invalid_argument("cannot save the " + part.encoding + " " + part.dtype + " part '" + part.name + "' as PPM/PGM");
}

std::string file_extension(const Part& part) {
  if (part.encoding == "jpeg") return ".jpg";
  if (part.encoding == "png") return ".png";
  return part.shape.size() == 3 ? ".ppm" : ".pgm";
}

std::string substitute_host(const std::string& publish_endpoint, const std::string& control_endpoint) {
  const std::string tcp = "tcp://";
  if (publish_endpoint.rfind(tcp, 0) != 0 || control_endpoint.rfind(tcp, 0) != 0) return publish_endpoint;
  std::string host = control_endpoint.substr(tcp.size(), control_endpoint.rfind(':') - tcp.size());
  return tcp + host + publish_endpoint.substr(publish_endpoint.rfind(':'));
}

// -- Subscriber -------------------------------------------------------------------------------

Subscriber::Subscriber(std::shared_ptr<detail::Context> context, const std::string& endpoint,
                       const std::vector<std::string>& cameras)
    : context_(std::move(context)), socket_(open_socket(*context_, ZMQ_SUB)) {
  int hwm = 256;  // frames queued before the oldest are dropped (seen as a gap in seq)
  zmq_setsockopt(socket_, ZMQ_RCVHWM, &hwm, sizeof hwm);
  std::vector<std::string> topics{"server/"};
  for (const auto& camera : cameras) topics.push_back("frame/" + camera + "/");  // the slash: 'a' never matches 'ab'
  for (const auto& topic : topics) zmq_setsockopt(socket_, ZMQ_SUBSCRIBE, topic.data(), topic.size());
  if (zmq_connect(socket_, endpoint.c_str()) != 0) {
    zmq_close(socket_);
    throw_zmq(("zmq_connect " + endpoint).c_str());
  }
}

Subscriber::~Subscriber() {
  if (socket_ != nullptr) zmq_close(socket_);
}

Subscriber::Subscriber(Subscriber&& other) noexcept
    : context_(std::move(other.context_)), socket_(std::exchange(other.socket_, nullptr)), server_gone_(other.server_gone_) {}

Subscriber& Subscriber::operator=(Subscriber&& other) noexcept {
  std::swap(context_, other.context_);
  std::swap(socket_, other.socket_);
  std::swap(server_gone_, other.server_gone_);
  return *this;
}

std::optional<Frame> Subscriber::recv(double timeout_s) {
  auto deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(timeout_s));
  while (!server_gone_ && wait_readable(socket_, deadline)) {
    std::vector<Bytes> message = recv_multipart(socket_);
    if (message.size() < 2) throw TransportError("a broadcast message with fewer than two frames");
    std::string topic(message[0].begin(), message[0].end());
    Json body = parse_json(message[1], topic == "server/" ? "a server notice" : "a frame header");
    if (topic == "server/") {
      server_gone_ = body.value("type", "") == "server_goodbye";
      continue;
    }
    return decode_frame(body, std::vector<Bytes>(std::make_move_iterator(message.begin() + 2), std::make_move_iterator(message.end())));
  }
  return std::nullopt;
}

// -- Client -----------------------------------------------------------------------------------

Client::Client(std::string endpoint, Options options)
    : endpoint_(std::move(endpoint)), identity_(random_identity()), options_(std::move(options)),
      context_(std::make_shared<detail::Context>()) {
  connect();
  try {
    hello_ = call({{"type", "hello"}, {"client_name", options_.client_name}});
    publish_endpoint_ = substitute_host(hello_.at("publish_endpoint").get<std::string>(), endpoint_);
  } catch (...) {
    close_socket();  // the context cannot terminate while a socket is open
    throw;
  }
}

Client::~Client() {
  goodbye();
  close_socket();
}

void Client::connect() {
  socket_ = open_socket(*context_, ZMQ_DEALER);
  zmq_setsockopt(socket_, ZMQ_ROUTING_ID, identity_.data(), identity_.size());  // the same on every reconnect
  if (zmq_connect(socket_, endpoint_.c_str()) != 0) {
    close_socket();
    throw_zmq(("zmq_connect " + endpoint_).c_str());
  }
}

void Client::close_socket() {
  if (socket_ != nullptr) zmq_close(std::exchange(socket_, nullptr));
}

Json Client::call(Json request, std::vector<Bytes>* parts, double timeout_s) {
  const std::int64_t id = next_id_++;
  request["id"] = id;
  request["v"] = kProtocolVersion;
  const std::string payload = request.dump();
  const std::string type = request.value("type", "?");
  if (timeout_s < 0) timeout_s = options_.timeout_s;
  const auto timeout = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(timeout_s));
  for (int attempt = 0; attempt <= options_.retries; ++attempt) {
    if (socket_ == nullptr) connect();
    if (zmq_send(socket_, payload.data(), payload.size(), 0) < 0) throw_zmq("zmq_send");
    const auto deadline = Clock::now() + timeout;
    while (wait_readable(socket_, deadline)) {
      std::vector<Bytes> frames = recv_multipart(socket_);
      Json reply = parse_json(frames.at(0), "a reply");
      const Json& reply_id = reply.value("id", Json());
      if (!reply_id.is_number_integer() || reply_id.get<std::int64_t>() != id) {
        if (reply_id.is_null() && reply.value("type", "") == "error")  // the server could not read our request
          throw ServerError(reply.value("code", "internal"), reply.value("message", ""), reply.value("details", Json::array()));
        continue;  // a late answer to an earlier, abandoned try
      }
      if (reply.value("type", "") == "error")
        throw ServerError(reply.value("code", "internal"), reply.value("message", ""), reply.value("details", Json::array()));
      if (parts != nullptr) parts->assign(std::make_move_iterator(frames.begin() + 1), std::make_move_iterator(frames.end()));
      return reply;
    }
    close_socket();  // Lazy Pirate: a fresh connection with the same identity, then resend
    connect();
  }
  std::ostringstream what;
  what << "no reply from " << endpoint_ << " to " << type << " after " << options_.retries + 1 << " tries of " << timeout_s << " s";
  throw TransportError(what.str());
}

Json Client::create_camera(const CameraSpec& spec) {
  Json reply = call({{"type", "create_camera"}, {"camera", spec.to_json()}});
  last_notes_ = reply.value("notes", std::vector<std::string>{});
  return reply.at("camera");
}

Json Client::set_camera(const std::string& name, const Json& changes) {
  Json reply = call({{"type", "set_camera"}, {"name", name}, {"changes", changes}});
  last_notes_ = reply.value("notes", std::vector<std::string>{});
  return reply.at("camera");
}

Json Client::get_camera(const std::string& name) { return call({{"type", "get_camera"}, {"name", name}}).at("camera"); }

Json Client::list_cameras() { return call({{"type", "list_cameras"}}).at("cameras"); }

void Client::delete_camera(const std::string& name) { call({{"type", "delete_camera"}, {"name", name}}); }

Json Client::get_status() { return call({{"type", "get_status"}}); }

Frame Client::get_frame(const std::string& name, std::optional<std::int64_t> seq) {
  std::vector<Bytes> parts;
  Json request = {{"type", "get_frame"}, {"name", name}, {"seq", seq ? Json(*seq) : Json()}};
  Json reply = call(std::move(request), &parts);
  return decode_frame(reply.at("header"), std::move(parts));
}

Subscriber Client::subscribe(const std::vector<std::string>& cameras) {
  return Subscriber(context_, publish_endpoint_, cameras);
}

void Client::goodbye() {
  if (said_goodbye_ || socket_ == nullptr) return;
  said_goodbye_ = true;
  try {
    call({{"type", "goodbye"}}, nullptr, std::min(options_.timeout_s, 2.0));
  } catch (const std::exception&) {
    // leaving anyway: a server that does not answer a goodbye has nothing left to tell us
  }
}

}  // namespace mss
