/* A C host of ulsph on several MPI ranks through ulsph_mpi.h (docs/embedding.md): the cantilever of
 * cantilever.c, each rank holding its own particles (a band of columns, every layer; odd ranks in
 * reverse order, as a host's own numbering may be), with its own clamped particles and the
 * coupling force m g - c m v it recomputes between steps from the velocities it reads. Every rank
 * also runs the one-process C API (ulsph.h) on the whole body, the ranks' particles concatenated in
 * rank order, and checks that its own particles' displacements and velocities and the energies are
 * bitwise the same. Exits 0 on every rank when they are.
 *
 *   mpiexec -n 2 cantilever_mpi [LAYERS [PERIODS]]   default 8 layers (640 particles; the engine
 *                                                   cuts the body into chunks of 256 particles,
 *                                                   at least one per rank), 0.2 periods of the
 *                                                   first mode */
#include <ulsph/ulsph.h>
#include <ulsph/ulsph_mpi.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const double pi = 3.14159265358979323846;

/* The coupling force of particles [0, n) from their velocities: weight and damping. */
static void coupling(long n, const double* v, const double* volume, double rho, double g, double c, double* f) {
    for (long p = 0; p < n; ++p) {
        const double m = rho * volume[p];
        f[2 * p] = -c * m * v[2 * p];
        f[2 * p + 1] = -m * g - c * m * v[2 * p + 1];
    }
}

int main(int argc, char** argv) {
    MPI_Init(&argc, &argv);
    int rank = 0, ranks = 1;
    MPI_Comm_rank(MPI_COMM_WORLD, &rank);
    MPI_Comm_size(MPI_COMM_WORLD, &ranks);
    if (ranks < 2) {
        fprintf(stderr, "cantilever_mpi: run it on 2 or more ranks (mpiexec -n 2 cantilever_mpi)\n");
        MPI_Finalize();
        return 1;
    }
    const int layers = argc > 1 ? atoi(argv[1]) : 8;
    const double periods = argc > 2 ? atof(argv[2]) : 0.2;
    const double H = 0.02, L = 8 * H, clamp = 2 * H, dx = H / layers;
    const double E = 1e6, nu = 0.3, rho = 1000.0;
    const double mu = E / (2 * (1 + nu)), kappa = E / (3 * (1 - 2 * nu));
    const int nc = (int)lround(clamp / dx), nl = (int)lround(L / dx), columns = nc + nl;
    const long n = (long)layers * columns;
    const double Ep = E / (1 - nu * nu), I = H * H * H / 12, A = H;
    const double omega = 1.875 * 1.875 * sqrt(Ep * I / (rho * A * L * L * L * L));
    const double g = 0.004 * L * 8 * Ep * I / (rho * A * L * L * L * L), c = 1.6 * omega;

    /* The whole body in the concatenated order: rank by rank, each rank's band of columns. */
    double *x = malloc(2 * n * sizeof(double)), *volume = malloc(n * sizeof(double));
    long *clamped = malloc(n * sizeof(long)), n_clamped = 0, k = 0, mine_begin = 0, mine_end = 0;
    for (int r = 0; r < ranks; ++r) {
        const int c0 = r * columns / ranks, c1 = (r + 1) * columns / ranks;
        const long begin = k;
        for (int j = 0; j < layers; ++j)
            for (int col = c0; col < c1; ++col, ++k) {
                /* odd ranks number their band backwards */
                const long slot = r % 2 ? begin + (long)layers * (c1 - c0) - 1 - (k - begin) : k;
                const int i = col - nc;
                x[2 * slot] = (i + 0.5) * dx;
                x[2 * slot + 1] = (j + 0.5) * dx - 0.5 * H;
                volume[slot] = dx * dx;
                if (i < 0) clamped[n_clamped++] = slot;
            }
        if (r == rank) mine_begin = begin, mine_end = k;
    }
    const long mine = mine_end - mine_begin;
    long *my_clamped = malloc(n * sizeof(long)), n_my_clamped = 0;
    for (long p = 0; p < n_clamped; ++p)
        if (clamped[p] >= mine_begin && clamped[p] < mine_end) my_clamped[n_my_clamped++] = clamped[p] - mine_begin;

    char options[512];
    snprintf(options, sizeof options,
             "[discretization]\nspacing = %.17g\n[material]\ndensity = %.17g\nshear_modulus = %.17g\n"
             "bulk_modulus = %.17g\n[formulation]\nkind = \"total\"\n",
             dx, rho, mu, kappa);

    /* The ranks together: each its own particles, in its own order. The comm is a Fortran handle. */
    ulsph_mpi_solver* many = ulsph_mpi_create(MPI_Comm_c2f(MPI_COMM_WORLD), 2, mine, x + 2 * mine_begin, NULL,
                                              volume + mine_begin, my_clamped, n_my_clamped, options, 1);
    /* One process, on this rank alone: the whole body. */
    ulsph_solver* one = ulsph_create(2, n, x, NULL, volume, options, 1);
    int ok = many != NULL && one != NULL;
    if (!many) fprintf(stderr, "cantilever_mpi: rank %d: %s\n", rank, ulsph_mpi_last_error());
    if (!one) fprintf(stderr, "cantilever_mpi: rank %d: %s\n", rank, ulsph_last_error());
    if (ok && ulsph_fix(one, clamped, n_clamped) != 0) ok = 0;

    double *v = malloc(2 * n * sizeof(double)), *f = malloc(2 * n * sizeof(double));
    double *u_one = malloc(2 * n * sizeof(double)), *u_many = malloc(2 * mine * sizeof(double));
    double *v_many = malloc(2 * mine * sizeof(double));
    const double end = periods * 2 * pi / omega;
    long steps = 0;
    int status = ok ? 0 : 1, mstatus = ok ? 0 : 1;
    while (status == 0 && mstatus == 0 && ulsph_mpi_time(many) < end) {
        /* Collective calls: every rank makes them, in the same order. */
        mstatus = ulsph_mpi_read(many, "velocity", v_many, 2 * mine);
        if (mstatus == 0) {
            coupling(mine, v_many, volume + mine_begin, rho, g, c, f);
            mstatus = ulsph_mpi_set_external_force(many, f);
        }
        if (mstatus == 0) mstatus = ulsph_mpi_step(many, 1);
        status = ulsph_read(one, "velocity", v, 2 * n);
        if (status == 0) {
            coupling(n, v, volume, rho, g, c, f);
            status = ulsph_set_external_force(one, f);
        }
        if (status == 0) status = ulsph_step(one, 1);
        ++steps;
    }
    double k1 = 0, s1 = 0, k2 = 0, s2 = 0;
    if (mstatus == 0) mstatus = ulsph_mpi_read(many, "displacement", u_many, 2 * mine);
    if (mstatus == 0) mstatus = ulsph_mpi_read(many, "velocity", v_many, 2 * mine);
    if (mstatus == 0) mstatus = ulsph_mpi_energies(many, &k2, &s2);
    if (status == 0) status = ulsph_read(one, "displacement", u_one, 2 * n);
    if (status == 0) status = ulsph_read(one, "velocity", v, 2 * n);
    if (status == 0) status = ulsph_energies(one, &k1, &s1);
    if (mstatus != 0) fprintf(stderr, "cantilever_mpi: rank %d: status %d: %s\n", rank, mstatus, ulsph_mpi_last_error());
    if (status != 0) fprintf(stderr, "cantilever_mpi: rank %d: status %d: %s\n", rank, status, ulsph_last_error());

    /* Bitwise: this rank's particles against the same particles of the one-process run. */
    const int same_u = status == 0 && mstatus == 0 && memcmp(u_many, u_one + 2 * mine_begin, 2 * mine * sizeof(double)) == 0;
    const int same_v = status == 0 && mstatus == 0 && memcmp(v_many, v + 2 * mine_begin, 2 * mine * sizeof(double)) == 0;
    const int same_e = status == 0 && mstatus == 0 && k1 == k2 && s1 == s2;
    const int same_t = ulsph_time(one) == ulsph_mpi_time(many);
    double tip = 0.0; /* the one-process run's tip column, which sags */
    if (status == 0) {
        for (long p = 0; p < n; ++p)
            if (x[2 * p] > (nl - 1) * dx) tip += u_one[2 * p + 1] / layers;
    }
    int verdict[5] = {same_u, same_v, same_e, same_t, status == 0 && mstatus == 0 && tip < 0.0}, all[5];
    MPI_Allreduce(verdict, all, 5, MPI_INT, MPI_MIN, MPI_COMM_WORLD);
    if (rank == 0) {
        printf("cantilever_mpi: %d ranks, %ld particles (%ld on rank 0), %ld steps to t = %.5f s, tip deflection %.6e m\n",
               ranks, n, mine, steps, ulsph_mpi_time(many), -tip);
        printf("cantilever_mpi: %s: each rank's displacements bitwise the one-process run's\n", all[0] ? "ok" : "FAIL");
        printf("cantilever_mpi: %s: each rank's velocities bitwise the one-process run's\n", all[1] ? "ok" : "FAIL");
        printf("cantilever_mpi: %s: the energies bitwise the one-process run's (kinetic %.9e J, strain %.9e J)\n",
               all[2] ? "ok" : "FAIL", k2, s2);
        printf("cantilever_mpi: %s: the same clock\n", all[3] ? "ok" : "FAIL");
        printf("cantilever_mpi: %s: the tip moves down\n", all[4] ? "ok" : "FAIL");
    }
    ulsph_destroy(one);
    ulsph_mpi_destroy(many); /* collective */
    free(x);
    free(volume);
    free(clamped);
    free(my_clamped);
    free(v);
    free(f);
    free(u_one);
    free(u_many);
    free(v_many);
    MPI_Finalize();
    return all[0] && all[1] && all[2] && all[3] && all[4] ? 0 : 1;
}
