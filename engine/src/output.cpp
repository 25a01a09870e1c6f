#include "ulsph/output.hpp"

#include <cmath>
#include <cstdio>
#include <iomanip>
#include <sstream>
#include <stdexcept>

namespace ulsph {
namespace {

std::string base64(const unsigned char* data, std::size_t n) {
    static const char* table = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    std::string out;
    out.reserve((n + 2) / 3 * 4);
    std::size_t i = 0;
    for (; i + 2 < n; i += 3) {
        const unsigned v = (unsigned(data[i]) << 16) | (unsigned(data[i + 1]) << 8) | data[i + 2];
        out += table[(v >> 18) & 63];
        out += table[(v >> 12) & 63];
        out += table[(v >> 6) & 63];
        out += table[v & 63];
    }
    if (i < n) {
        unsigned v = unsigned(data[i]) << 16;
        if (i + 1 < n) v |= unsigned(data[i + 1]) << 8;
        out += table[(v >> 18) & 63];
        out += table[(v >> 12) & 63];
        out += i + 1 < n ? table[(v >> 6) & 63] : '=';
        out += '=';
    }
    return out;
}

/// VTK inline binary: base64 of a UInt64 byte count, then base64 of the data.
template <class T>
std::string vtk_binary(const std::vector<T>& values) {
    const std::uint64_t bytes = values.size() * sizeof(T);
    return base64(reinterpret_cast<const unsigned char*>(&bytes), sizeof(bytes)) +
           base64(reinterpret_cast<const unsigned char*>(values.data()), bytes);
}

std::vector<float> to_float(const std::vector<double>& v) { return std::vector<float>(v.begin(), v.end()); }

}  // namespace

void write_file_atomically(const std::filesystem::path& file, const std::string& text) {
    const std::filesystem::path tmp = file.string() + ".tmp";
    {
        std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
        if (!out) throw std::runtime_error("cannot write " + tmp.string());
        out << text;
        out.flush();
        if (!out) throw std::runtime_error("error while writing " + tmp.string());
    }
    std::filesystem::rename(tmp, file);
}

HistoryWriter::HistoryWriter(const std::filesystem::path& file, std::vector<std::string> columns)
    : out_(file, std::ios::trunc), columns_(std::move(columns)) {
    if (!out_) throw std::runtime_error("cannot write " + file.string());
    for (std::size_t k = 0; k < columns_.size(); ++k) out_ << (k ? "," : "") << columns_[k];
    out_ << '\n';
    out_.flush();
}

void HistoryWriter::row(const std::vector<double>& values) {
    char buf[40];
    for (std::size_t k = 0; k < values.size(); ++k) {
        std::snprintf(buf, sizeof(buf), "%.12g", values[k]);
        out_ << (k ? "," : "") << buf;
    }
    out_ << '\n';
    out_.flush();  // a stopped run keeps every completed row
}

FrameWriter::FrameWriter(std::filesystem::path dir, std::string stem) : dir_(std::move(dir)), stem_(std::move(stem)) {
    std::filesystem::create_directories(dir_ / "frames");
}

void FrameWriter::write(double time, const FrameData& f) {
    char name[64];
    std::snprintf(name, sizeof(name), "%05d.vtu", frames());
    const std::string rel = "frames/" + stem_ + "_" + name;
    std::ostringstream s;
    const Index n = f.points;
    s << "<?xml version=\"1.0\"?>\n"
      << "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n"
      << "<UnstructuredGrid>\n<Piece NumberOfPoints=\"" << n << "\" NumberOfCells=\"" << n << "\">\n";
    s << "<FieldData><DataArray type=\"Float64\" Name=\"TimeValue\" NumberOfTuples=\"1\" format=\"ascii\">"
      << std::setprecision(17) << time << "</DataArray></FieldData>\n";
    // Frames are for looking at: Float32 halves their size; history.csv keeps full precision.
    s << "<Points><DataArray type=\"Float32\" NumberOfComponents=\"3\" format=\"binary\">\n"
      << vtk_binary(to_float(f.position)) << "\n</DataArray></Points>\n";
    std::vector<std::int32_t> conn(static_cast<std::size_t>(n)), offs(static_cast<std::size_t>(n));
    std::vector<std::uint8_t> types(static_cast<std::size_t>(n), 1);  // VTK_VERTEX
    for (Index i = 0; i < n; ++i) {
        conn[static_cast<std::size_t>(i)] = static_cast<std::int32_t>(i);
        offs[static_cast<std::size_t>(i)] = static_cast<std::int32_t>(i + 1);
    }
    s << "<Cells>\n<DataArray type=\"Int32\" Name=\"connectivity\" format=\"binary\">\n" << vtk_binary(conn)
      << "\n</DataArray>\n<DataArray type=\"Int32\" Name=\"offsets\" format=\"binary\">\n" << vtk_binary(offs)
      << "\n</DataArray>\n<DataArray type=\"UInt8\" Name=\"types\" format=\"binary\">\n" << vtk_binary(types)
      << "\n</DataArray>\n</Cells>\n<PointData>\n";
    s << "<DataArray type=\"Int64\" Name=\"id\" format=\"binary\">\n" << vtk_binary(f.id) << "\n</DataArray>\n";
    for (const auto& a : f.arrays)
        s << "<DataArray type=\"Float32\" Name=\"" << a.name << "\" NumberOfComponents=\"" << a.components
          << "\" format=\"binary\">\n" << vtk_binary(to_float(a.values)) << "\n</DataArray>\n";
    s << "</PointData>\n</Piece>\n</UnstructuredGrid>\n</VTKFile>\n";
    write_file_atomically(dir_ / rel, s.str());
    entries_.emplace_back(time, rel);
    write_index();
}

void FrameWriter::write_index() const {
    std::ostringstream s;
    s << "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n<Collection>\n";
    s << std::setprecision(12);
    for (const auto& [t, file] : entries_)
        s << "  <DataSet timestep=\"" << t << "\" part=\"0\" file=\"" << file << "\"/>\n";
    s << "</Collection>\n</VTKFile>\n";
    write_file_atomically(index_file(), s.str());
}

std::string json_escape(const std::string& in) {
    std::string out = "\"";
    for (char ch : in) {
        switch (ch) {
        case '"': out += "\\\""; break;
        case '\\': out += "\\\\"; break;
        case '\n': out += "\\n"; break;
        case '\t': out += "\\t"; break;
        case '\r': out += "\\r"; break;
        default:
            if (static_cast<unsigned char>(ch) < 0x20) {
                char buf[8];
                std::snprintf(buf, sizeof(buf), "\\u%04x", ch);
                out += buf;
            } else {
                out += ch;
            }
        }
    }
    return out + "\"";
}

std::string json_number(double v) {
    if (!std::isfinite(v)) return "null";
    char buf[40];
    std::snprintf(buf, sizeof(buf), "%.12g", v);
    return buf;
}

JsonObject& JsonObject::add(const std::string& key, const std::string& value) { return add_raw(key, json_escape(value)); }
JsonObject& JsonObject::add(const std::string& key, double value) { return add_raw(key, json_number(value)); }
JsonObject& JsonObject::add(const std::string& key, std::int64_t value) { return add_raw(key, std::to_string(value)); }
JsonObject& JsonObject::add(const std::string& key, bool value) { return add_raw(key, value ? "true" : "false"); }
JsonObject& JsonObject::add_raw(const std::string& key, const std::string& json) {
    items_.emplace_back(key, json);
    return *this;
}
std::string JsonObject::str(int indent) const {
    const std::string pad(static_cast<std::size_t>(indent + 2), ' ');
    std::string s = "{\n";
    for (std::size_t k = 0; k < items_.size(); ++k)
        s += pad + json_escape(items_[k].first) + ": " + items_[k].second + (k + 1 < items_.size() ? ",\n" : "\n");
    return s + std::string(static_cast<std::size_t>(indent), ' ') + "}";
}

}  // namespace ulsph
