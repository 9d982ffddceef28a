# Time-vs-error benchmarks. Built with -DGOUACHE_BUILD_BENCH=ON; never run by the tests.
# scripts/bench.sh builds and runs everything here, then the peers and the plot.
add_executable(gouache_bench gouache_bench.cpp ${PROJECT_SOURCE_DIR}/tests/TestNodes.cpp)
target_include_directories(gouache_bench PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(gouache_bench PRIVATE GOUACHE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(gouache_bench PRIVATE gouache)

# Other benchmarks in this folder (e.g. blur_bench.cpp): one executable per file, when present.
file(GLOB GOUACHE_OTHER_BENCHES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cpp)
list(REMOVE_ITEM GOUACHE_OTHER_BENCHES ${CMAKE_CURRENT_SOURCE_DIR}/gouache_bench.cpp)
foreach(src ${GOUACHE_OTHER_BENCHES})
  get_filename_component(name ${src} NAME_WE)
  if(NOT TARGET ${name})
    add_executable(${name} ${src} ${PROJECT_SOURCE_DIR}/tests/TestNodes.cpp)
    target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
    target_compile_definitions(${name} PRIVATE GOUACHE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
    target_link_libraries(${name} PRIVATE gouache)
  endif()
endforeach()
