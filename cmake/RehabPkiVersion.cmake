# cmake -DINPUT=<rehab-pki> -DOUTPUT=<file> -DVERSION=<x.y.z> -DGIT_CPP=<rehab_git_commit.cpp> -P RehabPkiVersion.cmake
# The installed rehab-pki: the source script with its --version line filled
# in, in the form of every other tool's (device/core/version.hpp): the
# release, the commit (read from the generated source rehab::version
# compiles) and "Fast DDS not loaded" (a shell script loads no library).
file(READ ${GIT_CPP} git_cpp)
string(REGEX MATCH "git_commit = \"([^\"]*)\"" _ "${git_cpp}")
set(commit "${CMAKE_MATCH_1}")
if(commit STREQUAL "")
  set(commit "unknown")
endif()
file(READ ${INPUT} text)
set(placeholder "version_line=\"rehab-pki (not installed: no version)\"")
string(FIND "${text}" "${placeholder}" at)
if(at EQUAL -1)
  message(FATAL_ERROR "${INPUT} has no line ${placeholder}")
endif()
string(REPLACE "${placeholder}" "version_line=\"rehab-pki ${VERSION} (git ${commit}, Fast DDS not loaded)\"" text "${text}")
get_filename_component(dir ${OUTPUT} DIRECTORY)
file(MAKE_DIRECTORY ${dir})
file(WRITE ${OUTPUT}.tmp "${text}")
file(CHMOD ${OUTPUT}.tmp PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE GROUP_READ GROUP_EXECUTE WORLD_READ WORLD_EXECUTE)
file(RENAME ${OUTPUT}.tmp ${OUTPUT})
