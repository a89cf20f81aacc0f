/* Loads libuavtraj.so the way Python's ctypes does (dlopen with RTLD_LOCAL), plans once and
 * prints which linear solver ran. Used by planner/capi/tests/c_example.rs:
 *
 *   cc -I include -o dlopen_local examples/c/dlopen_local.c -ldl
 *   ./dlopen_local target/debug/libuavtraj.so scenarios/lab.toml
 *
 * Prints "status S converged C linear_solver L T D" and exits 0 when the solve converged. */
#include <dlfcn.h>
#include <stdio.h>

#include "uavtraj.h"

#define LOOKUP(lib, name)                                                          \
  __typeof__(name) *p_##name = (__typeof__(name) *)dlsym(lib, #name);               \
  if (!p_##name) {                                                                 \
    fprintf(stderr, "dlsym %s: %s\n", #name, dlerror());                           \
    return 2;                                                                      \
  }

int main(int argc, char **argv) {
  if (argc != 3) {
    fprintf(stderr, "usage: %s LIBUAVTRAJ.so SCENARIO.toml\n", argv[0]);
    return 2;
  }
  void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
  if (!lib) {
    fprintf(stderr, "dlopen: %s\n", dlerror());
    return 2;
  }
  LOOKUP(lib, uavtraj_planner_create_from_file)
  LOOKUP(lib, uavtraj_planner_solve)
  LOOKUP(lib, uavtraj_planner_result)
  LOOKUP(lib, uavtraj_planner_free)
  LOOKUP(lib, uavtraj_last_error)
  UavtrajPlanner *planner = NULL;
  UavtrajStatus s = p_uavtraj_planner_create_from_file(argv[2], &planner);
  if (s != UAVTRAJ_STATUS_OK) {
    fprintf(stderr, "create: %s\n", p_uavtraj_last_error());
    return 1;
  }
  s = p_uavtraj_planner_solve(planner, UAVTRAJ_SOLVE_MODE_COLD);
  UavtrajResult r;
  if (p_uavtraj_planner_result(planner, &r) != UAVTRAJ_STATUS_OK) {
    fprintf(stderr, "result: %s\n", p_uavtraj_last_error());
    return 1;
  }
  printf("status %d converged %d linear_solver %d T %.9f\n", (int)s, (int)r.converged,
         (int)r.linear_solver, r.duration);
  p_uavtraj_planner_free(planner);
  dlclose(lib);
  return r.converged ? 0 : 1;
}
