/* ulsph.h: the C API of the ulsph engine (libulsph_c.so), for C, Fortran (bind(C)) and Python
 * (ctypes) hosts. docs/embedding.md describes it with the C++ API it wraps.
 *
 * Opaque handles, plain arrays in the host's particle order, integer status codes:
 *   0  ok
 *   1  internal error (a bug: please report the message)
 *   2  bad argument or option (the message names it, as the command line does for a scene file)
 *   3  the run went unstable: J <= 0, NaN, singular moment matrix or a collapsing time step (the
 *      message names the particle in the host's numbering, the step and the time)
 *   4  out of memory, or an output error
 * ulsph_last_error() gives the message of the last failed call on the calling thread. Nothing
 * throws across this interface. A solver may be used from one thread at a time; different
 * solvers from different threads at once. */
#ifndef ULSPH_ULSPH_H
#define ULSPH_ULSPH_H

#if defined(__GNUC__)
#define ULSPH_C_API __attribute__((visibility("default")))
#else
#define ULSPH_C_API
#endif

#ifdef __cplusplus
extern "C" {
#endif

typedef struct ulsph_solver ulsph_solver;

/* From a scene file plus "section.key=value" overrides, exactly as the command line's --set
 * (the same checks, messages and refusals before anything is allocated). threads: 0 every
 * hardware thread, 1 the calling thread only. NULL on failure (see ulsph_last_error). */
ULSPH_C_API ulsph_solver* ulsph_create_from_scene(const char* path, const char* const* overrides, int n_overrides,
                                                  int threads);

/* From the host's arrays: dim 2 or 3; x, v: n*dim values, interleaved per particle (v may be NULL:
 * at rest); volume: n values; options: the TOML text of the [discretization], [material] and
 * [formulation] sections, as in a scene file. NULL on failure. */
ULSPH_C_API ulsph_solver* ulsph_create(int dim, long n, const double* x, const double* v, const double* volume,
                                       const char* options, int threads);

/* The message of the last failed call on this thread ("" if none); valid until the next failing
 * call on this thread. */
ULSPH_C_API const char* ulsph_last_error(void);
/* The status of the last failed call on this thread (0 if none): how ulsph_create* failed. */
ULSPH_C_API int ulsph_last_status(void);

/* Dirichlet: these particles (host order) are held where they are, with zero velocity. */
ULSPH_C_API int ulsph_fix(ulsph_solver* s, const long* ids, long count);
/* External force per particle, n*dim values (N), host order; in effect until changed. */
ULSPH_C_API int ulsph_set_external_force(ulsph_solver* s, const double* f);
/* Fixes the time step from the next step on. */
ULSPH_C_API int ulsph_set_dt(ulsph_solver* s, double dt);

/* steps leap-frog steps: 0 ok, 3 unstable (the message names the particle). */
ULSPH_C_API int ulsph_step(ulsph_solver* s, long steps);
/* Whole steps until the time reaches time (to within 1e-9 dt). */
ULSPH_C_API int ulsph_advance_to(ulsph_solver* s, double time);

ULSPH_C_API double ulsph_time(const ulsph_solver* s); /* NaN for a NULL handle */
ULSPH_C_API double ulsph_dt(const ulsph_solver* s);   /* NaN for a NULL handle */
ULSPH_C_API long ulsph_count(const ulsph_solver* s);  /* -1 for a NULL handle */
ULSPH_C_API int ulsph_dimension(const ulsph_solver* s); /* 0 for a NULL handle */

/* name: "position", "velocity", "displacement", "J", "cauchy" (dim*dim per particle, row-major),
 * "deformation_gradient" (dim*dim, row-major), "mode_indicator"; out holds count doubles, at least
 * n times the values per particle; host order. */
ULSPH_C_API int ulsph_read(const ulsph_solver* s, const char* name, double* out, long count);
/* Kinetic energy (velocities at the current time) and strain energy. */
ULSPH_C_API int ulsph_energies(const ulsph_solver* s, double* kinetic, double* strain);

/* What the run costs, as summary.json reports it: the stages, comma-separated, phase by phase
 * (valid until the next call on this solver or its destruction), and the bytes per particle. */
ULSPH_C_API const char* ulsph_stage_list(const ulsph_solver* s);
ULSPH_C_API double ulsph_bytes_per_particle(const ulsph_solver* s);

ULSPH_C_API void ulsph_destroy(ulsph_solver* s);

#ifdef __cplusplus
}
#endif

#endif
