# CPack pre-build script (CPACK_PRE_BUILD_SCRIPTS, cmake/RehabPackaging.cmake):
# tells dpkg-shlibdeps that libfastrtps.so.2.9 is rehablink-common's, through
# the debian/shlibs.local it reads in each package's working directory.
# Without it, it finds no package owning the private copy and falls through
# to Debian's libfastrtps2.9 (same SONAME): a dependency on the unpatched
# library the packages exist to avoid.
foreach(_component IN LISTS CPACK_COMPONENTS_ALL)
  file(WRITE "${CPACK_TEMPORARY_DIRECTORY}/${_component}/debian/shlibs.local"
    "${CPACK_REHAB_FASTDDS_SHLIBS_LINE}\n")
endforeach()
