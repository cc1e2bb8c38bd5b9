# The MSS C++ client: one small library (mss_client_cpp) and an example (mss_save_frame).
# Needs Debian's cmake, g++, make, pkg-config, libzmq3-dev and nlohmann-json3-dev.
#   cmake -S mss_client/cpp -B build/cpp && cmake --build build/cpp
cmake_minimum_required(VERSION 3.16)
project(mss_client_cpp VERSION 1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(PkgConfig REQUIRED)
pkg_check_modules(ZMQ REQUIRED IMPORTED_TARGET libzmq)
find_package(nlohmann_json 3.2 REQUIRED)

add_library(mss_client_cpp src/client.cpp)
target_include_directories(mss_client_cpp PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# nlohmann::json is in the public header; libzmq is an implementation detail.
target_link_libraries(mss_client_cpp PUBLIC nlohmann_json::nlohmann_json PRIVATE PkgConfig::ZMQ)
target_compile_options(mss_client_cpp PRIVATE -Wall -Wextra -Wpedantic)

add_executable(mss_save_frame examples/save_frame.cpp)
target_link_libraries(mss_save_frame PRIVATE mss_client_cpp)
target_compile_options(mss_save_frame PRIVATE -Wall -Wextra -Wpedantic)
