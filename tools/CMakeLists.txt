add_subdirectory(demo)
add_subdirectory(inspect)
add_subdirectory(sim)
add_subdirectory(bench)
