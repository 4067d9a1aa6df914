// Thread control for every OpenMP loop of the core. `--threads N` and the
// tests' single-thread switch (FABSIM_THREADS=1) end up here.
#include "bindings/bindings.h"
#ifdef _OPENMP
#include <omp.h>
#endif

static void set_num_threads(int n) {
#ifdef _OPENMP
  if (n > 0) omp_set_num_threads(n);
#endif
}

static int get_num_threads() {
#ifdef _OPENMP
  return omp_get_max_threads();
#else
  return 1;
#endif
}

void bind_threads(nb::module_ &m) {
#ifdef _OPENMP
  // Let the runtime drop threads when the machine is busy: on 2 cores shared
  // with another process, fixed teams wait on descheduled partners at every
  // barrier and the solver ran several times slower than on one thread.
  omp_set_dynamic(1);
#endif
  m.def("set_num_threads", &set_num_threads, nb::arg("n"),
        "Cap the OpenMP threads used by every native loop (n <= 0: leave as is).");
  m.def("get_num_threads", &get_num_threads, "Threads the native loops will use.");
  m.def("has_openmp", []() {
#ifdef _OPENMP
    return true;
#else
    return false;
#endif
  });
}
