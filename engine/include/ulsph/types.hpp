/// Basic types: indices, small fixed-size vectors and matrices, aligned padded buffers.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <new>
#include <utility>

namespace ulsph {

using Index = std::int64_t;
/// Neighbour indices are 32-bit: it halves the bandwidth of the hottest arrays.
using NeighbourIndex = std::uint32_t;

template <int D> using Vec = Eigen::Matrix<double, D, 1>;
template <int D> using Mat = Eigen::Matrix<double, D, D>;

/// Every per-particle and per-pair array is padded to a multiple of this many doubles
/// (one AVX-512 register, one 64-byte cache line) and aligned to 64 bytes.
inline constexpr Index simd_width = 8;
inline constexpr std::size_t buffer_alignment = 64;

constexpr Index padded_size(Index n) { return (n + simd_width - 1) / simd_width * simd_width; }

/// A 64-byte aligned array of doubles whose capacity is padded to simd_width; the padding is
/// zero so vector loops may read it.
class AlignedBuffer {
public:
    AlignedBuffer() = default;
    explicit AlignedBuffer(Index n) { resize(n); }
    AlignedBuffer(const AlignedBuffer& o) { *this = o; }
    AlignedBuffer& operator=(const AlignedBuffer& o) {
        if (this != &o) {
            resize(o.size_);
            if (o.padded_ > 0) std::memcpy(data_, o.data_, sizeof(double) * o.padded_);
        }
        return *this;
    }
    AlignedBuffer(AlignedBuffer&& o) noexcept { swap(o); }
    AlignedBuffer& operator=(AlignedBuffer&& o) noexcept { swap(o); return *this; }
    ~AlignedBuffer() { release(); }

    void resize(Index n) {
        const Index padded = padded_size(n);
        if (padded != padded_) {
            release();
            if (padded > 0) {
                data_ = static_cast<double*>(
                    ::operator new[](sizeof(double) * padded, std::align_val_t(buffer_alignment)));
            }
            padded_ = padded;
        }
        size_ = n;
        if (padded_ > 0) std::memset(data_, 0, sizeof(double) * padded_);
    }
    void swap(AlignedBuffer& o) noexcept {
        std::swap(data_, o.data_);
        std::swap(size_, o.size_);
        std::swap(padded_, o.padded_);
    }
    double* data() { return data_; }
    const double* data() const { return data_; }
    Index size() const { return size_; }
    Index padded() const { return padded_; }
    double& operator[](Index i) { return data_[i]; }
    double operator[](Index i) const { return data_[i]; }
    std::size_t bytes() const { return sizeof(double) * static_cast<std::size_t>(padded_); }

private:
    void release() {
        if (data_) ::operator delete[](data_, std::align_val_t(buffer_alignment));
        data_ = nullptr;
        padded_ = 0;
        size_ = 0;
    }
    double* data_ = nullptr;
    Index size_ = 0;
    Index padded_ = 0;
};

}  // namespace ulsph
