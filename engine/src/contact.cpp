#include "ulsph/contact.hpp"

#include <cmath>
#include <stdexcept>
#include <utility>

namespace ulsph {

template <int D>
double RigidShape<D>::stop_time() const {
    const double v = velocity.norm();
    return v > 0.0 ? stroke / v : std::numeric_limits<double>::infinity();
}

template <int D>
Vec<D> RigidShape<D>::position(double t) const {
    return origin + velocity * std::min(t, stop_time());
}

template <int D>
Vec<D> RigidShape<D>::velocity_at(double t) const {
    return t < stop_time() ? velocity : Vec<D>::Zero();
}

template <int D>
double RigidShape<D>::distance(const Vec<D>& x, double t, Vec<D>& n) const {
    const Vec<D> o = position(t);
    if (kind == Kind::Plane) {
        n = normal;
        return (x - o).dot(normal);
    }
    // Punch: the region |x_0 - o_0| <= half_width, x_1 >= o_1 (and all other axes free), with
    // rounded bottom corners: the signed distance of a rounded rectangle reaching far upward.
    const double tall = 1e3 * (half_width + corner_radius + 1.0);
    Vec<D> p = x - o;
    p[1] = up * p[1] - tall;  // centre of the tall rectangle, in the punch's own orientation
    double q[2] = {std::abs(p[0]) - (half_width - corner_radius), std::abs(p[1]) - (tall - corner_radius)};
    const double s[2] = {p[0] < 0 ? -1.0 : 1.0, p[1] < 0 ? -1.0 : 1.0};
    n = Vec<D>::Zero();
    if (q[0] > 0.0 || q[1] > 0.0) {
        const double m0 = std::max(q[0], 0.0), m1 = std::max(q[1], 0.0);
        const double len = std::hypot(m0, m1);
        n[0] = s[0] * m0 / len;
        n[1] = up * s[1] * m1 / len;
        return len - corner_radius;
    }
    const int k = q[0] > q[1] ? 0 : 1;
    n[k] = s[k] * (k == 1 ? up : 1.0);
    return q[k] - corner_radius;
}

template <int D>
void RigidShape<D>::validate() const {
    if (!velocity.allFinite()) throw std::invalid_argument("shape '" + name + "': non-finite velocity");
    if (kind == Kind::Plane) {
        if (std::abs(normal.norm() - 1.0) > 1e-12) throw std::invalid_argument("shape '" + name + "': the normal is not a unit vector");
    } else {
        if (D != 2) throw std::invalid_argument("shape '" + name + "': the rounded punch is 2-D only");
        if (!(half_width > 0.0) || !(corner_radius >= 0.0) || corner_radius > half_width)
            throw std::invalid_argument("shape '" + name + "': needs half_width > 0 and 0 <= corner_radius <= half_width");
    }
    if (kind == Kind::Punch && up != 1.0 && up != -1.0) throw std::invalid_argument("shape '" + name + "': up must be +1 or -1");
    if (!(stroke > 0.0)) throw std::invalid_argument("shape '" + name + "': the stroke must be positive");
}

template <int D>
void Contact<D>::run(StepContext<D>& ctx) {
    auto& s = ctx.state;
    const auto x = s.particles.vec(Field::Position);
    const auto v = s.particles.vec(Field::Velocity);
    const double* m = std::as_const(s.particles).scalar(Field::Mass);
    const double t = s.time_at(s.step + 1);  // positions are at t^{n+1} now
    for (std::size_t k = 0; k < shapes_.size(); ++k) {
        const RigidShape<D>& shape = shapes_[k];
        const Vec<D> vs = shape.velocity_at(t);
        // Own particles only; the impulse is an exact sum over every process's, so that every
        // process holds the one-process impulse.
        const std::array<double, D> got = ctx.template sum_owned<D>([&](Index b, Index e, std::array<ExactSum, D>& acc) {
            for (Index i = b; i < e; ++i) {
                Vec<D> n;
                const Vec<D> xi = x.get(i);
                const double d = shape.distance(xi, t, n);
                if (d >= 0.0) continue;
                x.set(i, xi - d * n);
                const Vec<D> vi = v.get(i);
                const double approach = vs.dot(n) - vi.dot(n);
                if (approach <= 0.0) continue;  // already leaving: free
                const Vec<D> dv = approach * n;
                v.set(i, vi + dv);
                for (int a = 0; a < D; ++a) acc[static_cast<std::size_t>(a)].add(m[i] * dv[a]);
            }
        });
        for (int a = 0; a < D; ++a) impulse_[k][a] += got[static_cast<std::size_t>(a)];
    }
}

template struct RigidShape<2>;
template struct RigidShape<3>;
template class Contact<2>;
template class Contact<3>;

}  // namespace ulsph
