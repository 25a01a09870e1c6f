/* A C host of ulsph through ulsph.h (docs/embedding.md): the cantilever of cantilever.cpp, with
 * its weight and its damping as one coupling force that the host updates between steps from the
 * velocities it reads: f_i = m_i g - c m_i v_i. Checks the tip deflection against beam theory as
 * cantilever.cpp does (the error shrinks with refinement; the extrapolation at the measured order
 * 1.7 is within 5%).
 *
 *   cantilever_c [LAYERS...]   particles through the thickness, coarse to fine (default 6 8)
 *   cantilever_c --quick       a twentieth of a period at 6 layers, no beam-theory check: the tip
 *                              has only to move down (the sanitizer build's test) */
#include <ulsph/ulsph.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const double pi = 3.14159265358979323846;
static double periods = 2.5; /* how long each run lasts, in periods of the first mode */

/* Tip deflection at rest (and beam theory's in *theory); a negative value on failure. */
static double cantilever(int layers, double* theory) {
    const double H = 0.02, L = 8 * H, clamp = 2 * H, dx = H / layers;
    const double E = 1e6, nu = 0.3, rho = 1000.0;
    const double mu = E / (2 * (1 + nu)), kappa = E / (3 * (1 - 2 * nu));
    const int nc = (int)lround(clamp / dx), nl = (int)lround(L / dx), columns = nc + nl;
    const long n = (long)layers * columns;
    double *x = malloc(2 * n * sizeof(double)), *volume = malloc(n * sizeof(double));
    double *f = malloc(2 * n * sizeof(double)), *v = malloc(2 * n * sizeof(double));
    long *clamped = malloc(n * sizeof(long)), n_clamped = 0, k = 0;
    for (int j = 0; j < layers; ++j)
        for (int i = -nc; i < nl; ++i, ++k) {
            x[2 * k] = (i + 0.5) * dx;
            x[2 * k + 1] = (j + 0.5) * dx - 0.5 * H;
            volume[k] = dx * dx;
            if (i < 0) clamped[n_clamped++] = k;
        }

    /* The options: a scene file's [discretization], [material] and [formulation] sections. */
    char options[512];
    snprintf(options, sizeof options,
             "[discretization]\nspacing = %.17g\n[material]\ndensity = %.17g\nshear_modulus = %.17g\n"
             "bulk_modulus = %.17g\n[formulation]\nkind = \"total\"\n",
             dx, rho, mu, kappa);

    const double Ep = E / (1 - nu * nu), I = H * H * H / 12, A = H, shear = 5.0 / 6.0;
    const double omega = 1.875 * 1.875 * sqrt(Ep * I / (rho * A * L * L * L * L));
    const double g = 0.004 * L * 8 * Ep * I / (rho * A * L * L * L * L);
    const double q = rho * g * A, xt = L - 0.5 * dx, c = 1.6 * omega;
    *theory = q * xt * xt * (6 * L * L - 4 * L * xt + xt * xt) / (24 * Ep * I) + q * (L * xt - 0.5 * xt * xt) / (shear * mu * A);

    double deflection = -1.0;
    ulsph_solver* s = ulsph_create(2, n, x, NULL, volume, options, 1);
    if (!s || ulsph_fix(s, clamped, n_clamped) != 0) {
        fprintf(stderr, "cantilever_c: %s\n", ulsph_last_error());
        goto done;
    }
    const double end = periods * 2 * pi / omega;
    int status = 0;
    while (status == 0 && ulsph_time(s) < end) {
        status = ulsph_read(s, "velocity", v, 2 * n);
        for (long p = 0; p < n && status == 0; ++p) {
            const double m = rho * volume[p];
            f[2 * p] = -c * m * v[2 * p];
            f[2 * p + 1] = -m * g - c * m * v[2 * p + 1];
        }
        if (status == 0) status = ulsph_set_external_force(s, f);
        if (status == 0) status = ulsph_step(s, 1);
    }
    if (status == 0) status = ulsph_read(s, "displacement", v, 2 * n);
    if (status != 0) {
        fprintf(stderr, "cantilever_c: status %d: %s\n", status, ulsph_last_error());
        goto done;
    }
    double sum = 0.0;
    for (int j = 0; j < layers; ++j) sum += v[2 * ((long)j * columns + columns - 1) + 1];
    deflection = -sum / layers;
    printf("cantilever_c: %d layers, %ld particles, t = %.4f s: tip deflection %.6e m, beam theory %.6e m, error "
           "%+.2f%%\n",
           layers, n, ulsph_time(s), deflection, *theory, 100 * (deflection / *theory - 1));
done:
    ulsph_destroy(s);
    free(x);
    free(volume);
    free(f);
    free(v);
    free(clamped);
    return deflection;
}

int main(int argc, char** argv) {
    if (argc == 2 && strcmp(argv[1], "--quick") == 0) {
        double theory = 0.0;
        periods = 0.05;
        const double d = cantilever(6, &theory);
        return d > 0.0 && isfinite(d) ? 0 : 1;
    }
    int layers[16] = {6, 8}, count = 2;
    if (argc > 2) {
        count = 0;
        for (int k = 1; k < argc && count < 16; ++k) layers[count++] = atoi(argv[k]);
    }
    double error[16] = {0};
    int ok = 1;
    for (int k = 0; k < count; ++k) {
        double theory = 0.0;
        const double d = cantilever(layers[k], &theory);
        if (d < 0) return 1;
        error[k] = d / theory - 1;
        if (k > 0 && !(fabs(error[k]) < fabs(error[k - 1]))) ok = 0;
    }
    const double order = 1.7, ratio = (double)layers[count - 1] / layers[count - 2];
    const double extrapolated = error[count - 1] - (error[count - 2] - error[count - 1]) / (pow(ratio, order) - 1);
    printf("cantilever_c: extrapolated (order %.1f) error %+.2f%% against beam theory (tolerance 5%%)%s\n", order,
           100 * extrapolated, ok ? "" : "; the error did not shrink with refinement");
    return ok && fabs(extrapolated) < 0.05 ? 0 : 1;
}
