#include "clinic/review/mcap_writer.hpp"

#include <zstd.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <filesystem>
#include <limits>

namespace rehab::review {
namespace {

constexpr char kMagic[] = {'\x89', 'M', 'C', 'A', 'P', '0', '\r', '\n'};

enum Op : std::uint8_t {
  kHeader = 0x01,
  kFooter = 0x02,
  kSchema = 0x03,
  kChannel = 0x04,
  kMessage = 0x05,
  kChunk = 0x06,
  kMessageIndex = 0x07,
  kChunkIndex = 0x08,
  kStatistics = 0x0B,
  kSummaryOffset = 0x0E,
  kDataEnd = 0x0F,
};

const std::array<std::uint32_t, 256>& crc_table() {
  static const auto table = [] {
    std::array<std::uint32_t, 256> t{};
    for (std::uint32_t i = 0; i < 256; ++i) {
      std::uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
      t[i] = c;
    }
    return t;
  }();
  return table;
}

// Little-endian serialisation helpers.
struct Buf {
  std::string b;
  void u8(std::uint8_t v) { b.push_back(static_cast<char>(v)); }
  void u16(std::uint16_t v) { le(v, 2); }
  void u32(std::uint32_t v) { le(v, 4); }
  void u64(std::uint64_t v) { le(v, 8); }
  void str(const std::string& s) {
    u32(static_cast<std::uint32_t>(s.size()));
    b += s;
  }
  void bytes32(const std::string& s) { str(s); }
  void le(std::uint64_t v, int n) {
    for (int i = 0; i < n; ++i) b.push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
  }
};

std::string record(std::uint8_t op, const std::string& content) {
  Buf r;
  r.u8(op);
  r.u64(content.size());
  r.b += content;
  return r.b;
}

std::string string_map(const std::map<std::string, std::string>& m) {
  Buf inner;
  for (const auto& [k, v] : m) {
    inner.str(k);
    inner.str(v);
  }
  Buf out;
  out.u32(static_cast<std::uint32_t>(inner.b.size()));
  out.b += inner.b;
  return out.b;
}

std::string schema_record(std::uint16_t id, const std::string& name, const std::string& enc, const std::string& data) {
  Buf c;
  c.u16(id);
  c.str(name);
  c.str(enc);
  c.bytes32(data);
  return record(kSchema, c.b);
}

std::string channel_record(std::uint16_t id, std::uint16_t schema, const std::string& topic, const std::string& enc,
                           const std::map<std::string, std::string>& meta) {
  Buf c;
  c.u16(id);
  c.u16(schema);
  c.str(topic);
  c.str(enc);
  c.b += string_map(meta);
  return record(kChannel, c.b);
}

}  // namespace

std::uint32_t crc32(const void* data, std::size_t n, std::uint32_t crc) noexcept {
  const auto& t = crc_table();
  const auto* p = static_cast<const unsigned char*>(data);
  crc = ~crc;
  for (std::size_t i = 0; i < n; ++i) crc = t[(crc ^ p[i]) & 0xFF] ^ (crc >> 8);
  return ~crc;
}

Status McapWriter::open(const std::string& path, const std::string& profile, std::size_t chunk_size,
                        Compression compression) {
  path_ = path;
  chunk_size_ = std::max<std::size_t>(chunk_size, 1024);
  compression_ = compression;
  file_ = std::make_unique<files::AtomicFile>(path);
  if (!file_->opened()) return file_->status();
  emit(std::string(kMagic, sizeof kMagic));
  Buf h;
  h.str(profile);
  h.str("rehablink rehab-review");
  emit(record(kHeader, h.b));
  return {};
}

void McapWriter::emit(const std::string& bytes) {
  file_->out().write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  data_crc_ = crc32(bytes.data(), bytes.size(), data_crc_);
  offset_ += bytes.size();
}

std::uint16_t McapWriter::add_schema(const std::string& name, const std::string& encoding, const std::string& data) {
  const auto id = static_cast<std::uint16_t>(schemas_.size() + 1);  // 0 is reserved (no schema)
  schemas_.push_back({id, name, encoding, data});
  emit(schema_record(id, name, encoding, data));
  return id;
}

std::uint16_t McapWriter::add_channel(std::uint16_t schema_id, const std::string& topic, const std::string& enc,
                                      const std::map<std::string, std::string>& metadata) {
  const auto id = static_cast<std::uint16_t>(channels_.size());
  channels_.push_back({id, schema_id, topic, enc, metadata});
  emit(channel_record(id, schema_id, topic, enc, metadata));
  return id;
}

void McapWriter::write_message(std::uint16_t channel, std::uint32_t sequence, std::uint64_t log_time,
                               std::uint64_t publish_time, const std::string& data) {
  if (chunk_.empty()) {
    chunk_start_ = log_time;
    chunk_end_ = log_time;
  }
  chunk_start_ = std::min(chunk_start_, log_time);
  chunk_end_ = std::max(chunk_end_, log_time);
  chunk_index_[channel].emplace_back(log_time, chunk_.size());
  Buf m;
  m.u16(channel);
  m.u32(sequence);
  m.u64(log_time);
  m.u64(publish_time);
  m.b += data;
  chunk_ += record(kMessage, m.b);
  if (messages_ == 0) first_time_ = last_time_ = log_time;
  first_time_ = std::min(first_time_, log_time);
  last_time_ = std::max(last_time_, log_time);
  ++messages_;
  ++per_channel_[channel];
  if (chunk_.size() >= chunk_size_) flush_chunk();
}

void McapWriter::flush_chunk() {
  if (chunk_.empty()) return;
  ChunkIndex ci{};
  ci.start_time = chunk_start_;
  ci.end_time = chunk_end_;
  ci.offset = offset_;
  ci.size = chunk_.size();
  std::string body;  // the records, compressed or not
  std::string compression;
  if (compression_ == Compression::kZstd) {
    body.resize(ZSTD_compressBound(chunk_.size()));
    const std::size_t n = ZSTD_compress(body.data(), body.size(), chunk_.data(), chunk_.size(), 3);
    if (ZSTD_isError(n)) {
      compress_failed_ = true;  // reported by close(); the chunk goes out uncompressed
      body = chunk_;
    } else {
      body.resize(n);
      compression = "zstd";
    }
  } else {
    body = chunk_;
  }
  ci.compressed_size = body.size();
  ci.compression = compression;
  Buf c;
  c.u64(chunk_start_);
  c.u64(chunk_end_);
  c.u64(chunk_.size());
  c.u32(crc32(chunk_.data(), chunk_.size()));  // of the uncompressed records
  c.str(compression);
  c.u64(body.size());
  c.b += body;
  const std::string rec = record(kChunk, c.b);
  ci.length = rec.size();
  emit(rec);
  const std::uint64_t index_start = offset_;
  for (const auto& [channel, entries] : chunk_index_) {
    Buf mi;
    mi.u16(channel);
    mi.u32(static_cast<std::uint32_t>(entries.size() * 16));
    for (const auto& [t, off] : entries) {
      mi.u64(t);
      mi.u64(off);
    }
    ci.index_offsets[channel] = offset_;
    emit(record(kMessageIndex, mi.b));
  }
  ci.index_length = offset_ - index_start;
  chunks_.push_back(std::move(ci));
  chunk_.clear();
  chunk_index_.clear();
}

Status McapWriter::close() {
  if (!file_ || !file_->opened()) return error("mcap: not open");
  if (closed_) return {};
  flush_chunk();
  Buf de;
  de.u32(data_crc_);
  emit(record(kDataEnd, de.b));

  // Summary section; its CRC runs from here through the footer's offsets.
  const std::uint64_t summary_start = offset_;
  std::uint32_t summary_crc = 0;
  auto put = [&](const std::string& bytes) {
    file_->out().write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    summary_crc = crc32(bytes.data(), bytes.size(), summary_crc);
    offset_ += bytes.size();
  };
  struct Group {
    std::uint8_t op;
    std::uint64_t start, length;
  };
  std::vector<Group> groups;
  auto group = [&](std::uint8_t op, const std::vector<std::string>& recs) {
    if (recs.empty()) return;
    const auto start = offset_;
    for (const auto& r : recs) put(r);
    groups.push_back({op, start, offset_ - start});
  };
  std::vector<std::string> recs;
  for (const auto& s : schemas_) recs.push_back(schema_record(s.id, s.name, s.encoding, s.data));
  group(kSchema, recs);
  recs.clear();
  for (const auto& c : channels_) recs.push_back(channel_record(c.id, c.schema_id, c.topic, c.encoding, c.metadata));
  group(kChannel, recs);
  {
    Buf st;
    st.u64(messages_);
    st.u16(static_cast<std::uint16_t>(schemas_.size()));
    st.u32(static_cast<std::uint32_t>(channels_.size()));
    st.u32(0);  // attachments
    st.u32(0);  // metadata
    st.u32(static_cast<std::uint32_t>(chunks_.size()));
    st.u64(first_time_);
    st.u64(last_time_);
    Buf counts;
    for (const auto& [ch, n] : per_channel_) {
      counts.u16(ch);
      counts.u64(n);
    }
    st.u32(static_cast<std::uint32_t>(counts.b.size()));
    st.b += counts.b;
    group(kStatistics, {record(kStatistics, st.b)});
  }
  recs.clear();
  for (const auto& ci : chunks_) {
    Buf c;
    c.u64(ci.start_time);
    c.u64(ci.end_time);
    c.u64(ci.offset);
    c.u64(ci.length);
    Buf offs;
    for (const auto& [ch, off] : ci.index_offsets) {
      offs.u16(ch);
      offs.u64(off);
    }
    c.u32(static_cast<std::uint32_t>(offs.b.size()));
    c.b += offs.b;
    c.u64(ci.index_length);
    c.str(ci.compression);
    c.u64(ci.compressed_size);
    c.u64(ci.size);
    recs.push_back(record(kChunkIndex, c.b));
  }
  group(kChunkIndex, recs);
  const std::uint64_t summary_offset_start = offset_;
  for (const auto& g : groups) {
    Buf so;
    so.u8(g.op);
    so.u64(g.start);
    so.u64(g.length);
    put(record(kSummaryOffset, so.b));
  }
  Buf footer_prefix;
  footer_prefix.u8(kFooter);
  footer_prefix.u64(8 + 8 + 4);
  footer_prefix.u64(summary_start);
  footer_prefix.u64(summary_offset_start);
  summary_crc = crc32(footer_prefix.b.data(), footer_prefix.b.size(), summary_crc);
  Buf footer = footer_prefix;
  footer.u32(summary_crc);
  file_->out().write(footer.b.data(), static_cast<std::streamsize>(footer.b.size()));
  file_->out().write(kMagic, sizeof kMagic);
  closed_ = true;
  if (compress_failed_) {
    file_->abandon();
    return error(path_ + ": zstd could not compress a chunk (out of memory?)");
  }
  return file_->commit();
}

}  // namespace rehab::review
