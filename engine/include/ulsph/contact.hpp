/// Rigid frictionless unilateral contact with planes and a rounded punch (METHOD.md section 8).
#pragma once

#include "ulsph/pipeline.hpp"

#include <limits>
#include <string>
#include <vector>

namespace ulsph {

/// A rigid shape moving at a prescribed velocity (until it has travelled `stroke`, then at rest).
template <int D>
struct RigidShape {
    enum class Kind { Plane, Punch };
    std::string name;
    Kind kind = Kind::Plane;
    Vec<D> origin = Vec<D>::Zero();  ///< plane: a point on it; punch: the centre of its flat bottom
    Vec<D> normal = Vec<D>::Zero();  ///< plane: unit normal from the wall into the body's side
    Vec<D> velocity = Vec<D>::Zero();
    double stroke = std::numeric_limits<double>::infinity();  ///< travel before it stops
    double half_width = 0.0;     ///< punch: half-width of its flat bottom plus corners (along x)
    double corner_radius = 0.0;  ///< punch: radius of its two bottom corners
    double up = 1.0;             ///< punch: +1 reaches towards +y from its flat face, -1 towards -y

    double stop_time() const;
    Vec<D> position(double t) const;      ///< where `origin` is at time t
    Vec<D> velocity_at(double t) const;
    /// Signed distance of x from the shape's surface at time t (negative inside the shape) and
    /// the unit normal pointing out of the shape.
    double distance(const Vec<D>& x, double t, Vec<D>& n) const;
    /// Throws std::invalid_argument on an inconsistent shape.
    void validate() const;
};

/// After the drift: a particle found inside a shape goes back onto its surface along the normal,
/// its normal velocity becomes the shape's if it was approaching (the tangential part is kept),
/// and it is free to leave. The momentum so given to the body is accumulated per shape; the
/// reaction on the shape is minus its rate.
template <int D>
class Contact final : public Stage<D> {
public:
    explicit Contact(std::vector<RigidShape<D>> shapes) : shapes_(std::move(shapes)), impulse_(shapes_.size()) {
        for (auto& p : impulse_) p = Vec<D>::Zero();
    }
    std::string name() const override { return "rigid_contact"; }
    Access access() const override { return {{Field::Position, Field::Velocity, Field::Mass}, {Field::Position, Field::Velocity}}; }
    void run(StepContext<D>& ctx) override;

    const std::vector<RigidShape<D>>& shapes() const { return shapes_; }
    /// Total momentum the contact with shape k has given to the body since t = 0.
    const Vec<D>& impulse(std::size_t k) const { return impulse_[k]; }
    /// Sets the momentum given so far to shape k (a copy of a distributed run's, for its outputs).
    void set_impulse(std::size_t k, const Vec<D>& p) { impulse_[k] = p; }

private:
    std::vector<RigidShape<D>> shapes_;
    std::vector<Vec<D>> impulse_;
};

}  // namespace ulsph
