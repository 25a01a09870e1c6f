/// Output writers: history.csv, VTU frames (zlib-compressed appended binary) with a ParaView .pvd
/// index (a distributed run: a .pvtu per frame naming one VTU piece per process), summary.json. Every file is written so that what is on disk stays readable if the run
/// stops: rows are flushed as they come, frames and the index are written to a temporary name and
/// renamed into place.
#pragma once

#include "ulsph/types.hpp"

#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace ulsph {

/// An output file or folder that cannot be written (the command line exits 4).
class OutputError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

/// Creates the run's folder and removes what an earlier run left there: summary.json,
/// history.csv, the frames/ VTU and PVTU files, ulsph's .pvd indexes and temporaries. Other files are kept.
void prepare_output_folder(const std::filesystem::path& dir);

class HistoryWriter {
public:
    HistoryWriter(const std::filesystem::path& file, std::vector<std::string> columns);
    void row(const std::vector<double>& values);
    const std::vector<std::string>& columns() const { return columns_; }

private:
    std::ofstream out_;
    std::filesystem::path file_;
    std::vector<std::string> columns_;
};

/// Point data of one frame: named arrays of n * components doubles, point-major.
struct FrameData {
    Index points = 0;
    std::vector<double> position;  ///< n * 3 (2-D scenes pad z = 0)
    std::vector<std::int64_t> id;
    struct Array {
        std::string name;
        int components;
        std::vector<double> values;
    };
    std::vector<Array> arrays;
};

class FrameWriter {
public:
    /// Frames go to dir/frames/<stem>_NNNNN.vtu, the index to dir/<stem>.pvd.
    FrameWriter(std::filesystem::path dir, std::string stem);
    void write(double time, const FrameData& frame);

    /// A run over several processes writes each frame in two parts. First every process writes
    /// its own particles, frames/<stem>_NNNNN_<rank>.vtu (a VTU frame of its own), and gets the
    /// piece's bytes; nothing lists it yet.
    double write_piece(double time, const FrameData& piece, int rank);
    /// Then, once every piece of the frame is on disk, process 0 writes frames/<stem>_NNNNN.pvtu
    /// naming the `pieces` pieces in rank order (its arrays those of `layout`, any piece's data)
    /// and lists it in the .pvd. `piece_bytes` is all the pieces' bytes (for bytes()).
    void write_parallel(double time, const FrameData& layout, int pieces, double piece_bytes);

    int frames() const { return static_cast<int>(entries_.size()); }
    /// Bytes of all frame files written so far.
    double bytes() const { return bytes_; }
    std::filesystem::path index_file() const { return dir_ / (stem_ + ".pvd"); }

private:
    void write_index() const;
    /// frames/<stem>_NNNNN followed by `suffix`.
    std::string frame_name(int frame, const std::string& suffix) const;
    std::filesystem::path dir_;
    std::string stem_;
    std::vector<std::pair<double, std::string>> entries_;
    int pieces_ = 0;  ///< frames this process has written a piece of
    double bytes_ = 0.0;
};

/// Minimal JSON building for summary.json.
class JsonObject {
public:
    JsonObject& add(const std::string& key, const std::string& value);
    JsonObject& add(const std::string& key, const char* value) { return add(key, std::string(value)); }
    JsonObject& add(const std::string& key, double value);
    JsonObject& add(const std::string& key, std::int64_t value);
    JsonObject& add(const std::string& key, int value) { return add(key, static_cast<std::int64_t>(value)); }
    JsonObject& add(const std::string& key, bool value);
    JsonObject& add_raw(const std::string& key, const std::string& json);
    JsonObject& add_null(const std::string& key) { return add_raw(key, "null"); }
    std::string str(int indent = 0) const;

private:
    std::vector<std::pair<std::string, std::string>> items_;
};
std::string json_escape(const std::string& s);
std::string json_number(double v);

/// Writes text to file through a temporary name and a rename, so readers never see half a file.
/// Throws OutputError, naming the file and the system's reason ("No space left on device"), after
/// removing the partial temporary: a failed write leaves the previous file, if any, as it was.
void write_file_atomically(const std::filesystem::path& file, const std::string& text);

}  // namespace ulsph
