# Install rules and the CMake package (included from the top CMakeLists.txt).
#
#   cmake --install build --prefix /opt/gouache
#   → bin/gouache, lib/libgouache.a, include/gouache/{core,gpu,graph,nodes,serialization}/**.h,
#     lib/cmake/Gouache/{GouacheConfig,GouacheConfigVersion,GouacheTargets}.cmake
#
# A consumer writes find_package(Gouache REQUIRED) and links Gouache::gouache; the config file
# finds the same dependencies the build used (pkg-config and CMake packages, with the OCIO
# workaround of the top CMakeLists.txt), since a static library carries none of them.
include(CMakePackageConfigHelpers)

# Consumers compile the headers as C++20 too.
target_compile_features(gouache PUBLIC cxx_std_20)

set(GOUACHE_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/Gouache)

install(TARGETS gouache EXPORT GouacheTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
        INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/gouache)
install(TARGETS gouache_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
# The OpenImageIO module, found from the executable as ../lib/gouache/libgouache_oiio.so.
install(TARGETS gouache_oiio LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}/gouache)

# Headers keep their paths relative to the source root ("graph/Plan.h").
foreach(dir core gpu graph nodes serialization)
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/${dir}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/gouache/${dir}
          FILES_MATCHING PATTERN "*.h")
endforeach()

install(EXPORT GouacheTargets NAMESPACE Gouache:: DESTINATION ${GOUACHE_CMAKE_DIR})
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/GouacheConfig.cmake.in
                              ${PROJECT_BINARY_DIR}/GouacheConfig.cmake
                              INSTALL_DESTINATION ${GOUACHE_CMAKE_DIR})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/GouacheConfigVersion.cmake
                                 VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/GouacheConfig.cmake ${PROJECT_BINARY_DIR}/GouacheConfigVersion.cmake
        DESTINATION ${GOUACHE_CMAKE_DIR})
