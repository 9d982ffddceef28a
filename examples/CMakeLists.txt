# A graph built in C++ without any JSON; run by CTest.
add_executable(build_graph_in_code build_graph_in_code.cpp)
target_link_libraries(build_graph_in_code PRIVATE gouache)
add_test(NAME example.build_graph_in_code
         COMMAND build_graph_in_code ${CMAKE_CURRENT_BINARY_DIR}/build_graph_in_code.exr)
set_tests_properties(example.build_graph_in_code PROPERTIES LABELS gpu SKIP_REGULAR_EXPRESSION "EglContext::create: ")

# The installed package: `cmake --install` into a temporary prefix, then examples/consumer (its own
# project, find_package(Gouache)) is configured, built and run against it.
# Not in sanitizer or fuzzing builds: the installed library then needs the consumer to be built
# with the same instrumentation, which a consumer's own project does not ask for.
if(NOT GOUACHE_SANITIZE AND NOT GOUACHE_FUZZ)
add_test(NAME example.consumer_find_package
         COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR} -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/consumer
                 -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumer-test -DGENERATOR=${CMAKE_GENERATOR}
                 -DCXX=${CMAKE_CXX_COMPILER} -DLAUNCHER=${CMAKE_CXX_COMPILER_LAUNCHER}
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run_consumer_test.cmake)
set_tests_properties(example.consumer_find_package PROPERTIES TIMEOUT 300 LABELS gpu
                     SKIP_REGULAR_EXPRESSION "EglContext::create: ")
endif()
