cmake_minimum_required(VERSION 3.20)
project(Gouache VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(GOUACHE_BUILD_TESTS "Build the GoogleTest suite" ON)
option(GOUACHE_BUILD_BENCH "Build the benchmarks under bench/" OFF)
# Sanitizers for every target of this build (a build folder of its own, see scripts/test.sh):
# -DGOUACHE_SANITIZE=address,undefined. Undefined behaviour stops the program (no recovery), so a
# test that meets any fails.
set(GOUACHE_SANITIZE "" CACHE STRING "sanitizers to build with, e.g. address,undefined (empty: none)")
if(GOUACHE_SANITIZE)
  add_compile_options(-fsanitize=${GOUACHE_SANITIZE} -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${GOUACHE_SANITIZE})
endif()
# libFuzzer targets (fuzz/, scripts/fuzz.sh): clang only. Every target of the build is then
# compiled with the fuzzer's coverage instrumentation; use with GOUACHE_SANITIZE.
option(GOUACHE_FUZZ "Build the libFuzzer targets under fuzz/ (clang)" OFF)
if(GOUACHE_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "GOUACHE_FUZZ needs clang (CXX=clang++): libFuzzer is part of clang")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

# Every dependency comes from Debian's packages (scripts/setup.sh installs them).
find_package(PkgConfig REQUIRED)
pkg_check_modules(EPOXY REQUIRED IMPORTED_TARGET epoxy)
pkg_check_modules(EGL REQUIRED IMPORTED_TARGET egl)
# Debian 12's OpenImageIOConfig.cmake names /usr/include/opencv4 (not installed): use pkg-config.
# OpenImageIO is linked only into the module libgouache_oiio.so (core/ImageFile.h), never the engine.
pkg_check_modules(OIIO REQUIRED IMPORTED_TARGET OpenImageIO)
find_package(Imath CONFIG REQUIRED)
find_package(OpenEXR CONFIG REQUIRED)  # EXR files, directly (core/ExrFile.cpp)
pkg_check_modules(TIFF REQUIRED IMPORTED_TARGET libtiff-4)  # TIFF files, directly (core/TiffFile.cpp)
pkg_check_modules(DEFLATE REQUIRED IMPORTED_TARGET libdeflate)  # EXR zip chunks (core/ExrFile.cpp)
pkg_check_modules(PNG REQUIRED IMPORTED_TARGET libpng)  # PNG files, directly (core/PngFile.cpp)
pkg_check_modules(JPEG REQUIRED IMPORTED_TARGET libjpeg)  # JPEG files, directly (core/JpegFile.cpp)
find_package(nlohmann_json CONFIG REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
# OpenColorIO (the `ocio` colour node). Debian 12's libopencolorio-dev puts OpenColorIOConfig.cmake
# in /usr/share/cmake, a folder find_package does not search (and from which the file would compute
# the prefix "/", naming /include): take the CMake package where it is found, else pkg-config under
# the same target name.
find_package(OpenColorIO CONFIG QUIET)
if(NOT TARGET OpenColorIO::OpenColorIO)
  pkg_check_modules(OCIO REQUIRED IMPORTED_TARGET OpenColorIO>=2.1)
  add_library(OpenColorIO::OpenColorIO INTERFACE IMPORTED)
  target_link_libraries(OpenColorIO::OpenColorIO INTERFACE PkgConfig::OCIO)
endif()

# Warnings as errors, for the project's own code (its targets get -Wall -Wextra). GCC 12 reports
# -Wrestrict and -Warray-bounds from inside libstdc++ (std::string and std::vector inlined at -O2,
# GCC bugs 105329 and 105651) that are not in this code; those two stay warnings.
option(GOUACHE_WERROR "treat compiler warnings as errors" OFF)
if(GOUACHE_WERROR)
  add_compile_options(-Werror)
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    add_compile_options(-Wno-error=restrict -Wno-error=array-bounds -Wno-error=stringop-overflow)
  endif()
endif()

set(GOUACHE_VERSION_STRING "${PROJECT_VERSION}")
include(GNUInstallDirs)

# The Python module (python/, pybind11 from Debian's pybind11-dev), on by default where pybind11
# and Python's headers are found. Debian's own interpreter is preferred (its numpy and pytest are
# the ones scripts/setup.sh installs), over whatever `python3` is first on PATH.
option(GOUACHE_PYTHON "Build the gouache Python module (pybind11)" ON)
if(GOUACHE_PYTHON)
  if(NOT Python_EXECUTABLE AND EXISTS /usr/bin/python3)
    set(Python_EXECUTABLE /usr/bin/python3)
  endif()
  set(PYBIND11_FINDPYTHON ON)
  find_package(pybind11 CONFIG QUIET)
  if(NOT pybind11_FOUND)
    message(STATUS "gouache: pybind11 not found: no Python module (apt-get install pybind11-dev python3-dev)")
    set(GOUACHE_PYTHON OFF)
  else()
    # The module is a shared object that links the engine's objects.
    set(CMAKE_POSITION_INDEPENDENT_CODE ON)
  endif()
endif()

# The engine, one CMake target per layer: core <- gpu <- graph <- nodes, serialization. Each layer
# is an object library that links only the layer(s) below it and compiles against a view of the
# source tree that holds its own folder and the folders below, made of symbolic links under the
# build folder (build/layer-views/<layer>/), so an include that points up (gpu/ including graph/...)
# fails to compile. The test Build.UpwardIncludeFailsToCompile tries one with gpu's own include
# directories. `gouache`, the library the CLI, tests and consumers link, is the union of the layers'
# objects; includes through it are "graph/Plan.h"-style from the source root (include/gouache once
# installed).
set(GOUACHE_LAYER_BELOW_core "")
set(GOUACHE_LAYER_BELOW_gpu core)
set(GOUACHE_LAYER_BELOW_graph gpu)
set(GOUACHE_LAYER_BELOW_nodes graph)
set(GOUACHE_LAYER_BELOW_serialization graph)
set(GOUACHE_LAYER_VIEW_core core)
set(GOUACHE_LAYER_VIEW_gpu core gpu)
set(GOUACHE_LAYER_VIEW_graph core gpu graph)
set(GOUACHE_LAYER_VIEW_nodes core gpu graph nodes)
set(GOUACHE_LAYER_VIEW_serialization core gpu graph serialization)
set(GOUACHE_LAYERS core gpu graph nodes serialization)
foreach(layer ${GOUACHE_LAYERS})
  set(view ${CMAKE_BINARY_DIR}/layer-views/${layer})
  file(MAKE_DIRECTORY ${view})
  foreach(below ${GOUACHE_LAYER_VIEW_${layer}})
    if(NOT EXISTS ${view}/${below})
      file(CREATE_LINK ${CMAKE_CURRENT_SOURCE_DIR}/${below} ${view}/${below} SYMBOLIC)
    endif()
  endforeach()
  # nodes/<family>/*.cpp are a family's own files.
  file(GLOB_RECURSE layer_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${layer}/*.cpp)
  if(layer STREQUAL "core")
    list(FILTER layer_sources EXCLUDE REGEX "/core/imagefile/")  # the OpenImageIO module, below
  endif()
  add_library(gouache_${layer} OBJECT ${layer_sources})
  target_include_directories(gouache_${layer} PRIVATE ${view})
  target_compile_options(gouache_${layer} PRIVATE -Wall -Wextra -Wno-unused-parameter)
  target_compile_features(gouache_${layer} PUBLIC cxx_std_20)
  foreach(below ${GOUACHE_LAYER_BELOW_${layer}})
    target_link_libraries(gouache_${layer} PUBLIC gouache_${below})
  endforeach()
endforeach()
# What each layer's sources include from outside (usage requirements flow down to up).
target_compile_definitions(gouache_core PUBLIC GOUACHE_VERSION="${GOUACHE_VERSION_STRING}")
target_link_libraries(gouache_core PUBLIC OpenEXR::OpenEXR Imath::Imath PkgConfig::TIFF PkgConfig::DEFLATE
                      PkgConfig::PNG PkgConfig::JPEG ${CMAKE_DL_LIBS})
target_link_libraries(gouache_gpu PUBLIC PkgConfig::EPOXY PkgConfig::EGL)
target_link_libraries(gouache_nodes PUBLIC OpenColorIO::OpenColorIO nlohmann_json::nlohmann_json)
target_link_libraries(gouache_serialization PUBLIC nlohmann_json::nlohmann_json)

set(GOUACHE_LAYER_OBJECTS "")
foreach(layer ${GOUACHE_LAYERS})
  list(APPEND GOUACHE_LAYER_OBJECTS $<TARGET_OBJECTS:gouache_${layer}>)
endforeach()
add_library(gouache STATIC ${GOUACHE_LAYER_OBJECTS})
target_include_directories(gouache INTERFACE $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}>
                                             $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/gouache>)
target_compile_definitions(gouache PUBLIC GOUACHE_VERSION="${GOUACHE_VERSION_STRING}")
target_link_libraries(gouache PUBLIC PkgConfig::EPOXY PkgConfig::EGL OpenEXR::OpenEXR PkgConfig::TIFF PkgConfig::DEFLATE PkgConfig::PNG PkgConfig::JPEG Imath::Imath nlohmann_json::nlohmann_json
                      OpenColorIO::OpenColorIO ${CMAKE_DL_LIBS})

# Every image format but EXR: OpenImageIO in a module that the engine loads on first use, so that
# a process that needs no such file never loads OpenImageIO's 263 shared libraries. Built beside
# the gouache executable (where it is looked for first); its build and install paths are compiled
# into the engine as the last places to look.
add_library(gouache_oiio MODULE core/imagefile/OiioModule.cpp)
target_include_directories(gouache_oiio PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(gouache_oiio PRIVATE PkgConfig::OIIO)
target_compile_options(gouache_oiio PRIVATE -Wall -Wextra -Wno-unused-parameter)
set_target_properties(gouache_oiio PROPERTIES PREFIX "lib" LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}
                                              CXX_VISIBILITY_PRESET hidden)
set_source_files_properties(core/ImageFile.cpp PROPERTIES COMPILE_DEFINITIONS
  "GOUACHE_OIIO_MODULE_BUILD_PATH=\"$<TARGET_FILE:gouache_oiio>\";GOUACHE_OIIO_MODULE_INSTALL_PATH=\"${CMAKE_INSTALL_FULL_LIBDIR}/gouache/libgouache_oiio.so\"")
add_dependencies(gouache_core gouache_oiio)

# The command: main.cpp dispatches; each larger subcommand may live in its own cli/*.cpp.
file(GLOB GOUACHE_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cli/*.cpp)
add_executable(gouache_cli ${GOUACHE_CLI_SOURCES})
set_target_properties(gouache_cli PROPERTIES OUTPUT_NAME gouache)
target_link_libraries(gouache_cli PRIVATE gouache CLI11::CLI11)
target_compile_options(gouache_cli PRIVATE -Wall -Wextra -Wno-unused-parameter)

if(GOUACHE_PYTHON)
  # build/python/gouache*.so: `PYTHONPATH=build/python python3 -c 'import gouache'`; installed into
  # Python's site-packages of the install prefix.
  pybind11_add_module(gouache_python python/GouacheModule.cpp)
  set_target_properties(gouache_python PROPERTIES OUTPUT_NAME gouache LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/python)
  target_link_libraries(gouache_python PRIVATE gouache)
  target_compile_options(gouache_python PRIVATE -Wall -Wextra -Wno-unused-parameter)
  # lib/python3.X/dist-packages on Debian (whose default scheme, posix_local, puts a "local/" in
  # front for /usr/local: dropped, so that the prefix is the prefix), site-packages elsewhere.
  execute_process(COMMAND ${Python_EXECUTABLE} -c "import sysconfig, re; print(re.sub(r'^local/', '', sysconfig.get_path('platlib', vars={'platbase': '', 'base': ''}).lstrip('/')))"
                  OUTPUT_VARIABLE GOUACHE_PYTHON_SITE OUTPUT_STRIP_TRAILING_WHITESPACE)
  # Its bridge to OpenImageIO's Python bindings (ImageBuf in and out), a module of its own so that
  # `import gouache` does not load OpenImageIO; gouache imports it when handed an ImageBuf.
  pybind11_add_module(gouache_python_oiio python/OiioInterop.cpp)
  set_target_properties(gouache_python_oiio PROPERTIES OUTPUT_NAME _gouache_oiio LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/python)
  target_link_libraries(gouache_python_oiio PRIVATE PkgConfig::OIIO)
  target_compile_options(gouache_python_oiio PRIVATE -Wall -Wextra -Wno-unused-parameter)
  add_dependencies(gouache_python gouache_python_oiio)
  install(TARGETS gouache_python gouache_python_oiio LIBRARY DESTINATION ${GOUACHE_PYTHON_SITE})
endif()

# `cmake --install`: the library, its headers, the CLI and a CMake package (cmake/GouacheConfig.cmake.in)
# so that a project finds it with find_package(Gouache) and links Gouache::gouache.
include(cmake/GouacheInstall.cmake)

if(GOUACHE_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
  add_subdirectory(examples)
endif()
# The scene generator; after tests/, since it adds its source to gouache_tests.
add_subdirectory(tools)

if(GOUACHE_BUILD_BENCH)
  add_subdirectory(bench)
endif()

# The fuzz targets: libFuzzer binaries under GOUACHE_FUZZ; in every build with tests, the same
# targets with a plain main that replays fuzz/regressions/ (the crashers found so far) as a test.
add_subdirectory(fuzz)
