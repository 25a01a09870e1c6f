#include "ulsph/output.hpp"

#include <zlib.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <iomanip>
#include <sstream>
#include <stdexcept>

namespace ulsph {
namespace {

/// VTK's zlib-compressed binary layout (header_type UInt64): the number of blocks, the
/// uncompressed block size, the size of a partial last block (0 if it is full), each block's
/// compressed size, then the compressed blocks.
class AppendedData {
public:
    static constexpr std::size_t block = 1 << 15;  // VTK's default block size

    /// Appends one array and returns its offset in the appended section.
    template <class T>
    std::size_t add(const std::vector<T>& values) {
        const std::size_t offset = data_.size();
        const auto* bytes = reinterpret_cast<const unsigned char*>(values.data());
        const std::size_t n = values.size() * sizeof(T);
        const std::size_t blocks = (n + block - 1) / block;
        std::vector<std::uint64_t> header{blocks, block, n % block};
        std::string compressed;
        for (std::size_t b = 0; b < blocks; ++b) {
            const std::size_t len = std::min(block, n - b * block);
            uLongf out = compressBound(static_cast<uLong>(len));
            std::string buf(out, '\0');
            if (compress2(reinterpret_cast<Bytef*>(buf.data()), &out, bytes + b * block, static_cast<uLong>(len),
                          Z_BEST_SPEED) != Z_OK)
                throw OutputError("zlib could not compress a frame array");
            header.push_back(out);
            compressed.append(buf.data(), out);
        }
        data_.append(reinterpret_cast<const char*>(header.data()), header.size() * sizeof(std::uint64_t));
        data_ += compressed;
        return offset;
    }
    const std::string& data() const { return data_; }

private:
    std::string data_;
};

std::vector<float> to_float(const std::vector<double>& v) { return std::vector<float>(v.begin(), v.end()); }

/// Runs a filesystem operation, turning its error into an OutputError that names the path.
template <class F>
void on_disk(const std::filesystem::path& p, const char* what, F&& f) {
    try {
        f();
    } catch (const std::filesystem::filesystem_error& e) {
        throw OutputError(std::string("cannot ") + what + " " + p.string() + ": " + e.code().message());
    }
}

/// Why the last write failed, as the system says it ("No space left on device", "File too large"),
/// when it said anything; errno is cleared before each write that uses this.
std::string write_failure() { return errno != 0 ? std::strerror(errno) : "disk full?"; }

/// Whether the first 4 kB of a file contain `needle`.
bool head_contains(const std::filesystem::path& p, const std::string& needle) {
    std::ifstream in(p, std::ios::binary);
    std::string head(4096, '\0');
    in.read(head.data(), static_cast<std::streamsize>(head.size()));
    head.resize(static_cast<std::size_t>(in.gcount()));
    return head.find(needle) != std::string::npos;
}

}  // namespace

void prepare_output_folder(const std::filesystem::path& dir) {
    namespace fs = std::filesystem;
    on_disk(dir, "create the output folder", [&] { fs::create_directories(dir); });
    on_disk(dir, "clean the output folder", [&] {
        for (const char* name : {"summary.json", "history.csv", "summary.json.tmp"}) fs::remove(dir / name);
        std::vector<fs::path> stale;
        for (const auto& e : fs::directory_iterator(dir)) {
            const fs::path p = e.path();
            // A .pvd is ours if it is a collection of frames/ files.
            if (e.is_regular_file() && (p.extension() == ".pvd" || p.string().ends_with(".pvd.tmp")) &&
                head_contains(p, "<VTKFile type=\"Collection\"") && head_contains(p, "file=\"frames/"))
                stale.push_back(p);
        }
        const fs::path frames = dir / "frames";
        if (fs::is_directory(frames))
            for (const auto& e : fs::directory_iterator(frames)) {
                const std::string n = e.path().filename().string();
                // One-process frames, a distributed run's .pvtu frames and their pieces.
                if (e.is_regular_file() && (n.ends_with(".vtu") || n.ends_with(".vtu.tmp") || n.ends_with(".pvtu") ||
                                            n.ends_with(".pvtu.tmp")))
                    stale.push_back(e.path());
            }
        for (const auto& p : stale) fs::remove(p);
        if (fs::is_directory(frames) && fs::is_empty(frames)) fs::remove(frames);
    });
}

void write_file_atomically(const std::filesystem::path& file, const std::string& text) {
    const std::filesystem::path tmp = file.string() + ".tmp";
    // A failed write removes its partial temporary: on a full disk the previous file (if any) is
    // what stays, with no .tmp beside it.
    const auto give_up = [&tmp](const std::string& why) {
        std::error_code ignored;
        std::filesystem::remove(tmp, ignored);
        throw OutputError(why);
    };
    {
        errno = 0;
        std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
        if (!out) give_up("cannot write " + tmp.string() + " (" + write_failure() + ")");
        out << text;
        out.flush();
        out.close();
        if (!out) give_up("error while writing " + tmp.string() + " (" + write_failure() + ")");
    }
    std::error_code ec;
    std::filesystem::rename(tmp, file, ec);
    if (ec) give_up("cannot rename a temporary file to " + file.string() + ": " + ec.message());
}

HistoryWriter::HistoryWriter(const std::filesystem::path& file, std::vector<std::string> columns)
    : out_(file, std::ios::trunc), file_(file), columns_(std::move(columns)) {
    if (!out_) throw OutputError("cannot write " + file.string());
    for (std::size_t k = 0; k < columns_.size(); ++k) out_ << (k ? "," : "") << columns_[k];
    errno = 0;
    out_ << '\n';
    out_.flush();
    if (!out_) throw OutputError("error while writing " + file.string() + " (" + write_failure() + ")");
}

void HistoryWriter::row(const std::vector<double>& values) {
    errno = 0;
    char buf[40];
    for (std::size_t k = 0; k < values.size(); ++k) {
        std::snprintf(buf, sizeof(buf), "%.12g", values[k]);
        out_ << (k ? "," : "") << buf;
    }
    out_ << '\n';
    out_.flush();  // a stopped run keeps every completed row
    if (!out_) throw OutputError("error while writing " + file_.string() + " (" + write_failure() + ")");
}

FrameWriter::FrameWriter(std::filesystem::path dir, std::string stem) : dir_(std::move(dir)), stem_(std::move(stem)) {
    on_disk(dir_ / "frames", "create", [&] { std::filesystem::create_directories(dir_ / "frames"); });
}

namespace {

/// <DataArray .../> or <PDataArray .../> (no format or offset) of the given type and components.
std::string array_tag(const char* tag, const char* type, const std::string& name, int components) {
    std::ostringstream a;
    a << "<" << tag << " type=\"" << type << "\"";
    if (!name.empty()) a << " Name=\"" << name << "\"";
    if (components > 1) a << " NumberOfComponents=\"" << components << "\"";
    return a.str();
}

/// A whole VTU file: the frame's points as vertices, its point data and time.
std::string vtu_text(double time, const FrameData& f) {
    const Index n = f.points;
    AppendedData data;
    auto array = [](const char* type, const std::string& array_name, int components, std::size_t offset) {
        return array_tag("DataArray", type, array_name, components) + " format=\"appended\" offset=\"" +
               std::to_string(offset) + "\"/>\n";
    };
    std::ostringstream s;
    s << "<?xml version=\"1.0\"?>\n"
      << "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\""
      << " compressor=\"vtkZLibDataCompressor\">\n"
      << "<UnstructuredGrid>\n";
    // The dataset's field data (VTK reads it here, not inside the Piece): the frame's time.
    s << "<FieldData><DataArray type=\"Float64\" Name=\"TimeValue\" NumberOfTuples=\"1\" format=\"ascii\">"
      << std::setprecision(17) << time << "</DataArray></FieldData>\n";
    s << "<Piece NumberOfPoints=\"" << n << "\" NumberOfCells=\"" << n << "\">\n";
    // Frames are for looking at: Float32 halves their size; history.csv keeps full precision.
    s << "<Points>\n" << array("Float32", "", 3, data.add(to_float(f.position))) << "</Points>\n";
    std::vector<std::int32_t> conn(static_cast<std::size_t>(n)), offs(static_cast<std::size_t>(n));
    std::vector<std::uint8_t> types(static_cast<std::size_t>(n), 1);  // VTK_VERTEX
    for (Index i = 0; i < n; ++i) {
        conn[static_cast<std::size_t>(i)] = static_cast<std::int32_t>(i);
        offs[static_cast<std::size_t>(i)] = static_cast<std::int32_t>(i + 1);
    }
    s << "<Cells>\n" << array("Int32", "connectivity", 1, data.add(conn)) << array("Int32", "offsets", 1, data.add(offs))
      << array("UInt8", "types", 1, data.add(types)) << "</Cells>\n<PointData>\n";
    s << array("Int64", "id", 1, data.add(f.id));
    for (const auto& a : f.arrays) s << array("Float32", a.name, a.components, data.add(to_float(a.values)));
    // Raw binary after the underscore: readers take the XML head up to <AppendedData>.
    s << "</PointData>\n</Piece>\n</UnstructuredGrid>\n<AppendedData encoding=\"raw\">\n_";
    std::string text = s.str();
    text += data.data();
    text += "\n</AppendedData>\n</VTKFile>\n";
    return text;
}

}  // namespace

std::string FrameWriter::frame_name(int frame, const std::string& suffix) const {
    char number[16];
    std::snprintf(number, sizeof(number), "%05d", frame);
    return "frames/" + stem_ + "_" + number + suffix;
}

void FrameWriter::write(double time, const FrameData& f) {
    const std::string rel = frame_name(frames(), ".vtu");
    const std::string text = vtu_text(time, f);
    write_file_atomically(dir_ / rel, text);
    bytes_ += static_cast<double>(text.size());
    entries_.emplace_back(time, rel);
    write_index();
}

double FrameWriter::write_piece(double time, const FrameData& piece, int rank) {
    const std::string text = vtu_text(time, piece);
    write_file_atomically(dir_ / frame_name(pieces_, "_" + std::to_string(rank) + ".vtu"), text);
    ++pieces_;
    return static_cast<double>(text.size());
}

void FrameWriter::write_parallel(double time, const FrameData& layout, int pieces, double piece_bytes) {
    if (pieces_ != frames() + 1)
        throw std::logic_error("FrameWriter::write_parallel: this process has not written its piece of the frame");
    const std::string rel = frame_name(frames(), ".pvtu");
    // VTK's PUnstructuredGrid: the arrays' types and components, then each piece's file,
    // relative to the .pvtu (they are beside it). The time is in each piece's field data.
    std::ostringstream s;
    s << "<?xml version=\"1.0\"?>\n"
      << "<VTKFile type=\"PUnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n"
      << "<PUnstructuredGrid GhostLevel=\"0\">\n<PPointData>\n"
      << array_tag("PDataArray", "Int64", "id", 1) << "/>\n";
    for (const auto& a : layout.arrays) s << array_tag("PDataArray", "Float32", a.name, a.components) << "/>\n";
    s << "</PPointData>\n<PPoints>\n" << array_tag("PDataArray", "Float32", "", 3) << "/>\n</PPoints>\n";
    const std::string base = std::filesystem::path(frame_name(frames(), "")).filename().string();
    for (int r = 0; r < pieces; ++r) s << "<Piece Source=\"" << base << "_" << r << ".vtu\"/>\n";
    s << "</PUnstructuredGrid>\n</VTKFile>\n";
    write_file_atomically(dir_ / rel, s.str());
    bytes_ += piece_bytes + static_cast<double>(s.str().size());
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
