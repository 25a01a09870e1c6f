// The pair kernels of quadratic.hpp: plain loops over each particle's pairs with Eigen
// fixed-size arithmetic (the form the engine's quadratic stages ran before they moved here), the
// moment matrix solved by LDLT once per particle and reference. Every result is a value (Vec,
// Mat) before it is stored, as the engine's field views took them.
#include "ulsph/kernels/quadratic.hpp"
#include "ulsph/kernels/soa.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Eigenvalues>

namespace ulsph::kernels {
namespace {

template <int D> using Vec = Eigen::Matrix<double, D, 1, Eigen::ColMajor | Eigen::DontAlign>;
template <int D> using Mat = Eigen::Matrix<double, D, D, Eigen::ColMajor | Eigen::DontAlign>;

/// lambda_min / lambda_max of the symmetric moment matrix, or -1 when lambda_max <= 0. One
/// dynamic-size solver for both dimensions: the fixed-size 5x5 and 9x9 forms doubled this
/// file's compile time for a loop that runs only at reference updates.
double condition_ratio(const Eigen::MatrixXd& M) {
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(M, Eigen::EigenvaluesOnly);
    const auto& ev = eig.eigenvalues();
    return ev.maxCoeff() > 0.0 ? ev.minCoeff() / ev.maxCoeff() : -1.0;
}

}  // namespace

template <int D>
void quadratic_weights(const Kernel<D>& kernel, PairLists pl, VecIn<D> Xr, const double* Vr, MatIn<D> L, double hc,
                       double min_ratio, ParticleRange r, VecOut<D> G2, VecOut<D> H2h, VecOut<D> l,
                       double* condition) {
    constexpr int m = quadratic_basis<D>;
    using VecM = Eigen::Matrix<double, m, 1>;
    using MatM = Eigen::Matrix<double, m, m>;
    const double h = kernel.h();
    const Vec<D> hv = Vec<D>::Constant(hc);
    auto basis_of = [](const Vec<D>& d) {
        VecM p;
        int k = D;
        for (int a = 0; a < D; ++a) p[a] = d[a];
        for (int a = 0; a < D; ++a)
            for (int b = a; b < D; ++b) p[k++] = a == b ? 0.5 * d[a] * d[a] : d[a] * d[b];
        return p;
    };
    for (std::int64_t i = r.begin; i < r.end; ++i) {
        const std::int64_t b = pl.offsets[i], e = pl.offsets[i + 1];
        store(l, i, Vec<D>(load<Mat<D>>(L, i) * hv));
        const Vec<D> xi = load<Vec<D>>(Xr, i);
        MatM M = MatM::Zero();
        for (std::int64_t p = b; p < e; ++p) {
            const std::int64_t j = pl.indices[p];
            const Vec<D> d = load<Vec<D>>(Xr, j) - xi;
            const VecM q = basis_of(d / h);
            M.noalias() += Vr[j] * kernel.value(d.norm()) * q * q.transpose();
        }
        const double ratio = condition_ratio(M);
        condition[i] = ratio;
        if (!(ratio > min_ratio)) {
            for (std::int64_t p = b; p < e; ++p) {
                store(G2, p, Vec<D>(Vec<D>::Zero()));
                store(H2h, p, Vec<D>(Vec<D>::Zero()));
            }
            continue;
        }
        const Eigen::LDLT<MatM> solve(M);
        for (std::int64_t p = b; p < e; ++p) {
            const std::int64_t j = pl.indices[p];
            const Vec<D> d = load<Vec<D>>(Xr, j) - xi;
            const VecM a = solve.solve(basis_of(d / h)) * (Vr[j] * kernel.value(d.norm()));
            Vec<D> g;
            Mat<D> H;
            int k = D;
            for (int u = 0; u < D; ++u) g[u] = a[u] / h;
            for (int u = 0; u < D; ++u)
                for (int v = u; v < D; ++v) H(u, v) = H(v, u) = a[k++] / (h * h);
            store(G2, p, g);
            store(H2h, p, Vec<D>(H * hv));
        }
    }
}

template <int D>
void quadratic_increment(PairLists pl, VecIn<D> G2, VecIn<D> x, ParticleRange r, MatOut<D> f2) {
    for (std::int64_t i = r.begin; i < r.end; ++i) {
        const Vec<D> xi = load<Vec<D>>(x, i);
        Mat<D> acc = Mat<D>::Zero();
        for (std::int64_t p = pl.offsets[i]; p < pl.offsets[i + 1]; ++p) {
            const std::int64_t j = pl.indices[p];
            acc.noalias() += (load<Vec<D>>(x, j) - xi) * load<Vec<D>>(G2, p).transpose();
        }
        store(f2, i, acc);
    }
}

template <int D>
void quadratic_gradient(PairLists pl, const double* w, VecIn<D> H2h, VecIn<D> x, VecIn<D> Xr, VecIn<D> l,
                        MatIn<D> f0, MatIn<D> f2, MatIn<D> Fr, double eta, ParticleRange r, MatOut<D> F) {
    for (std::int64_t i = r.begin; i < r.end; ++i) {
        const Vec<D> xi = load<Vec<D>>(x, i), Xi = load<Vec<D>>(Xr, i), li = load<Vec<D>>(l, i);
        const Mat<D> f2i = load<Mat<D>>(f2, i);
        Mat<D> acc = Mat<D>::Zero();
        for (std::int64_t p = pl.offsets[i]; p < pl.offsets[i + 1]; ++p) {
            const std::int64_t j = pl.indices[p];
            const double gh = w[p] * (Xi - load<Vec<D>>(Xr, j)).dot(li);
            acc.noalias() += (load<Vec<D>>(x, j) - xi) * load<Vec<D>>(H2h, p).transpose();
            acc -= gh * (load<Mat<D>>(f2, j) - f2i);
        }
        store(F, i, Mat<D>((load<Mat<D>>(f0, i) + eta * acc) * load<Mat<D>>(Fr, i)));
    }
}

template <int D>
void quadratic_stress_factor(PairLists pl, const double* w, VecIn<D> Xr, const double* Vr, MatIn<D> P, VecIn<D> l,
                             VecIn<D> beta, ParticleRange r, double* Q) {
    for (std::int64_t k = r.begin; k < r.end; ++k) {
        const Vec<D> Xk = load<Vec<D>>(Xr, k);
        Mat<D> acc = load<Vec<D>>(beta, k).dot(load<Vec<D>>(l, k)) * load<Mat<D>>(P, k);
        for (std::int64_t p = pl.offsets[k]; p < pl.offsets[k + 1]; ++p) {
            const std::int64_t i = pl.indices[p];
            acc += (w[p] * (Xk - load<Vec<D>>(Xr, i)).dot(load<Vec<D>>(l, i))) * load<Mat<D>>(P, i);
        }
        Eigen::Map<Eigen::Matrix<double, D, D, Eigen::RowMajor>>(Q + D * D * k) = -Vr[k] * acc;
    }
}

template <int D>
void quadratic_force(PairLists pl, const std::int64_t* reverse, const double* w, VecIn<D> G2, VecIn<D> H2h,
                     VecIn<D> Xr, const double* Vr, MatIn<D> P, MatIn<D> L, VecIn<D> beta, const double* Q, double eta,
                     ParticleRange r, VecOut<D> f) {
    auto Qof = [&](std::int64_t i) {
        return Eigen::Map<const Eigen::Matrix<double, D, D, Eigen::RowMajor>>(Q + D * D * i);
    };
    for (std::int64_t j = r.begin; j < r.end; ++j) {
        const Vec<D> Xj = load<Vec<D>>(Xr, j);
        const Mat<D> Pj = load<Mat<D>>(P, j), Qj = Qof(j);
        Vec<D> plain = Vec<D>::Zero(), stab = Vec<D>::Zero();
        for (std::int64_t p = pl.offsets[j]; p < pl.offsets[j + 1]; ++p) {
            const std::int64_t l = pl.indices[p];
            const std::int64_t q = reverse[p];  // the pair (l, j)
            const Mat<D> Pl = load<Mat<D>>(P, l);
            plain += w[p] * (Pl * load<Mat<D>>(L, l)) * (Xj - load<Vec<D>>(Xr, l));
            stab += Vr[l] * Pl * load<Vec<D>>(H2h, q) - Qof(l) * load<Vec<D>>(G2, q);
            stab -= Vr[j] * Pj * load<Vec<D>>(H2h, p) - Qj * load<Vec<D>>(G2, p);
        }
        plain += Pj * load<Mat<D>>(L, j) * load<Vec<D>>(beta, j);
        store(f, j, Vec<D>(Vr[j] * plain - eta * stab));
    }
}

#define ULSPH_QUADRATIC_KERNELS(D)                                                                                   \
    template void quadratic_weights<D>(const Kernel<D>&, PairLists, VecIn<D>, const double*, MatIn<D>, double,      \
                                       double, ParticleRange, VecOut<D>, VecOut<D>, VecOut<D>, double*);             \
    template void quadratic_increment<D>(PairLists, VecIn<D>, VecIn<D>, ParticleRange, MatOut<D>);                  \
    template void quadratic_gradient<D>(PairLists, const double*, VecIn<D>, VecIn<D>, VecIn<D>, VecIn<D>, MatIn<D>, \
                                        MatIn<D>, MatIn<D>, double, ParticleRange, MatOut<D>);                       \
    template void quadratic_stress_factor<D>(PairLists, const double*, VecIn<D>, const double*, MatIn<D>, VecIn<D>, \
                                             VecIn<D>, ParticleRange, double*);                                      \
    template void quadratic_force<D>(PairLists, const std::int64_t*, const double*, VecIn<D>, VecIn<D>, VecIn<D>,   \
                                     const double*, MatIn<D>, MatIn<D>, VecIn<D>, const double*, double,             \
                                     ParticleRange, VecOut<D>);
ULSPH_QUADRATIC_KERNELS(2)
ULSPH_QUADRATIC_KERNELS(3)
#undef ULSPH_QUADRATIC_KERNELS

}  // namespace ulsph::kernels
