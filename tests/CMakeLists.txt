find_package(GTest CONFIG REQUIRED)
include(GoogleTest)

file(GLOB GOUACHE_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(gouache_tests ${GOUACHE_TEST_SOURCES})
# The tests make and check files with OpenImageIO itself (an oracle independent of our codecs).
target_link_libraries(gouache_tests PRIVATE gouache PkgConfig::OIIO GTest::gtest GTest::gtest_main)
target_compile_definitions(gouache_tests PRIVATE
  GOUACHE_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  GOUACHE_CLI="$<TARGET_FILE:gouache_cli>")
add_dependencies(gouache_tests gouache_cli)
# One GL context per test process: discovery runs each test in its own process, which keeps
# failures independent; llvmpipe starts in milliseconds.
# The tests written GPU_TEST(Suite, Name) (tests/TestSupport.h) need OpenGL: label `gpu`; every
# other test is `nogpu` (`ctest -L nogpu` runs where there is no GL at all).
set(GOUACHE_GPU_TESTS "")
foreach(source ${GOUACHE_TEST_SOURCES})
  file(STRINGS ${source} lines REGEX "^GPU_TEST\\(")
  foreach(line ${lines})
    string(REGEX REPLACE "^GPU_TEST\\(([A-Za-z0-9_]+), *([A-Za-z0-9_]+)\\).*" "\\1.\\2" name "${line}")
    list(APPEND GOUACHE_GPU_TESTS ${name})
  endforeach()
endforeach()
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${GOUACHE_TEST_SOURCES})
list(LENGTH GOUACHE_GPU_TESTS GOUACHE_GPU_TEST_COUNT)
list(JOIN GOUACHE_GPU_TESTS ":" GOUACHE_GPU_FILTER)
gtest_discover_tests(gouache_tests
  TEST_FILTER "${GOUACHE_GPU_FILTER}"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
  DISCOVERY_TIMEOUT 60
  PROPERTIES TIMEOUT 600 LABELS gpu)
gtest_discover_tests(gouache_tests
  TEST_FILTER "-${GOUACHE_GPU_FILTER}"
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
  DISCOVERY_TIMEOUT 60
  PROPERTIES TIMEOUT 600 LABELS nogpu)
# The labels hold: the whole binary run with no GL driver at all (libglvnd given no vendor) passes,
# with exactly the GPU_TESTs skipped.
add_test(NAME NoGpu.EveryTestOutsideGpuTestsPassesWithoutGL
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/nogpu-check.sh $<TARGET_FILE:gouache_tests> ${GOUACHE_GPU_TEST_COUNT})
set_tests_properties(NoGpu.EveryTestOutsideGpuTestsPassesWithoutGL PROPERTIES TIMEOUT 900 LABELS nogpu)

# `gouache farm slurm` on a real Slurm (munged + slurmctld + slurmd started on localhost by the
# script, Debian packages installed on first run). Exit 77 = the daemons cannot run here: skipped.
add_test(NAME slurm.integration
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/slurm/slurm-integration.sh $<TARGET_FILE:gouache_cli>
                 ${CMAKE_CURRENT_BINARY_DIR}/slurm-integration)
# Without a GL context the engine says EglContext::create: …; the test is then skipped, as the
# GPU_TESTs are.
set_tests_properties(slurm.integration PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 900 LABELS gpu
                     SKIP_REGULAR_EXPRESSION "EglContext::create: ")

# The layers hold: an include that points up fails to compile with the include directories the
# gpu layer's own target compiles with, GL stays in gpu/ (tests/layers-check.sh).
add_test(NAME Build.UpwardIncludeFailsToCompile
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/layers-check.sh ${CMAKE_CXX_COMPILER} ${PROJECT_BINARY_DIR}
                 ${PROJECT_SOURCE_DIR} "$<JOIN:$<TARGET_PROPERTY:gouache_gpu,INCLUDE_DIRECTORIES>,:>")

# The Python module's pytest suite (tests/python), against the module in build/python.
if(GOUACHE_PYTHON)
  add_test(NAME Python.Pytest
           COMMAND ${Python_EXECUTABLE} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/python)
  set_tests_properties(Python.Pytest PROPERTIES ENVIRONMENT
                       "PYTHONPATH=${CMAKE_BINARY_DIR}/python;GOUACHE_SOURCE_DIR=${PROJECT_SOURCE_DIR};GOUACHE_BUILD_DIR=${CMAKE_BINARY_DIR};GOUACHE_CMAKE=${CMAKE_COMMAND};GOUACHE_EXAMPLE_BIN=$<TARGET_FILE:build_graph_in_code>"
                       TIMEOUT 600 LABELS gpu)
endif()

# `render --report` in a headless browser (tests/report): Debian's chromium, and Debian's python3
# for pytest and OpenImageIO's bindings (scripts/setup.sh --tests installs them).
find_program(GOUACHE_SYSTEM_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT GOUACHE_SYSTEM_PYTHON3)
  find_program(GOUACHE_SYSTEM_PYTHON3 python3)
endif()
add_test(NAME Report.Browser
         COMMAND ${GOUACHE_SYSTEM_PYTHON3} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/report)
set_tests_properties(Report.Browser PROPERTIES ENVIRONMENT
                     "GOUACHE_CLI=$<TARGET_FILE:gouache_cli>;GOUACHE_SOURCE_DIR=${PROJECT_SOURCE_DIR}"
                     TIMEOUT 600 LABELS gpu)

# The README's speed headlines are what bench/headlines.py makes of the committed result files
# (bench/results/*.csv): a hand edit, or a new result without --update, fails here.
find_program(GOUACHE_PYTHON3 python3)
if(NOT GOUACHE_PYTHON3)
  message(FATAL_ERROR "the tests need python3 (scripts/setup.sh installs it), or configure with -DGOUACHE_BUILD_TESTS=OFF")
endif()
add_test(NAME Bench.ReadmeHeadlinesComeFromResults
         COMMAND ${GOUACHE_PYTHON3} ${PROJECT_SOURCE_DIR}/bench/headlines.py
                 --results ${PROJECT_SOURCE_DIR}/bench/results --check ${PROJECT_SOURCE_DIR}/README.md)
# docs/numerics.md's per-node error tables are what bench/numerics_tables.py makes of the committed
# run (bench/results/numerics-formats.csv), their tolerances are the ones the nodes state today, and
# every measured error is within its bound.
add_test(NAME Docs.NumericsTablesComeFromResults
         COMMAND ${GOUACHE_PYTHON3} ${PROJECT_SOURCE_DIR}/bench/numerics_tables.py
                 --check ${PROJECT_SOURCE_DIR}/docs/numerics.md --gouache $<TARGET_FILE:gouache_cli>)
# Every row of the committed node bench (bench/results/nodes.csv) within its node's stated
# tolerance for that row's params and format.
add_test(NAME Bench.NodeErrorsWithinTheirTolerances
         COMMAND ${GOUACHE_PYTHON3} ${PROJECT_SOURCE_DIR}/bench/check_tolerances.py
                 ${PROJECT_SOURCE_DIR}/bench/results/nodes.csv)
set_tests_properties(Build.UpwardIncludeFailsToCompile Bench.ReadmeHeadlinesComeFromResults
                     Docs.NumericsTablesComeFromResults Bench.NodeErrorsWithinTheirTolerances
                     PROPERTIES LABELS nogpu)
# Every source as .clang-format says (skipped where clang-format is not installed).
add_test(NAME Build.SourcesAreFormatted COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/format-check.sh ${PROJECT_SOURCE_DIR})
set_tests_properties(Build.SourcesAreFormatted PROPERTIES SKIP_RETURN_CODE 77 LABELS nogpu)
