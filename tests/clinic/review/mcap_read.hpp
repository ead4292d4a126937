#pragma once
// Reads back what McapWriter wrote, for the review tests: schemas, channels
// and every message of the zstd chunks (CRCs of their records checked with
// gtest expectations). Test helper, not a general MCAP reader.
#include <gtest/gtest.h>
#include <zstd.h>

#include <cstdint>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "clinic/review/mcap_writer.hpp"

namespace rehab::review::test {

inline std::uint64_t le(const std::string& b, std::size_t at, int bytes) {
  std::uint64_t v = 0;
  for (int i = 0; i < bytes; ++i) v |= static_cast<std::uint64_t>(static_cast<unsigned char>(b[at + static_cast<std::size_t>(i)])) << (8 * i);
  return v;
}

struct McapContent {
  std::map<std::string, std::pair<std::string, std::string>> schema_of;  // topic -> (schema name, encoding)
  std::map<std::string, std::string> schema_data_of;                     // topic -> schema text
  std::map<std::string, std::string> encoding_of;                        // topic -> message encoding
  std::map<std::string, std::vector<std::string>> messages;              // topic -> payloads, in file order
  std::size_t chunks = 0;
  std::size_t data_end = 0;  // offset of the data-end record
};

// b: the whole file; data_end: offset of its data-end record.
inline McapContent read_mcap(const std::string& b, std::size_t data_end) {
  McapContent m;
  m.data_end = data_end;
  auto str_at = [](const std::string& buf, std::size_t& at) {
    const auto len = static_cast<std::size_t>(le(buf, at, 4));
    std::string v = buf.substr(at + 4, len);
    at += 4 + len;
    return v;
  };
  std::map<std::uint16_t, std::string> topic_of;
  std::map<std::uint16_t, std::pair<std::string, std::string>> schemas;
  std::map<std::uint16_t, std::string> schema_data;
  std::size_t pos = 8;
  while (pos < data_end) {
    const auto op = static_cast<unsigned char>(b[pos]);
    const std::uint64_t len = le(b, pos + 1, 8);
    const std::size_t c = pos + 9;
    if (op == 0x03) {
      std::size_t at = c + 2;
      const auto id = static_cast<std::uint16_t>(le(b, c, 2));
      const auto name = str_at(b, at);
      const auto enc = str_at(b, at);
      schemas[id] = {name, enc};
      schema_data[id] = str_at(b, at);
    } else if (op == 0x04) {
      const auto id = static_cast<std::uint16_t>(le(b, c, 2));
      const auto sid = static_cast<std::uint16_t>(le(b, c + 2, 2));
      std::size_t at = c + 4;
      topic_of[id] = str_at(b, at);
      m.encoding_of[topic_of[id]] = str_at(b, at);
      m.schema_of[topic_of[id]] = schemas[sid];
      m.schema_data_of[topic_of[id]] = schema_data[sid];
    } else if (op == 0x06) {
      ++m.chunks;
      const std::uint64_t size = le(b, c + 16, 8);
      const auto crc = static_cast<std::uint32_t>(le(b, c + 24, 4));
      std::size_t at = c + 28;
      EXPECT_EQ(str_at(b, at), "zstd");
      const std::uint64_t zlen = le(b, at, 8);
      std::string records(size, '\0');
      const auto got = ZSTD_decompress(records.data(), size, b.data() + at + 8, zlen);
      EXPECT_FALSE(ZSTD_isError(got)) << ZSTD_getErrorName(got);
      if (ZSTD_isError(got) || got != size) return m;
      EXPECT_EQ(crc, crc32(records.data(), size));
      for (std::size_t r = 0; r < size;) {
        const std::uint64_t rlen = le(records, r + 1, 8);
        if (static_cast<unsigned char>(records[r]) == 0x05) {
          const auto ch = static_cast<std::uint16_t>(le(records, r + 9, 2));
          m.messages[topic_of[ch]].push_back(records.substr(r + 9 + 22, rlen - 22));
        }
        r += 9 + rlen;
      }
    }
    pos += 9 + len;
  }
  EXPECT_EQ(pos, data_end);
  return m;
}

}  // namespace rehab::review::test
