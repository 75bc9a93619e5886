# The two programs of the service: dem-worker (one job, links the engine) and demd (the daemon,
# never links the engine). They talk through proto/worker_protocol.hpp.
add_subdirectory(h5)
add_subdirectory(worker)
add_subdirectory(daemon)
