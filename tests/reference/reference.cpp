#include "reference.hpp"

#include "ulsph/kernels/smoothing.hpp"

#include <Eigen/LU>

namespace ulsph::reference {
namespace {

/// What the references read: the smoothing kernel, the positions and volumes of the configuration
/// asked for, the neighbour lists.
template <int D>
struct Around {
    Around(const State<D>& s, const Settings& settings, Field position, Field volume)
        : kernel(settings.kernel, settings.smoothing_length()), x(s.particles.vec(position)),
          V(s.particles.scalar(volume)), nl(s.neighbours) {}
    kernels::Kernel<D> kernel;
    VecView<D, const double> x;
    const double* V;
    const NeighbourList& nl;
};

}  // namespace

template <int D>
Weights<Vec<D>> corrected_gradient(const State<D>& s, const Settings& settings, Index i, Field position, Field volume) {
    const Around<D> at(s, settings, position, volume);
    const auto& [kernel, x, V, nl] = at;
    Mat<D> M = Mat<D>::Zero();
    std::vector<Vec<D>> grads;
    for (Index p = nl.begin(i); p < nl.end(i); ++p) {
        const Index k = nl.indices[static_cast<std::size_t>(p)];
        const Vec<D> gw = kernel.gradient(Vec<D>(x.get(i) - x.get(k)));
        grads.push_back(gw);
        M += V[k] * gw * (x.get(k) - x.get(i)).transpose();
    }
    const Mat<D> L = M.inverse();
    Weights<Vec<D>> out;
    out.self = Vec<D>::Zero();
    for (Index p = nl.begin(i); p < nl.end(i); ++p) {
        const Index k = nl.indices[static_cast<std::size_t>(p)];
        const Vec<D> g = V[k] * (L * grads[static_cast<std::size_t>(p - nl.begin(i))]);
        out.neighbours.push_back(g);
        out.self -= g;
    }
    return out;
}

template <int D>
Weights<Mat<D>> corrected_hessian(const State<D>& s, const Settings& settings, Index i, Field position, Field volume) {
    const Around<D> at(s, settings, position, volume);
    const auto& [kernel, x, V, nl] = at;
    // Sums over k include k = i (r = 0: HW = W''(0) I, x_k - x_i = 0).
    std::vector<Index> ks{i};
    for (Index p = nl.begin(i); p < nl.end(i); ++p) ks.push_back(nl.indices[static_cast<std::size_t>(p)]);
    Mat<D> Mx = Mat<D>::Zero(), sumHW = Mat<D>::Zero();
    double T[D][D][D] = {};
    for (Index k : ks) {
        const Vec<D> r = x.get(k) - x.get(i);
        const Mat<D> HW = kernel.hessian(Vec<D>(x.get(i) - x.get(k)));
        Mx += V[k] * r * r.transpose();
        sumHW += V[k] * HW;
        for (int p = 0; p < D; ++p)
            for (int q = 0; q < D; ++q)
                for (int t = 0; t < D; ++t) T[p][q][t] += V[k] * HW(p, q) * r[t];
    }
    const Mat<D> Mi = Mx.inverse();
    double A[D][D][D] = {};
    for (int p = 0; p < D; ++p)
        for (int q = 0; q < D; ++q)
            for (int t = 0; t < D; ++t)
                for (int u = 0; u < D; ++u) A[p][q][t] += T[p][q][u] * Mi(u, t);
    auto A_dot = [&](const Vec<D>& v) {
        Mat<D> m = Mat<D>::Zero();
        for (int p = 0; p < D; ++p)
            for (int q = 0; q < D; ++q)
                for (int t = 0; t < D; ++t) m(p, q) += A[p][q][t] * v[t];
        return m;
    };
    Mat<D> sumAr = Mat<D>::Zero();
    for (Index k : ks) sumAr += V[k] * A_dot(Vec<D>(x.get(k) - x.get(i)));
    const Mat<D> B = (-sumHW + sumAr) / V[i];
    Weights<Mat<D>> out;
    for (std::size_t n = 1; n < ks.size(); ++n) {
        const Index k = ks[n];
        out.neighbours.push_back(V[k] * (kernel.hessian(Vec<D>(x.get(i) - x.get(k))) + A_dot(Vec<D>(x.get(i) - x.get(k)))));
    }
    out.self = V[i] * (kernel.hessian(Vec<D>::Zero()) + B);
    return out;
}

template <int D>
QuadraticWeights<D> quadratic_weights(const State<D>& s, const Settings& settings, Index i, Field position,
                                      Field volume) {
    const Around<D> at(s, settings, position, volume);
    const auto& [kernel, x, V, nl] = at;
    constexpr int m = D + D * (D + 1) / 2;
    auto basis = [m](const Vec<D>& d) {
        Eigen::VectorXd p(m);
        int k = D;
        for (int a = 0; a < D; ++a) p[a] = d[a];
        for (int a = 0; a < D; ++a)
            for (int b = a; b < D; ++b) p[k++] = a == b ? 0.5 * d[a] * d[a] : d[a] * d[b];
        return p;
    };
    Eigen::MatrixXd M = Eigen::MatrixXd::Zero(m, m);
    for (Index p = nl.begin(i); p < nl.end(i); ++p) {
        const Index j = nl.indices[static_cast<std::size_t>(p)];
        const Vec<D> d = x.get(j) - x.get(i);
        M += V[j] * kernel.value(d.norm()) * basis(d) * basis(d).transpose();
    }
    const Eigen::FullPivLU<Eigen::MatrixXd> lu(M);
    QuadraticWeights<D> out;
    out.gradient.self = Vec<D>::Zero();
    out.hessian.self = Mat<D>::Zero();
    for (Index p = nl.begin(i); p < nl.end(i); ++p) {
        const Index j = nl.indices[static_cast<std::size_t>(p)];
        const Vec<D> d = x.get(j) - x.get(i);
        const Eigen::VectorXd a = lu.solve(basis(d)) * (V[j] * kernel.value(d.norm()));
        Vec<D> g;
        Mat<D> H;
        int k = D;
        for (int u = 0; u < D; ++u) g[u] = a[u];
        for (int u = 0; u < D; ++u)
            for (int v = u; v < D; ++v) H(u, v) = H(v, u) = a[k++];
        out.gradient.neighbours.push_back(g);
        out.hessian.neighbours.push_back(H);
        out.gradient.self -= g;
        out.hessian.self -= H;
    }
    return out;
}

template <int D>
std::map<Index, Vec<D>> stabilized_weights(const State<D>& s, const Settings& settings, Index i, Field position,
                                           Field volume) {
    const auto& nl = s.neighbours;
    const Vec<D> h = Vec<D>::Constant(settings.stabilization_component());
    const double eta = settings.eta;
    auto ring = [&](Index a) {
        std::vector<Index> r{a};
        for (Index p = nl.begin(a); p < nl.end(a); ++p) r.push_back(nl.indices[static_cast<std::size_t>(p)]);
        return r;
    };
    auto g_of = [&](Index a) {  // j -> g_j(x_a), self included
        std::map<Index, Vec<D>> m;
        const auto w = corrected_gradient<D>(s, settings, a, position, volume);
        m[a] = w.self;
        const auto r = ring(a);
        for (std::size_t n = 1; n < r.size(); ++n) m[r[n]] = w.neighbours[n - 1];
        return m;
    };
    const auto gi = g_of(i);
    const bool quad = settings.hessian == HessianForm::Quadratic;
    auto G2_of = [&](Index a) {  // j -> G2_j(x_a), self included
        std::map<Index, Vec<D>> m;
        const auto w = quadratic_weights<D>(s, settings, a, position, volume).gradient;
        m[a] = w.self;
        const auto r = ring(a);
        for (std::size_t n = 1; n < r.size(); ++n) m[r[n]] = w.neighbours[n - 1];
        return m;
    };
    const auto Hi = quad ? quadratic_weights<D>(s, settings, i, position, volume).hessian
                         : corrected_hessian<D>(s, settings, i, position, volume);
    std::map<Index, Vec<D>> out;
    auto add = [&](Index j, const Vec<D>& v) {  // Eigen vectors are not zero-initialised
        auto [it, fresh] = out.try_emplace(j, Vec<D>::Zero());
        it->second += v;
    };
    for (const auto& [j, g] : gi) add(j, g);
    const auto ri = ring(i);
    add(i, eta * (Hi.self * h));
    for (std::size_t n = 1; n < ri.size(); ++n) add(ri[n], eta * (Hi.neighbours[n - 1] * h));
    for (const auto& [k, gk] : gi) {
        const double c = gk.dot(h);
        for (const auto& [j, gjk] : quad ? G2_of(k) : g_of(k)) add(j, -eta * c * gjk);
    }
    return out;
}

template <int D>
std::vector<Vec<D>> stored_weights(const State<D>& s, Index i) {
    const auto X = s.particles.vec(s.particles.has(Field::RefPosition) ? Field::RefPosition : Field::InitialPosition);
    const Mat<D> L = s.particles.mat(Field::Correction).get(i);
    const double* w = s.pairs.scalar(Field::PairWeight);
    std::vector<Vec<D>> g;
    for (Index p = s.neighbours.begin(i); p < s.neighbours.end(i); ++p)
        g.push_back(L * (w[p] * (X.get(i) - X.get(s.neighbours.indices[static_cast<std::size_t>(p)]))));
    return g;
}

template <int D>
Vec<D> stored_gradient(const State<D>& s, Index i, const double* psi) {
    const auto g = stored_weights<D>(s, i);
    Vec<D> grad = Vec<D>::Zero(), self = Vec<D>::Zero();
    for (std::size_t k = 0; k < g.size(); ++k) {
        grad += psi[s.neighbours.indices[static_cast<std::size_t>(s.neighbours.begin(i)) + k]] * g[k];
        self -= g[k];
    }
    return grad + psi[i] * self;
}

#define ULSPH_INSTANTIATE(D)                                                                                   \
    template Weights<Vec<D>> corrected_gradient<D>(const State<D>&, const Settings&, Index, Field, Field);     \
    template Weights<Mat<D>> corrected_hessian<D>(const State<D>&, const Settings&, Index, Field, Field);      \
    template QuadraticWeights<D> quadratic_weights<D>(const State<D>&, const Settings&, Index, Field, Field); \
    template std::map<Index, Vec<D>> stabilized_weights<D>(const State<D>&, const Settings&, Index, Field, Field); \
    template std::vector<Vec<D>> stored_weights<D>(const State<D>&, Index);                                      \
    template Vec<D> stored_gradient<D>(const State<D>&, Index, const double*);
ULSPH_INSTANTIATE(2)
ULSPH_INSTANTIATE(3)
#undef ULSPH_INSTANTIATE

}  // namespace ulsph::reference
