// Independent reader of torsion bench bags with Foxglove's TypeScript stack:
// @mcap/core's indexed reader (uses the summary: chunk indexes, statistics, schemas, channels) and
// @foxglove/rosmsg + @foxglove/rosmsg2-serialization (parses the embedded ros2msg definitions and
// decodes CDR). Usage: node read_bag.mjs FILE.mcap [FILE.mcap ...]; prints one JSON object.
import { open } from "node:fs/promises";
import { McapIndexedReader } from "@mcap/core";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import zstd from "@foxglove/wasm-zstd";

class FileReadable {
  constructor(handle, size) { this.handle = handle; this.bytes = size; }
  async size() { return BigInt(this.bytes); }
  async read(offset, length) {
    const buf = Buffer.alloc(Number(length));
    await this.handle.read(buf, 0, Number(length), Number(offset));
    return new Uint8Array(buf.buffer, buf.byteOffset, buf.byteLength);
  }
}

const plain = (v) => (typeof v === "bigint" ? Number(v) : v);

async function readFile(path, out) {
  const handle = await open(path, "r");
  try {
    const { size } = await handle.stat();
    await zstd.isLoaded;
    const reader = await McapIndexedReader.Initialize({
      readable: new FileReadable(handle, size),
      decompressHandlers: { zstd: (data, decompressedSize) => zstd.decompress(data, Number(decompressedSize)) },
    });
    out.profile = reader.header.profile;
    const decoders = new Map();
    for (const [id, ch] of reader.channelsById) {
      const schema = reader.schemasById.get(ch.schemaId);
      const t = (out.topics[ch.topic] ??= { type: schema?.name ?? "", count: 0, decoded: 0, errors: [],
        max_trailing_bytes: 0, message_encoding: ch.messageEncoding, schema_encoding: schema?.encoding ?? "",
        topic_type_hash: ch.metadata.get("topic_type_hash") ?? "",
        has_offered_qos_profiles: ch.metadata.has("offered_qos_profiles"), first: null, last: null,
        sample_index: [] });
      const text = new TextDecoder().decode(schema.data);
      decoders.set(id, new MessageReader(parse(text, { ros2: true })));
    }
    out.statistics_message_count += plain(reader.statistics?.messageCount ?? 0);
    for await (const msg of reader.readMessages()) {
      const ch = reader.channelsById.get(msg.channelId);
      const t = out.topics[ch.topic];
      t.count += 1;
      try {
        const m = decoders.get(msg.channelId).readMessage(msg.data);
        const dec = decoders.get(msg.channelId);
        t.max_trailing_bytes = Math.max(t.max_trailing_bytes, msg.data.byteLength - dec.lastReadByteLength());
        t.decoded += 1;
        if (m.sample_index !== undefined) t.sample_index.push(plain(m.sample_index));
        const summary = JSON.parse(JSON.stringify(m, (k, v) => (typeof v === "bigint" ? Number(v) : v)));
        t.first ??= summary;
        t.last = summary;
        t.log_time_last = plain(msg.logTime);
        t.publish_time_last = plain(msg.publishTime);
      } catch (err) {
        if (t.errors.length < 5) t.errors.push(String(err));
      }
    }
  } finally {
    await handle.close();
  }
}

const out = { files: process.argv.slice(2), topics: {}, statistics_message_count: 0 };
for (const f of out.files) await readFile(f, out);
process.stdout.write(JSON.stringify(out) + "\n");
