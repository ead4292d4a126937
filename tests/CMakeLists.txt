# Tests mirror the source tree: tests/<dir>/ tests <dir>/.
add_subdirectory(support)
add_subdirectory(idl)
add_subdirectory(device)
add_subdirectory(services)
add_subdirectory(clinic)
add_subdirectory(bench)
add_subdirectory(deploy)
