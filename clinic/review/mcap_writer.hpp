#pragma once
// Minimal MCAP writer (https://mcap.dev spec, version 0): magic, header,
// schema and channel records, messages in chunks (zstd-compressed, or
// uncompressed) with message indexes, data-end with the data-section CRC, a
// summary section (schemas, channels, statistics, chunk indexes, summary
// offsets), footer with the summary CRC, closing magic. Enough for Foxglove
// and the @mcap readers to open the file indexed.
//
// The file is written to "<path>.partial" and renamed on close()
// (files::AtomicFile), so a failed export never leaves a truncated file under
// the requested name; it is created owner-only (0600) whatever the umask.
// Not thread-safe.
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "device/core/atomic_file.hpp"
#include "device/core/result.hpp"

namespace rehab::review {

std::uint32_t crc32(const void* data, std::size_t n, std::uint32_t crc = 0) noexcept;

class McapWriter {
 public:
  McapWriter() = default;
  ~McapWriter() = default;  // an unclosed writer removes its partial file (AtomicFile)
  McapWriter(const McapWriter&) = delete;
  McapWriter& operator=(const McapWriter&) = delete;

  enum class Compression { kNone, kZstd };
  // chunk_size: uncompressed bytes of messages per chunk.
  Status open(const std::string& path, const std::string& profile = "", std::size_t chunk_size = 1 << 20,
              Compression compression = Compression::kZstd);
  std::uint16_t add_schema(const std::string& name, const std::string& encoding, const std::string& data);
  std::uint16_t add_channel(std::uint16_t schema_id, const std::string& topic, const std::string& message_encoding,
                            const std::map<std::string, std::string>& metadata = {});
  // log_time / publish_time: ns since the Unix epoch.
  void write_message(std::uint16_t channel_id, std::uint32_t sequence, std::uint64_t log_time,
                     std::uint64_t publish_time, const std::string& data);
  Status close();

 private:
  struct Channel {
    std::uint16_t id, schema_id;
    std::string topic, encoding;
    std::map<std::string, std::string> metadata;
  };
  struct Schema {
    std::uint16_t id;
    std::string name, encoding, data;
  };
  struct ChunkIndex {
    std::uint64_t start_time, end_time, offset, length, index_length, size, compressed_size;
    std::string compression;
    std::map<std::uint16_t, std::uint64_t> index_offsets;
  };
  void emit(const std::string& bytes);  // to the file, through the data CRC
  void flush_chunk();

  std::string path_;
  std::unique_ptr<files::AtomicFile> file_;
  bool closed_ = false;
  std::uint64_t offset_ = 0;
  std::uint32_t data_crc_ = 0;
  std::size_t chunk_size_ = 1 << 20;
  Compression compression_ = Compression::kZstd;
  bool compress_failed_ = false;
  std::vector<Schema> schemas_;
  std::vector<Channel> channels_;
  // Current chunk.
  std::string chunk_;
  std::uint64_t chunk_start_ = 0, chunk_end_ = 0;
  std::map<std::uint16_t, std::vector<std::pair<std::uint64_t, std::uint64_t>>> chunk_index_;
  std::vector<ChunkIndex> chunks_;
  // Statistics.
  std::uint64_t messages_ = 0, first_time_ = 0, last_time_ = 0;
  std::map<std::uint16_t, std::uint64_t> per_channel_;
};

}  // namespace rehab::review
