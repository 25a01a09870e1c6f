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
/// The indices [begin, end).
struct IndexRange {
    Index begin = 0;
    Index end = 0;
};

// DontAlign: the engine is compiled with -march=native and a host may not be; over-aligned
// Eigen types (a 2x2 matrix is 32-byte aligned under AVX, 16 under SSE) would give the two sides
// different layouts of the same struct. Unaligned fixed-size types have one layout everywhere.
template <int D> using Vec = Eigen::Matrix<double, D, 1, Eigen::ColMajor | Eigen::DontAlign>;
template <int D> using Mat = Eigen::Matrix<double, D, D, Eigen::ColMajor | Eigen::DontAlign>;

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
            if (o.size_ > 0) std::memcpy(data_, o.data_, sizeof(double) * padded_size(o.size_));
        }
        return *this;
    }
    AlignedBuffer(AlignedBuffer&& o) noexcept { swap(o); }
    AlignedBuffer& operator=(AlignedBuffer&& o) noexcept { swap(o); return *this; }
    ~AlignedBuffer() { release(); }

    /// Sets the size to n with every value (and the padding) zero.
    void resize(Index n) {
        reserve_exact(padded_size(n));
        size_ = n;
        if (capacity_ > 0) std::memset(data_, 0, sizeof(double) * capacity_);
    }
    /// Sets the size to n keeping the memory when it is large enough (no reallocation, no
    /// clearing): for scratch and per-pair arrays rebuilt at every reference update. Only the
    /// padding past n is zeroed; the values themselves are left for the caller to overwrite.
    void resize_for_overwrite(Index n) {
        const Index padded = padded_size(n);
        if (padded > capacity_) reserve_exact(padded + padded / 4);
        size_ = n;
        for (Index k = n; k < padded; ++k) data_[k] = 0.0;
    }
    void swap(AlignedBuffer& o) noexcept {
        std::swap(data_, o.data_);
        std::swap(size_, o.size_);
        std::swap(capacity_, o.capacity_);
    }
    double* data() { return data_; }
    const double* data() const { return data_; }
    Index size() const { return size_; }
    Index padded() const { return padded_size(size_); }
    Index capacity() const { return capacity_; }
    double& operator[](Index i) { return data_[i]; }
    double operator[](Index i) const { return data_[i]; }
    std::size_t bytes() const { return sizeof(double) * static_cast<std::size_t>(capacity_); }

private:
    void reserve_exact(Index capacity);
    void release();
    double* data_ = nullptr;
    Index size_ = 0;
    Index capacity_ = 0;
};

/// Allocates large blocks 2 MiB aligned and advised as huge pages (first-touch faults of 4 KiB
/// pages dominate a fresh 100 MB array on this machine's VMs); small blocks as usual.
void* huge_page_allocate(std::size_t bytes);
void huge_page_free(void* p, std::size_t bytes) noexcept;

template <class T>
struct HugePageAllocator {
    using value_type = T;
    HugePageAllocator() = default;
    template <class U>
    HugePageAllocator(const HugePageAllocator<U>&) noexcept {}
    T* allocate(std::size_t n) { return static_cast<T*>(huge_page_allocate(n * sizeof(T))); }
    void deallocate(T* p, std::size_t n) noexcept { huge_page_free(p, n * sizeof(T)); }
    template <class U>
    bool operator==(const HugePageAllocator<U>&) const noexcept { return true; }
};

}  // namespace ulsph
