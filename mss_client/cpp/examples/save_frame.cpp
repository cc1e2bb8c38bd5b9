// mss_save_frame: create a camera, receive one frame of rgb + semantic, save it, delete the camera.
//
//   mss_save_frame --connect tcp://127.0.0.1:5555 --camera cpp_cam --width 32 --height 24 --out DIR
//
// Writes DIR/frame.ppm (rgb) and DIR/semantic.pgm (class ids) and prints one line (with
// --encoding png or jpeg: frame.png / frame.jpg and semantic.png, the files as the server sent them):
//   camera=cpp_cam seq=0 tick=4 sim_time_s=0.4 size=32x24
// Exit code 0 on success, 1 on a server error (its code is printed) or no frame, 2 on bad arguments.
#include <array>
#include <exception>
#include <filesystem>
#include <iostream>
#include <optional>
#include <sstream>
#include <string>
#include <utility>

#include "mss/client.hpp"

namespace {

constexpr const char* kUsage =
    "usage: mss_save_frame --out DIR [--connect ENDPOINT] [--camera NAME] [--width PX] [--height PX]\n"
    "                      [--position X,Y,Z] [--look-at X,Y,Z] [--encoding raw|png|jpeg] [--timeout S]\n";

std::array<double, 3> parse_vec3(const std::string& text) {
  std::array<double, 3> v{};
  std::istringstream in(text);
  char comma1 = 0, comma2 = 0;
  if (!(in >> v[0] >> comma1 >> v[1] >> comma2 >> v[2]) || comma1 != ',' || comma2 != ',' || !in.eof())
    throw std::invalid_argument("expected X,Y,Z, got '" + text + "'");
  return v;
}

}  // namespace

int main(int argc, char** argv) {
  std::string endpoint = "tcp://127.0.0.1:5555", camera = "cpp_cam", out_dir;
  mss::CameraSpec spec;
  spec.width_px = 32;
  spec.height_px = 24;
  spec.position_m = {-20.0, -12.0, 5.0};  // a view over the test scene
  spec.look_at_m = std::array<double, 3>{0.0, 0.0, 1.0};
  spec.passes = {"rgb", "semantic"};
  double timeout_s = 10.0;
  try {
    for (int i = 1; i < argc; ++i) {
      std::string arg = argv[i];
      if (arg == "-h" || arg == "--help") {
        std::cout << kUsage;
        return 0;
      }
      if (i + 1 >= argc) throw std::invalid_argument(arg + " needs a value");
      std::string value = argv[++i];
      if (arg == "--connect") endpoint = value;
      else if (arg == "--camera") camera = value;
      else if (arg == "--width") spec.width_px = std::stoi(value);
      else if (arg == "--height") spec.height_px = std::stoi(value);
      else if (arg == "--position") spec.position_m = parse_vec3(value);
      else if (arg == "--look-at") spec.look_at_m = parse_vec3(value);
      else if (arg == "--encoding") spec.encoding = value;
      else if (arg == "--timeout") timeout_s = std::stod(value);
      else if (arg == "--out") out_dir = value;
      else throw std::invalid_argument("unknown option " + arg);
    }
    if (out_dir.empty()) throw std::invalid_argument("--out is required");
  } catch (const std::exception& exc) {
    std::cerr << "mss_save_frame: " << exc.what() << "\n" << kUsage;
    return 2;
  }
  spec.name = camera;

  try {
    mss::Client client(endpoint, {timeout_s, 3, "mss_save_frame"});
    mss::Subscriber frames = client.subscribe({camera});  // before the camera exists: no frame is missed
    client.create_camera(spec);
    for (const auto& note : client.last_notes()) std::cerr << "mss_save_frame: note: " << note << "\n";

    std::optional<mss::Frame> frame = frames.recv(timeout_s);
    if (!frame || !frame->has("rgb") || !frame->has("semantic")) {
      std::cerr << "mss_save_frame: no rgb + semantic frame from '" << camera << "' within " << timeout_s << " s"
                << (frames.server_gone() ? " (the server stopped)" : "") << "\n";
      return 1;  // the client's goodbye deletes the camera
    }
    std::filesystem::create_directories(out_dir);
    const std::filesystem::path dir(out_dir);
    for (const auto& [pass, stem] : {std::pair{"rgb", "frame"}, std::pair{"semantic", "semantic"}}) {
      const mss::Part& part = frame->part(pass);
      mss::save_part(part, (dir / (stem + mss::file_extension(part))).string());
    }
    client.delete_camera(camera);
    std::cout << "camera=" << frame->camera << " seq=" << frame->seq << " tick=" << frame->tick
              << " sim_time_s=" << frame->sim_time_s << " size=" << frame->width_px << "x" << frame->height_px << std::endl;
    return 0;
  } catch (const mss::ServerError& exc) {
    std::cerr << "mss_save_frame: server error " << exc.code() << ": " << exc.message() << "\n";
    for (const auto& detail : exc.details()) std::cerr << "  " << detail.dump() << "\n";
  } catch (const std::exception& exc) {
    std::cerr << "mss_save_frame: " << exc.what() << "\n";
  }
  return 1;
}
