# An out-of-tree host of the engine, built against the installed package only.
cmake_minimum_required(VERSION 3.20)
project(ulsph_consumer LANGUAGES CXX)
find_package(ulsph 0.1 REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE ulsph::engine)
