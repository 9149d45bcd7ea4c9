# A downstream CMake project: find_package(turb) after `cmake --install`.
cmake_minimum_required(VERSION 3.20)
project(turb_consumer C)
find_package(turb REQUIRED)
add_executable(example example.c)
target_link_libraries(example PRIVATE turb::turb)
