# rehab::version (device/core/version.hpp): the version line of every
# executable. Included from device/core/CMakeLists.txt.
#
# The git commit is written to one small generated source in the build tree,
# refreshed at every build by rehab_version_git, which rewrites the file only
# when the commit (or its -dirty state) changed: a new commit recompiles that
# file and relinks, nothing else; an unchanged tree rebuilds nothing.
find_program(REHAB_GIT git)
set(_rehab_git_cpp ${PROJECT_BINARY_DIR}/generated/rehab_git_commit.cpp)
set(_rehab_git_cmd ${CMAKE_COMMAND} -DGIT=${REHAB_GIT} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
    -DOUTPUT=${_rehab_git_cpp} -P ${PROJECT_SOURCE_DIR}/cmake/RehabGitCommit.cmake)
execute_process(COMMAND ${_rehab_git_cmd})  # so that the file exists from configure on
add_custom_target(rehab_version_git
  COMMAND ${_rehab_git_cmd}
  BYPRODUCTS ${_rehab_git_cpp}
  COMMENT "git commit for --version"
  VERBATIM)
rehab_library(version
  SOURCES ${PROJECT_SOURCE_DIR}/device/core/version.cpp ${_rehab_git_cpp})
add_dependencies(rehab_version rehab_version_git)
target_compile_definitions(rehab_version PRIVATE REHAB_PROJECT_VERSION="${PROJECT_VERSION}")
