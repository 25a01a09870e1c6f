/* ulsph_mpi.h: the C API of the distributed engine (libulsph_c_mpi.so, CMake target ulsph::c_mpi),
 * installed only by a package built with MPI; ulsph.h and libulsph_c.so never need MPI.
 * docs/embedding.md describes it.
 *
 * One body over the ranks of the host's communicator, each rank passing its own particles in its
 * own order: the results are bitwise those of one process (ulsph_create) on the ranks' particles
 * concatenated in rank order, and each rank reads its own particles back in its own order. Every
 * formulation (total, updated, stabilized with either Hessian form); the filtered reference
 * (formulation.reference = "filtered") is refused with a message.
 *
 * The communicator is a Fortran handle (MPI_Fint: MPI_Comm_c2f(comm) in C, the integer handle in
 * Fortran, comm.py2f() in mpi4py). The host initializes MPI before ulsph_mpi_create and finalizes
 * it after ulsph_mpi_destroy. The solver works on its own duplicate of the communicator, so its
 * messages never meet the host's.
 *
 * Status codes are ulsph.h's (0 ok, 1 internal error, 2 bad argument or option, 3 unstable, 4 out
 * of memory); ulsph_mpi_last_error() and ulsph_mpi_last_status() give this library's last failure
 * on the calling thread. COLLECTIVE calls are made by every rank of the communicator, in the same
 * order, with the same arguments where it says so: the ranks first agree on their arguments, so a
 * call refused on one rank (a NULL array, a count too small, steps that differ between ranks)
 * returns the same status on every rank, with the same message naming the rank and the argument,
 * instead of leaving the others waiting. Only a NULL handle (or, for ulsph_mpi_create, no MPI or
 * an invalid communicator) fails at once on the rank that passed it. The other calls are local. */
#ifndef ULSPH_ULSPH_MPI_H
#define ULSPH_ULSPH_MPI_H

#include <mpi.h>

#ifndef ULSPH_C_API
#if defined(__GNUC__)
#define ULSPH_C_API __attribute__((visibility("default")))
#else
#define ULSPH_C_API
#endif
#endif

#ifdef __cplusplus
extern "C" {
#endif

typedef struct ulsph_mpi_solver ulsph_mpi_solver;

/* COLLECTIVE. This rank's particles as ulsph_create takes them: dim 2 or 3 (the same on every
 * rank); n >= 1 particles; x, v: n*dim values interleaved per particle (v NULL: at rest; NULL on
 * every rank or on none); volume: n values; fixed: n_fixed indices into this rank's particles
 * (0..n-1), held where they are (fixed may be NULL when n_fixed is 0); options: the TOML text of
 * the [discretization], [material] and [formulation] sections, the same text on every rank;
 * threads per rank (0: every hardware thread, 1: the calling thread only; may differ between
 * ranks, the results do not). NULL on failure, on every rank (see ulsph_mpi_last_error). */
ULSPH_C_API ulsph_mpi_solver* ulsph_mpi_create(MPI_Fint comm, int dim, long n, const double* x, const double* v,
                                               const double* volume, const long* fixed, long n_fixed,
                                               const char* options, int threads);

/* The message of this library's last failed call on this thread ("" if none), valid until the next
 * failing call on this thread, and its status (0 if none). Local. */
ULSPH_C_API const char* ulsph_mpi_last_error(void);
ULSPH_C_API int ulsph_mpi_last_status(void);

/* COLLECTIVE. External force on each of this rank's particles, n*dim values (N), in its order; in
 * effect until changed. */
ULSPH_C_API int ulsph_mpi_set_external_force(ulsph_mpi_solver* s, const double* f);

/* COLLECTIVE, the same steps (time) on every rank. steps leap-frog steps, or whole steps until the
 * time reaches time (to within 1e-9 dt): 0 ok, 3 unstable on every rank (the message names the
 * particle in the concatenated numbering: rank r's particle k is the sum of the lower ranks' n
 * plus k). */
ULSPH_C_API int ulsph_mpi_step(ulsph_mpi_solver* s, long steps);
ULSPH_C_API int ulsph_mpi_advance_to(ulsph_mpi_solver* s, double time);

/* Local. The clock and the time step (NaN for a NULL handle; the same on every rank), this rank's
 * particles and every rank's (-1 for a NULL handle), the dimension (0 for a NULL handle). */
ULSPH_C_API double ulsph_mpi_time(const ulsph_mpi_solver* s);
ULSPH_C_API double ulsph_mpi_dt(const ulsph_mpi_solver* s);
ULSPH_C_API long ulsph_mpi_count(const ulsph_mpi_solver* s);
ULSPH_C_API long ulsph_mpi_total_count(const ulsph_mpi_solver* s);
ULSPH_C_API int ulsph_mpi_dimension(const ulsph_mpi_solver* s);

/* COLLECTIVE, the same name on every rank. name as in ulsph_read ("position", "velocity",
 * "displacement", "J", "cauchy", "deformation_gradient", "mode_indicator"); out holds count
 * doubles, at least this rank's n times the values per particle: this rank's particles, in its
 * order. */
ULSPH_C_API int ulsph_mpi_read(const ulsph_mpi_solver* s, const char* name, double* out, long count);
/* COLLECTIVE. The whole body's kinetic and strain energy, the same on every rank. */
ULSPH_C_API int ulsph_mpi_energies(const ulsph_mpi_solver* s, double* kinetic, double* strain);

/* COLLECTIVE (it frees the solver's duplicate of the communicator); NULL is ignored. */
ULSPH_C_API void ulsph_mpi_destroy(ulsph_mpi_solver* s);

#ifdef __cplusplus
}
#endif

#endif
