# A project outside Gouache's tree that uses an installed Gouache:
#
#   cmake --install build --prefix /tmp/gouache-prefix
#   cmake -S examples/consumer -B /tmp/consumer -DCMAKE_PREFIX_PATH=/tmp/gouache-prefix
#   cmake --build /tmp/consumer && /tmp/consumer/gouache_consumer /tmp/frames
#
# The test example.consumer_find_package (examples/CMakeLists.txt) runs exactly this.
cmake_minimum_required(VERSION 3.20)
project(GouacheConsumer LANGUAGES CXX)

find_package(Gouache 0.1 REQUIRED)

add_executable(gouache_consumer main.cpp)
target_link_libraries(gouache_consumer PRIVATE Gouache::gouache)
