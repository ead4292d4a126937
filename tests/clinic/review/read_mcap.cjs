// read_mcap.cjs NODE_MODULES FILE.mcap FILE.csv: reads an MCAP export with
// @mcap/core (indexed, zstd chunks decompressed by fzstd, and streamed with
// CRCs validated), decodes every message with @foxglove/omgidl-serialization
// from the schema the file carries (OMG IDL, CDR), decodes the Foxglove
// channels a second time with the definitions @foxglove/schemas generates
// (they must agree), compares every /state message's sequence, time and
// joint positions with the CSV export of the same session, row by row, and
// prints a JSON digest.
const { createRequire } = require("module");
const fs = require("fs");
const path = require("path");
const [nodeModules, file, csvFile] = process.argv.slice(2);
const req = createRequire(path.join(nodeModules, "noop.js"));
const { McapIndexedReader, McapStreamReader } = req("@mcap/core");
const { parseIDL } = req("@foxglove/omgidl-parser");
const { MessageReader } = req("@foxglove/omgidl-serialization");
const { foxgloveMessageSchemas, foxgloveEnumSchemas } = req("@foxglove/schemas/internal");
const { generateOmgIdl } = req("@foxglove/schemas/dist/internal/generateOmgIdl.js");
const fzstd = req("fzstd");

const decompressHandlers = {
  zstd: (buffer, size) => fzstd.decompress(buffer, new Uint8Array(Number(size))),
};

// Foxglove's own OMG IDL of a schema and what it includes (one document).
function foxgloveIdl(names) {
  const all = { ...foxgloveMessageSchemas, ...foxgloveEnumSchemas };
  return names
    .map((n) => generateOmgIdl(all[n]).split("\n").filter((l) => !l.startsWith("#include")).join("\n"))
    .join("\n");
}
const official = {
  "foxglove::FrameTransform": foxgloveIdl(["Timestamp", "Vector3", "Quaternion", "FrameTransform"]),
  "foxglove::Log": foxgloveIdl(["LogLevel", "Timestamp", "Log"]),
};

// The field names of a definition, recursively (what a decoder will produce).
function shape(defs, name) {
  const d = defs.find((x) => x.name === name);
  if (!d) return null;
  return d.definitions
    .filter((f) => !f.isConstant)
    .map((f) => [f.name, f.type, f.isComplex ? shape(defs, f.type) : f.arrayLengths || null]);
}

function csvRows(text) {
  const lines = text.trim().split("\n");
  const head = lines[0].split(",");
  const col = (n) => head.indexOf(n);
  const c = { t: col("t_utc_ns"), seq: col("sequence"), j: [0, 1, 2].map((i) => col("joint_position_si_" + i)) };
  return lines.slice(1).map((l) => {
    const v = l.split(",");
    return { t: BigInt(v[c.t]), seq: BigInt(v[c.seq]), joints: c.j.map((k) => Number(v[k])) };
  });
}

async function main() {
  const bytes = fs.readFileSync(file);
  const readable = {
    size: async () => BigInt(bytes.length),
    read: async (offset, length) => bytes.subarray(Number(offset), Number(offset + length)),
  };
  const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
  const topics = {};
  const readers = {}, officialReaders = {};
  const foxgloveShapesAgree = {};
  for (const ch of reader.channelsById.values()) {
    const schema = reader.schemasById.get(ch.schemaId);
    const text = new TextDecoder().decode(schema.data);
    const defs = parseIDL(text);
    readers[ch.id] = new MessageReader(schema.name, defs);
    if (official[schema.name]) {
      const odefs = parseIDL(official[schema.name]);
      officialReaders[ch.id] = new MessageReader(schema.name, odefs);
      foxgloveShapesAgree[schema.name] =
        JSON.stringify(shape(defs, schema.name)) === JSON.stringify(shape(odefs, schema.name));
    }
    topics[ch.topic] = { encoding: ch.messageEncoding, schema: schema.name, schemaEncoding: schema.encoding,
                         metadata: Object.fromEntries(ch.metadata), count: 0 };
  }
  const compressions = [...new Set(reader.chunkIndexes.map((c) => c.compression))];
  let prevTime = -1n, ordered = true, n = 0, decodeErrors = 0, foxgloveMismatches = 0;
  const states = [], samples = { first: {}, last: {} };
  for await (const m of reader.readMessages()) {
    const ch = reader.channelsById.get(m.channelId);
    topics[ch.topic].count++;
    if (m.logTime < prevTime) ordered = false;
    prevTime = m.logTime;
    n++;
    let obj;
    try {
      obj = readers[m.channelId].readMessage(m.data);
    } catch (e) {
      if (decodeErrors++ < 3) console.error(`decode ${ch.topic}: ${e.message}`);
      continue;
    }
    if (officialReaders[m.channelId]) {
      const o = officialReaders[m.channelId].readMessage(m.data);
      if (JSON.stringify(o) !== JSON.stringify(obj)) foxgloveMismatches++;
    }
    if (ch.topic === "/state") {
      states.push({ t: obj.timestamp.utc_ns, seq: obj.sequence_number, joints: Array.from(obj.joint_position_si),
                    logTime: m.logTime });
    }
    const plain = JSON.parse(JSON.stringify(obj, (k, v) => (typeof v === "bigint" ? v.toString() : v)));
    if (!samples.first[ch.topic]) samples.first[ch.topic] = plain;
    samples.last[ch.topic] = plain;
  }
  // Every /state message against the CSV export, sample by sample.
  const rows = csvRows(fs.readFileSync(csvFile, "utf8"));
  let compared = 0, csvMismatches = 0, firstMismatch = null;
  for (let i = 0; i < Math.max(rows.length, states.length); i++) {
    const a = states[i], b = rows[i];
    const same = a && b && a.t === b.t && a.seq === b.seq && a.logTime === b.t &&
                 a.joints.every((v, k) => Object.is(v, b.joints[k]));
    if (!same) {
      csvMismatches++;
      if (!firstMismatch) firstMismatch = { index: i, mcap: a && { ...a, t: String(a.t), seq: String(a.seq), logTime: String(a.logTime) },
                                            csv: b && { ...b, t: String(b.t), seq: String(b.seq) } };
    } else {
      compared++;
    }
  }
  // Stream reader: every record parses, CRCs hold, the file ends with the magic.
  const stream = new McapStreamReader({ validateCrcs: true, decompressHandlers });
  stream.append(bytes);
  let streamed = 0, records = 0, footer = false;
  for (let r; (r = stream.nextRecord()); ) {
    records++;
    if (r.type === "Message") streamed++;
    if (r.type === "Footer") footer = true;
  }
  const st = reader.statistics;
  console.log(JSON.stringify({
    messages: n, streamed, records, footer, done: stream.done(), ordered, topics, compressions,
    chunks: reader.chunkIndexes.length, decodeErrors, foxgloveMismatches, foxgloveShapesAgree,
    compared, csvRows: rows.length, csvMismatches, firstMismatch,
    statistics: st && { messageCount: st.messageCount.toString(), channelCount: st.channelCount,
                        start: st.messageStartTime.toString(), end: st.messageEndTime.toString() },
    first: samples.first, last: samples.last,
  }));
}
main().catch((e) => { console.error("read_mcap: " + e.message); process.exit(1); });
